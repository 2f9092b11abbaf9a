"""PPO: clipped surrogate with a target-KL early stop, on the shared on-policy base."""

from __future__ import annotations

import torch

from safecrl.algos.base import OnPolicyBase
from safecrl.algos.buffer import shuffled_minibatches


def critic_samples(mb: dict[str, torch.Tensor], extra: dict[str, torch.Tensor] | None) -> dict[str, torch.Tensor]:
    """What the critics regress on: the minibatch, and replayed samples that carry targets."""
    if extra is None or "ret_r" not in extra:
        return mb
    return {k: torch.cat([mb[k], extra[k]]) for k in ("obs", "ret_r", "ret_c")}


def ppo_loss(learner: OnPolicyBase, mb: dict[str, torch.Tensor], clip: float,
             entropy_coef: float = 0.0, extra: dict[str, torch.Tensor] | None = None
             ) -> tuple[torch.Tensor, ...]:
    """PPO's minibatch loss, written for autograd: the definition the fused kernel
    (``FlatNetworks.ppo_gradients``) differentiates by hand. ``extra``: a mechanism's extra
    surrogate samples (replay), each counting like one of the minibatch's; when they carry
    ``ret_r`` and ``ret_c`` the critics also regress on them (means over both). Returns
    (loss_pi, loss_v, loss_c); the total loss is their sum."""
    loss_v, loss_c = learner.critic_losses(critic_samples(mb, extra))

    def surrogate_sum(samples):
        log_prob = learner.actor.log_prob(samples["obs"], samples["act"])
        ratio = torch.exp(log_prob - samples["logp"])
        clipped = torch.clamp(ratio, 1 - clip, 1 + clip)
        return torch.min(ratio * samples["adv"], clipped * samples["adv"]).sum()

    total = surrogate_sum(mb) + (surrogate_sum(extra) if extra is not None else 0.0)
    loss_pi = -total / len(mb["obs"])
    if entropy_coef:
        loss_pi = loss_pi - entropy_coef * learner.actor.entropy()
    return loss_pi, loss_v, loss_c


class PPO(OnPolicyBase):
    optional_hooks_called = ("surrogate_loss", "surrogate_gradient")

    def __init__(self, *args, clip: float = 0.2, entropy_coef: float = 0.0, target_kl: float = 0.02,
                 **kwargs):
        super().__init__(*args, **kwargs)
        self.clip, self.entropy_coef, self.target_kl = clip, entropy_coef, target_kl

    def _optimize(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        n = len(batch["obs"])
        data = {k: v for k, v in batch.items() if k != "log_std"}
        totals = torch.zeros(4)  # loss_pi, loss_v, loss_c, clip fraction
        steps, kl, passes = 0, 0.0, 0
        rule = self.surrogate_rule()  # a mechanism's replaced surrogate in closed form, if any
        for _ in range(self.update_iters):
            perm = torch.from_numpy(self.rng.permutation(n))
            for mb in shuffled_minibatches(data, perm, self.batch_size):
                extra = self.surrogate_samples(mb)
                extra_loss = self.extra_actor_loss(mb)  # a mechanism's autograd term, if any
                penalty_grad = self.actor_penalty_gradient(self.nets.actor_params)  # a closed-form penalty's
                before = self.actor_snapshot()
                replaced = None if rule is not None else self.replaced_surrogate(mb, extra)
                if rule is not None:  # a mechanism's own update rule, by hand
                    losses, ok = self._rule_step(mb, extra, rule, extra_loss, penalty_grad)
                elif replaced is not None:  # a mechanism's own update rule, by autograd
                    losses, ok = self._replaced_step(mb, extra, replaced, extra_loss, penalty_grad)
                elif extra_loss is None:  # the whole step in one call (compiled where available)
                    losses, ok = self.nets.train_step(mb, self.clip, self.entropy_coef, extra, penalty_grad)
                    if not ok:
                        self.fault("non-finite loss or gradient")  # raises, or the step is dropped
                else:  # gradient of ppo_loss into the flat gradient, then the extra terms
                    losses = self.nets.ppo_gradients(mb, self.clip, self.entropy_coef, extra)
                    extra_loss.backward()
                    if penalty_grad is not None:
                        self.nets.actor_grads.add_(penalty_grad)
                    ok = self.gradients_finite(losses)  # else the step is dropped (or the run stops)
                    if ok:
                        self.nets.step()
                if ok:
                    totals += losses
                    steps += 1
                    if before is not None:  # the step's gradient (the penalty's taken out) and change
                        gradient = self.nets.actor_grads
                        if penalty_grad is not None:
                            gradient = gradient - penalty_grad
                        if self.nets.actor_grad_mask is not None:  # frozen entries: no gradient, as TRPO's
                            gradient = gradient * self.nets.actor_grad_mask
                        self.report_actor_step(gradient, before)
            passes += 1
            kl = self.kl_from_old(batch)
            if kl > self.target_kl:  # early stop after a full pass, as the reference library does
                break
        loss_pi, loss_v, loss_c, clip_frac = (totals / max(steps, 1)).tolist()
        return {"loss_pi": loss_pi, "loss_v": loss_v, "loss_c": loss_c, "clip_frac": clip_frac,
                "entropy": self.actor.entropy().item(), "kl": kl, "update_iters_done": passes}

    def _rule_step(self, mb, extra, rule, extra_loss, penalty_grad) -> tuple[torch.Tensor, bool]:
        """``_replaced_step`` with the mechanism's loss in closed form (``surrogate_gradient``):
        the three networks in one batched pass, the actor's gradient by hand."""
        critics = critic_samples(mb, extra)
        obs = mb["obs"] if extra is None else torch.cat([mb["obs"], extra["obs"]])
        losses = self.nets.rule_gradients(obs, lambda mean, log_std: rule(mb, extra, mean, log_std),
                                          torch.stack([critics["ret_r"], critics["ret_c"]]))
        if extra_loss is not None:
            extra_loss.backward()
        if penalty_grad is not None:
            self.nets.actor_grads.add_(penalty_grad)
        ok = self.gradients_finite(losses if extra_loss is None else losses.sum() + extra_loss.detach())
        if ok:
            self.nets.step()
        return losses, ok

    def _replaced_step(self, mb, extra, loss_pi, extra_loss, penalty_grad) -> tuple[torch.Tensor, bool]:
        """One step on a mechanism's actor loss plus the critics' regression (on replayed
        targets too, as ``ppo_loss``), by autograd; (loss_pi, loss_v, loss_c, 0) and whether it was taken."""
        loss_v, loss_c = self.critic_losses(critic_samples(mb, extra))
        total = loss_pi + loss_v + loss_c + (0.0 if extra_loss is None else extra_loss)
        self.nets.zero_grad()
        total.backward()
        if penalty_grad is not None:
            self.nets.actor_grads.add_(penalty_grad)
        ok = self.gradients_finite(total)
        if ok:
            self.nets.step()
        return torch.stack([loss_pi.detach(), loss_v.detach(), loss_c.detach(), torch.zeros(())]), ok
