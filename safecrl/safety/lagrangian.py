"""PPO-Lag: a learned Lagrange multiplier on the episode-cost constraint.

The multiplier is a standalone component (``LagrangeMultiplier``); the mechanism feeds it
the mean episode cost of the base's sliding window once per epoch, before the policy
update, and mixes the advantages as (A_r - lambda A_c) / (1 + lambda).
"""

from __future__ import annotations

import torch

from safecrl.algos.hooks import Mechanism, UpdateStats


class LagrangeMultiplier:
    """lambda >= 0 trained by Adam on the loss -lambda (J_c - limit)."""

    def __init__(self, cost_limit: float, init: float = 0.001, lr: float = 0.035,
                 upper_bound: float | None = None):
        self.cost_limit, self.upper_bound = float(cost_limit), upper_bound
        self.value = torch.nn.Parameter(torch.tensor(float(init)))
        self.optimizer = torch.optim.Adam([self.value], lr=lr)

    def update(self, mean_episode_cost: float) -> float:
        self.optimizer.zero_grad()
        loss = -self.value * (mean_episode_cost - self.cost_limit)
        loss.backward()
        self.optimizer.step()
        with torch.no_grad():
            self.value.clamp_(min=0.0, max=self.upper_bound)
        return float(self.value.detach())


class Lagrangian(Mechanism):
    name = "safety"

    def __init__(self, cost_limit: float = 25.0, multiplier_init: float = 0.001,
                 multiplier_lr: float = 0.035, multiplier_max: float | None = None):
        self.cost_limit = float(cost_limit)
        self.multiplier = LagrangeMultiplier(cost_limit, multiplier_init, multiplier_lr, multiplier_max)
        self.mean_cost = 0.0

    def before_update(self, stats: UpdateStats) -> None:
        if stats.episodes_in_window:  # no finished episode yet: nothing to learn from
            self.mean_cost = stats.mean_episode_cost
            self.multiplier.update(self.mean_cost)

    def surrogate_advantage(self, adv_r, adv_c):
        lam = float(self.multiplier.value.detach())
        return (adv_r - lam * adv_c) / (1.0 + lam)

    def log_values(self) -> dict[str, float]:
        return {"lambda": float(self.multiplier.value.detach()), "mean_episode_cost": self.mean_cost}

    def state_dict(self):
        return {"lambda": self.multiplier.value.detach().clone(),
                "optimizer": self.multiplier.optimizer.state_dict(), "mean_cost": self.mean_cost}

    def load_state_dict(self, state):
        if state:
            with torch.no_grad():
                self.multiplier.value.copy_(state["lambda"])
            self.multiplier.optimizer.load_state_dict(state["optimizer"])
            self.mean_cost = state.get("mean_cost", 0.0)
