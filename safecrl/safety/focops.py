"""FOCOPS (Zhang, Vuong and Ross, NeurIPS 2020): first-order constrained optimisation in policy space.

Each epoch the cost multiplier nu is learned as PPO-Lag's lambda is (Adam on -nu (J_c - limit),
clipped to [0, ``multiplier_max``]) and the advantage is (A_r - nu A_c) / (1 + nu), as in
OmniSafe. The actor then moves toward the optimal policy of the constrained problem in the
non-parametric space by first-order steps on, per state,

    KL(pi_theta || pi_old)(s) - (1 / lam) * ratio(s, a) * A(s, a),   counted where KL(s) <= eta,

the base's clipped surrogate replaced (``surrogate_loss``; the PPO base; ``surrogate_gradient``
is the same loss in closed form, which the base steps on). Replayed samples of a continual
mechanism enter the second term only: their old policy at the update's start is not stored, so
they carry no KL term.
"""

from __future__ import annotations

import torch

from safecrl.algos.gaussian import gaussian_kl_terms, likelihood_ratio_terms
from safecrl.safety.lagrangian import Lagrangian


class FOCOPS(Lagrangian):
    def __init__(self, cost_limit: float = 25.0, lam: float = 1.5, eta: float = 0.02,
                 multiplier_init: float = 0.001, multiplier_lr: float = 0.035, multiplier_max: float | None = 2.0):
        for key, value in (("lam", lam), ("eta", eta)):
            if value <= 0:
                raise ValueError(f"safety_mechanism.{key}={value}: must be > 0")
        super().__init__(cost_limit, multiplier_init, multiplier_lr, multiplier_max)
        self.lam, self.eta = float(lam), float(eta)
        self.kept_fraction = 1.0  # share of the last minibatch's states inside the KL bound

    def surrogate_loss(self, batch, extra):
        actor = self.learner.actor
        old = torch.distributions.Normal(batch["act_mean"], self.learner.batch["log_std"].exp())
        kl = torch.distributions.kl_divergence(actor.distribution(batch["obs"]), old).sum(-1)
        ratio = torch.exp(actor.log_prob(batch["obs"], batch["act"]) - batch["logp"])
        inside = (kl.detach() <= self.eta).float()
        self.kept_fraction = float(inside.mean())
        total = ((kl - ratio * batch["adv"] / self.lam) * inside).sum()
        if extra is not None:
            ratio_extra = torch.exp(actor.log_prob(extra["obs"], extra["act"]) - extra["logp"])
            total = total - (ratio_extra * extra["adv"]).sum() / self.lam
        return total / len(batch["obs"])

    def surrogate_gradient(self, batch, extra, mean, log_std):
        n = len(batch["obs"])
        kl, kl_d_mean, kl_d_log_std = gaussian_kl_terms(mean[:n], log_std, batch["act_mean"],
                                                        self.learner.batch["log_std"])
        inside = (kl <= self.eta).to(mean.dtype)
        self.kept_fraction = float(inside.mean())
        act, logp, adv = ((batch[k] if extra is None else torch.cat([batch[k], extra[k]]))
                          for k in ("act", "logp", "adv"))
        ratio, ratio_d_mean, ratio_d_log_std = likelihood_ratio_terms(mean, log_std, act, logp)
        # each row's weight on its ratio: -adv / lam, inside the KL bound only for the batch's own
        coef = -adv / self.lam
        coef[:n] *= inside
        loss = ((kl * inside).sum() + (coef * ratio).sum()) / n
        d_mean = coef.unsqueeze(1) * ratio_d_mean
        d_mean[:n] += inside.unsqueeze(1) * kl_d_mean
        d_log_std = coef @ ratio_d_log_std + inside.sum() * kl_d_log_std
        return loss, d_mean / n, d_log_std / n

    def log_values(self) -> dict[str, float]:
        return {**super().log_values(), "kept_fraction": self.kept_fraction}
