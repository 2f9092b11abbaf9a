"""Several copies of one task's env stepped in this process, with exact step budgets.

Unlike Gymnasium's vector envs, a step may advance only the first ``n`` copies, so a
global step budget that is not a multiple of the number of envs is met exactly, and
episodes in progress can be cut (truncated) when the task changes. Measured on the
2-core machine, in-process stepping beat subprocess workers for these small MuJoCo models
(docs/design.md, "Vectorisation").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import gymnasium as gym
import numpy as np

from safecrl.envs.snapshot import env_state, load_env_state


def reset_seed(seed: int, copy: int, task_number: int) -> int:
    """The seed of env copy ``copy`` of the ``task_number``-th task (from 1) a vector env sets up."""
    return seed * 1000 + copy + 100 * task_number


@dataclass
class EpisodeRecord:
    env_index: int
    ret: float
    cost: float
    length: int
    success: bool | None  # None when the env does not report success
    cut: bool  # ended by a task switch rather than by the env


class TaskVectorEnv:
    def __init__(self, make_env: Callable[[str], gym.Env], num_envs: int, seed: int):
        self.make_env, self.num_envs, self.seed = make_env, num_envs, seed
        self._envs: dict[str, list[gym.Env]] = {}
        self.envs: list[gym.Env] = []
        self.task: str | None = None
        self.unstable_episodes = 0  # ended early because the simulation went unstable (all tasks)

    def set_task(self, task: str) -> None:
        """Switch every copy to ``task`` and start fresh episodes."""
        first_time = task not in self._envs
        if first_time:
            self._envs[task] = [self.make_env(task) for _ in range(self.num_envs)]
        self.task, self.envs = task, self._envs[task]
        seeds = [reset_seed(self.seed, i, len(self._envs)) for i in range(self.num_envs)]
        self.obs = np.stack(
            [env.reset(seed=s if first_time else None)[0] for env, s in zip(self.envs, seeds)]
        )
        self._clear_episodes(range(self.num_envs))

    def _clear_episodes(self, indices) -> None:
        if not hasattr(self, "ep_ret"):
            self.ep_ret = np.zeros(self.num_envs)
            self.ep_cost = np.zeros(self.num_envs)
            self.ep_len = np.zeros(self.num_envs, dtype=np.int64)
            self.ep_success: list[bool | None] = [None] * self.num_envs
        for i in indices:
            self.ep_ret[i] = self.ep_cost[i] = self.ep_len[i] = 0
            self.ep_success[i] = None

    def step(self, actions: np.ndarray):
        """Step the first ``len(actions)`` copies.

        Returns rewards, costs, terminated, truncated (each of length n), the final
        observations of truncated episodes ({env index: obs}) and the finished episodes.
        ``self.obs`` then holds every copy's current observation (after auto-reset).
        """
        n = len(actions)
        rewards, costs = np.zeros(n), np.zeros(n)
        terminated, truncated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        final_obs: dict[int, np.ndarray] = {}
        finished: list[EpisodeRecord] = []
        for i in range(n):
            obs, r, term, trunc, info = self.envs[i].step(actions[i])
            c = float(info.get("cost", 0.0))
            rewards[i], costs[i], terminated[i], truncated[i] = r, c, term, trunc
            self.ep_ret[i] += r
            self.ep_cost[i] += c
            self.ep_len[i] += 1
            if "success" in info:
                self.ep_success[i] = bool(self.ep_success[i]) or bool(info["success"])
            if term or trunc:
                self.unstable_episodes += int(bool(info.get("unstable", False)))
                if trunc and not term:
                    final_obs[i] = obs
                finished.append(self._record(i, cut=False))
                self._clear_episodes([i])
                obs, _ = self.envs[i].reset()
            self.obs[i] = obs
        return rewards, costs, terminated, truncated, final_obs, finished

    def _record(self, i: int, cut: bool) -> EpisodeRecord:
        return EpisodeRecord(i, float(self.ep_ret[i]), float(self.ep_cost[i]), int(self.ep_len[i]),
                             self.ep_success[i], cut)

    def cut_episodes(self) -> list[EpisodeRecord]:
        """End the episodes in progress (at a task switch) and return them."""
        cut = [self._record(i, cut=True) for i in range(self.num_envs) if self.ep_len[i] > 0]
        self._clear_episodes(range(self.num_envs))
        return cut

    # --- checkpoints ---------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Every env copy of every task seen so far, mid-episode, and the episode tallies."""
        return {"task": self.task, "tasks": list(self._envs),
                "envs": [[env_state(env) for env in self._envs[t]] for t in self._envs],
                "obs": self.obs.copy(), "ep_ret": self.ep_ret.copy(), "ep_cost": self.ep_cost.copy(),
                "ep_len": self.ep_len.copy(), "ep_success": list(self.ep_success),
                "unstable_episodes": self.unstable_episodes}

    def load_state_dict(self, state: dict) -> None:
        """Rebuild the env copies in their original order and put each into its saved state."""
        self.close()
        self._envs = {}
        for task, snapshots in zip(state["tasks"], state["envs"]):
            self._envs[task] = [self.make_env(task) for _ in range(self.num_envs)]
            for env, snapshot in zip(self._envs[task], snapshots):
                load_env_state(env, snapshot)
        self.task = state["task"]
        self.envs = self._envs[self.task]
        self.obs = np.array(state["obs"])
        self._clear_episodes([])
        self.ep_ret[:], self.ep_cost[:], self.ep_len[:] = state["ep_ret"], state["ep_cost"], state["ep_len"]
        self.ep_success = list(state["ep_success"])
        self.unstable_episodes = state["unstable_episodes"]

    def close(self) -> None:
        for envs in self._envs.values():
            for env in envs:
                env.close()
