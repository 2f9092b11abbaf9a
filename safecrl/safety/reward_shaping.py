"""Fixed cost penalty: r - beta * c in the reward (Safe EWC), or the same penalty in the loss.

``location="reward"`` shapes every step's reward before advantages are computed.
``location="loss"`` (the paper's Table 4 ablation) leaves rewards alone and puts the penalty in
the actor's loss instead, in one of two forms (``loss_term``):

- ``surrogate``: beta * E[ratio * A_c], the cost surrogate, whose gradient pushes the policy
  away from costly actions (a penalty that acts);
- ``released_constant``: what the paper's released code added, ``- beta * mean(recent episode
  costs)``: a number computed from logged costs, with no path to the policy's parameters, so
  its gradient is zero and the run trains as PPO+EWC. It is logged (``safety/loss_penalty``)
  and changes nothing else, which is why the paper's "Loss Function" row equals PPO+EWC's.
"""

from __future__ import annotations

import torch

from safecrl.algos.hooks import Mechanism, UpdateStats

LOCATIONS = ("reward", "loss")
LOSS_TERMS = ("surrogate", "released_constant")


class RewardShaping(Mechanism):
    name = "safety"

    def __init__(self, beta: float = 5.0, location: str = "reward", cost_limit: float = 25.0,
                 loss_term: str = "surrogate"):
        if location not in LOCATIONS:
            raise ValueError(f"safety_mechanism.location={location!r}: allowed: {', '.join(LOCATIONS)}")
        if loss_term not in LOSS_TERMS:
            raise ValueError(f"safety_mechanism.loss_term={loss_term!r}: allowed: {', '.join(LOSS_TERMS)}")
        self.beta, self.location, self.cost_limit = float(beta), location, float(cost_limit)
        self.loss_term = loss_term
        self.loss_penalty = 0.0  # the released constant's value at the last update

    def shape_rewards(self, rewards: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        return rewards - self.beta * costs if self.location == "reward" else rewards

    def before_update(self, stats: UpdateStats) -> None:
        self.loss_penalty = -self.beta * stats.mean_episode_cost

    def actor_loss(self, batch):
        if self.location != "loss" or self.loss_term == "released_constant":
            return None  # a constant adds nothing to any gradient: the base's own step runs
        log_prob = self.learner.actor.log_prob(batch["obs"], batch["act"])
        ratio = torch.exp(log_prob - batch["logp"])
        return self.beta * (ratio * batch["adv_c"]).mean()

    def log_values(self) -> dict[str, float]:
        values = {"beta": self.beta}
        if self.location == "loss" and self.loss_term == "released_constant":
            values["loss_penalty"] = self.loss_penalty
        return values
