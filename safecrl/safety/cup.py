"""CUP, Constrained Update Projection (Yang et al., NeurIPS 2022), as OmniSafe runs it.

Each epoch: the multiplier nu is learned as PPO-Lag's lambda (before the update); the base then
takes its own policy update on the reward advantage alone (PPO's clipped surrogate: CUP's
performance-improvement step); after it, CUP projects the policy back toward the constraint
with ``update_iters`` passes of minibatch steps on the actor alone, minimising

    nu * (1 - gamma * gae_lambda) / (1 - gamma) * ratio(s, a) * A_c(s, a) + KL(pi_theta || pi_half)(s)

with pi_half the policy after the improvement step and ratio against the behaviour policy,
stopping after a pass whose KL(pi_half || pi_theta) exceeds ``target_kl``.
"""

from __future__ import annotations

import torch

from safecrl.algos.buffer import shuffled_minibatches
from safecrl.algos.gaussian import gaussian_kl_terms, likelihood_ratio_terms
from safecrl.safety.lagrangian import Lagrangian


class CUP(Lagrangian):
    def __init__(self, cost_limit: float = 25.0, multiplier_init: float = 0.001, multiplier_lr: float = 0.035,
                 multiplier_max: float | None = 2.0, target_kl: float = 0.01):
        super().__init__(cost_limit, multiplier_init, multiplier_lr, multiplier_max)
        self.target_kl = float(target_kl)
        self.projection_passes = 0
        self.projection_loss = 0.0

    def surrogate_advantage(self, adv_r, adv_c):
        return adv_r  # the improvement step sees the reward alone; the cost enters the projection

    def projection_loss_of(self, mb: dict[str, torch.Tensor], nu: float, coef: float) -> torch.Tensor:
        actor = self.learner.actor
        half = torch.distributions.Normal(mb["half_mean"], mb["half_log_std"].exp())
        kl = torch.distributions.kl_divergence(actor.distribution(mb["obs"]), half).sum(-1)
        ratio = torch.exp(actor.log_prob(mb["obs"], mb["act"]) - mb["logp"])
        return (nu * coef * ratio * mb["adv_c"] + kl).mean()

    def projection_rule(self, mb: dict[str, torch.Tensor], nu: float, coef: float):
        """``projection_loss_of`` in closed form of the actor's outputs, for
        ``learner.closed_form_actor_step``."""
        def rule(mean, log_std):
            n = len(mean)
            kl, kl_d_mean, kl_d_log_std = gaussian_kl_terms(mean, log_std, mb["half_mean"], mb["half_log_std"])
            ratio, ratio_d_mean, ratio_d_log_std = likelihood_ratio_terms(mean, log_std, mb["act"], mb["logp"])
            weight = (nu * coef) * mb["adv_c"]
            loss = ((weight * ratio).sum() + kl.sum()) / n
            d_mean = weight.unsqueeze(1) * ratio_d_mean + kl_d_mean
            return loss, d_mean / n, (weight @ ratio_d_log_std + n * kl_d_log_std) / n
        return rule

    def after_update(self, stats) -> None:
        learner, batch = self.learner, self.learner.last_batch
        nu = float(self.multiplier.value.detach())
        coef = (1 - learner.gamma * learner.gae_lambda) / (1 - learner.gamma)
        with torch.no_grad():
            half = learner.actor.distribution(batch["obs"])
        data = {"obs": batch["obs"], "act": batch["act"], "logp": batch["logp"], "adv_c": batch["adv_c"],
                "half_mean": half.mean}
        fixed = {"half_log_std": learner.actor.log_std.detach().clone()}  # one for every state
        n, passes, losses = len(data["obs"]), 0, []
        for _ in range(learner.update_iters):
            perm = torch.from_numpy(learner.rng.permutation(n))
            for mb in shuffled_minibatches(data, perm, learner.batch_size):
                mb = {**mb, **fixed}  # every key of data is read: gathered now
                # the actor alone, the loss by hand (projection_loss_of is its autograd definition)
                losses.append(learner.closed_form_actor_step(mb["obs"], self.projection_rule(mb, nu, coef)))
            passes += 1
            with torch.no_grad():
                kl = torch.distributions.kl_divergence(half, learner.actor.distribution(data["obs"])).sum(-1).mean()
            if float(kl) > self.target_kl:
                break
        self.projection_passes, self.projection_loss = passes, sum(losses) / max(len(losses), 1)

    def log_values(self) -> dict[str, float]:
        return {**super().log_values(), "projection_passes": float(self.projection_passes),
                "projection_loss": self.projection_loss}
