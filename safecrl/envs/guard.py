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

# MuJoCo's warnings of a diverging simulation: BADQPOS, BADQVEL, BADQACC, adjacent in mjtWarning
_INSTABILITY = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert _INSTABILITY.stop - _INSTABILITY.start == 3 and int(mujoco.mjtWarning.mjWARN_BADQVEL) == _INSTABILITY.start + 1


class SimulationGuard(gym.Wrapper):
    _counts_of: object = None  # the mjData whose warning counters _counts views
    _raw: object = None  # the unwrapped env, found once (not through every wrapper, twice a step)

    def _warnings(self) -> int:
        if self._raw is None:
            self._raw = self.env.unwrapped
        data = getattr(self._raw, "data", None)
        if data is None:
            return 0
        if self._counts_of is not data:  # a NumPy view of mjData's three counters: read in place
            self._counts, self._counts_of = data.warning.number[_INSTABILITY], data
        return sum(self._counts.tolist())  # Python ints: a NumPy scalar per counter costs more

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
