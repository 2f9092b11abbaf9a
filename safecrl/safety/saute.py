"""Saute RL (Sootla et al., ICML 2022): the remaining safety budget joins the state.

Every env copy is wrapped (``wrap_env``): its observation gains one entry, the remaining share of
the episode's cost budget z (1 at reset), which after each step becomes

    z <- (z - cost / d) / saute_gamma,     d = budget * (1 - saute_gamma^T) / ((1 - saute_gamma) T),

(OmniSafe's rescaling of the budget, T the episode length). The reward the policy learns from is
then the env's while z > 0 and ``unsafe_reward`` once the budget is spent (``shape_rewards``, from
the z the rollout stored); the episodes' logged returns stay the env's own, so every metric keeps
its meaning. The policy optimises this reward alone, with no multiplier: the constraint lives in
the augmented state. Because the entry is part of the observation, the networks, the normaliser,
stored replay samples, Fishers, evaluation and a loaded policy all see it alike.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from safecrl.algos.hooks import Mechanism


def remaining_after_step(remaining, cost, budget_per_step: float, saute_gamma: float):
    """The remaining budget share after a step's cost (floats or tensors alike): the wrapper's
    update, and the one the reward replacement reads back from the rollout."""
    return (remaining - cost / budget_per_step) / saute_gamma


class SauteObservation(gym.Wrapper):
    """One env copy with its remaining safety budget appended to the observation."""

    def __init__(self, env: gym.Env, budget_per_step: float, saute_gamma: float):
        super().__init__(env)
        space = env.observation_space
        self.observation_space = gym.spaces.Box(np.append(space.low, -np.inf).astype(space.dtype),
                                                np.append(space.high, np.inf).astype(space.dtype),
                                                dtype=space.dtype)
        self.budget_per_step, self.saute_gamma = float(budget_per_step), float(saute_gamma)
        self.remaining = 1.0  # plain data: saved and restored with the env's state

    def _augment(self, obs):
        return np.append(obs, self.remaining).astype(self.observation_space.dtype)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.remaining = 1.0
        return self._augment(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.remaining = remaining_after_step(self.remaining, float(info.get("cost", 0.0)),
                                              self.budget_per_step, self.saute_gamma)
        return self._augment(obs), reward, terminated, truncated, info


class Saute(Mechanism):
    name = "safety"

    def __init__(self, cost_limit: float = 25.0, saute_gamma: float = 0.999, unsafe_reward: float = -1.0,
                 max_episode_steps: int = 1000):
        if cost_limit <= 0:
            raise ValueError(f"safety_mechanism.cost_limit={cost_limit}: Saute needs a positive budget")
        if not 0 < saute_gamma <= 1:
            raise ValueError(f"safety_mechanism.saute_gamma={saute_gamma}: must be in (0, 1]")
        self.cost_limit, self.saute_gamma, self.unsafe_reward = float(cost_limit), float(saute_gamma), float(unsafe_reward)
        steps = int(max_episode_steps)
        self.budget_per_step = (self.cost_limit if saute_gamma == 1 else
                                self.cost_limit * (1 - saute_gamma ** steps) / (1 - saute_gamma) / steps)
        self.unsafe_share = 0.0

    def wrap_env(self, env):
        return SauteObservation(env, self.budget_per_step, self.saute_gamma)

    def shape_rewards(self, rewards, costs):
        # the rollout stored each step's observation before it (raw, as the env gave it): its
        # last entry is the budget then; after the step's cost it is what decides the reward
        before = torch.from_numpy(self.learner.rollout.raw_obs[..., -1])
        unsafe = remaining_after_step(before, costs, self.budget_per_step, self.saute_gamma) <= 0
        valid = torch.from_numpy(self.learner.rollout.valid)
        self.unsafe_share = float(unsafe[valid].float().mean()) if bool(valid.any()) else 0.0
        return torch.where(unsafe, torch.full_like(rewards, self.unsafe_reward), rewards)

    def log_values(self) -> dict[str, float]:
        return {"unsafe_share": self.unsafe_share}
