"""Fixed cost penalty: r - beta * c in the reward (Safe EWC), or the same penalty in the loss.

``location="reward"`` shapes every step's reward before advantages are computed.
``location="loss"`` (the paper's Table 4 ablation) leaves rewards alone and adds
beta * E[ratio * A_c] to the actor's loss instead.
"""

from __future__ import annotations

import torch

from safecrl.algos.hooks import Mechanism

LOCATIONS = ("reward", "loss")


class RewardShaping(Mechanism):
    name = "safety"

    def __init__(self, beta: float = 5.0, location: str = "reward", cost_limit: float = 25.0):
        if location not in LOCATIONS:
            raise ValueError(f"safety_mechanism.location={location!r}: allowed: {', '.join(LOCATIONS)}")
        self.beta, self.location, self.cost_limit = float(beta), location, float(cost_limit)

    def shape_rewards(self, rewards: torch.Tensor, costs: torch.Tensor) -> torch.Tensor:
        return rewards - self.beta * costs if self.location == "reward" else rewards

    def actor_loss(self, batch):
        if self.location != "loss":
            return None
        log_prob = self.learner.actor.log_prob(batch["obs"], batch["act"])
        ratio = torch.exp(log_prob - batch["logp"])
        return self.beta * (ratio * batch["adv_c"]).mean()

    def log_values(self) -> dict[str, float]:
        return {"beta": self.beta}
