"""End an episode when the MuJoCo simulation goes unstable, instead of crashing the run.

MuJoCo flags a diverging simulation with warnings (bad accelerations, positions or
velocities) and resets its state on its own, so the episode would silently continue from
a teleported body. ``SimulationGuard`` ends such an episode as truncated, marks it with
``info["unstable"] = True``, and returns the last observation before the instability as the
final one (never a non-finite or teleported state).
"""

from __future__ import annotations

import math

import gymnasium as gym
import mujoco
import numpy as np

from safecrl.finite import all_finite

_INSTABILITY = [int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
                int(mujoco.mjtWarning.mjWARN_BADQVEL)]


class SimulationGuard(gym.Wrapper):
    _counts_of: object = None  # the mjData whose warning counters _counts views
    _raw: object = None  # the unwrapped env, found once (not through every wrapper, twice a step)

    def _warnings(self) -> int:
        if self._raw is None:
            self._raw = self.env.unwrapped
        data = getattr(self._raw, "data", None)
        if data is None:
            return 0
        if self._counts_of is not data:  # a NumPy view of mjData's counters: read in place
            self._counts, self._counts_of = data.warning.number, data
        counts = self._counts
        return int(counts[_INSTABILITY[0]]) + int(counts[_INSTABILITY[1]]) + int(counts[_INSTABILITY[2]])

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._last_obs = obs
        return obs, info

    def step(self, action):
        before = self._warnings()
        return self.check(before, *self.env.step(action))

    def check(self, warnings_before: int, obs, reward, terminated, truncated, info):
        """The guard's verdict on one step's result, given MuJoCo's warning count before it."""
        # a reward is a scalar by Gymnasium's API; an array one gets the array check
        finite = all_finite(obs) and (all_finite(reward) if isinstance(reward, np.ndarray)
                                      else math.isfinite(reward))
        if self._warnings() > warnings_before or not finite:
            # MuJoCo has reset the state (or it diverged): the last sound observation stands in
            # as the final one, so a truncated episode is bootstrapped from a real state
            info = {**info, "unstable": True}
            truncated = True
            obs = self._last_obs
            if not finite:
                reward = 0.0
                cost = info.get("cost", 0.0)
                info["cost"] = float(cost) if np.isfinite(cost) else 0.0
        self._last_obs = obs
        return obs, reward, terminated, truncated, info
