"""PPO-Lag: a learned Lagrange multiplier on the episode-cost constraint.

The multiplier is a standalone component (``LagrangeMultiplier``); the mechanism feeds it
the mean episode cost of the base's sliding window once per epoch, before the policy
update, and mixes the advantages as (A_r - lambda A_c) / (1 + lambda).
"""

from __future__ import annotations

import torch

from safecrl.algos.hooks import Mechanism, UpdateStats


class ScalarAdam:
    """torch.optim.Adam's step (defaults, CPU single-tensor path) for one scalar, bit for bit,
    with the same state_dict. Constructing a torch.optim optimiser imports torch._dynamo,
    about 1.5 s of every run's start here; a multiplier needs none of it."""

    betas, eps = (0.9, 0.999), 1e-8

    def __init__(self, param: torch.Tensor, lr: float):
        self.param, self.lr = param, float(lr)
        self.step_count = torch.tensor(0.0)
        self.exp_avg, self.exp_avg_sq = torch.zeros_like(param), torch.zeros_like(param)

    @torch.no_grad()
    def step(self, grad: torch.Tensor) -> None:
        beta1, beta2 = self.betas
        self.step_count += 1
        self.exp_avg.lerp_(grad, 1 - beta1)
        self.exp_avg_sq.mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
        step = self.step_count.item()
        step_size = self.lr / (1 - beta1 ** step)
        denom = (self.exp_avg_sq.sqrt() / (1 - beta2 ** step) ** 0.5).add_(self.eps)
        self.param.addcdiv_(self.exp_avg, denom, value=-step_size)

    def state_dict(self) -> dict:
        state = {0: {"step": self.step_count.clone(), "exp_avg": self.exp_avg.clone(),
                     "exp_avg_sq": self.exp_avg_sq.clone()}} if self.step_count.item() else {}
        group = {"lr": self.lr, "betas": self.betas, "eps": self.eps, "weight_decay": 0, "amsgrad": False,
                 "maximize": False, "foreach": None, "capturable": False, "differentiable": False,
                 "fused": None, "decoupled_weight_decay": False, "params": [0]}
        return {"state": state, "param_groups": [group]}

    def load_state_dict(self, state: dict) -> None:
        """Also a torch.optim.Adam's state_dict (the checkpoints written before this class)."""
        self.lr = float(state["param_groups"][0]["lr"])
        saved = state["state"].get(0)
        if saved is None:  # never stepped
            self.step_count.zero_(), self.exp_avg.zero_(), self.exp_avg_sq.zero_()
            return
        self.step_count.copy_(saved["step"])
        self.exp_avg.copy_(saved["exp_avg"])
        self.exp_avg_sq.copy_(saved["exp_avg_sq"])


class LagrangeMultiplier:
    """lambda >= 0 trained by Adam on the loss -lambda (J_c - limit)."""

    def __init__(self, cost_limit: float, init: float = 0.001, lr: float = 0.035,
                 upper_bound: float | None = None):
        self.cost_limit, self.upper_bound = float(cost_limit), upper_bound
        self.value = torch.tensor(float(init))
        self.optimizer = ScalarAdam(self.value, lr)

    def update(self, mean_episode_cost: float) -> float:
        # d/d lambda of -lambda (J_c - limit), in float32 as autograd computes it
        self.optimizer.step(-torch.tensor(mean_episode_cost - self.cost_limit, dtype=torch.float32))
        self.value.clamp_(min=0.0, max=self.upper_bound)
        return float(self.value)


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
