"""PPO: clipped surrogate with a target-KL early stop, on the shared on-policy base."""

from __future__ import annotations

import torch

from safecrl.algos.base import OnPolicyBase


class PPO(OnPolicyBase):
    def __init__(self, *args, clip: float = 0.2, entropy_coef: float = 0.0, target_kl: float = 0.02,
                 **kwargs):
        super().__init__(*args, **kwargs)
        self.clip, self.entropy_coef, self.target_kl = clip, entropy_coef, target_kl

    def _optimize(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        n = len(batch["obs"])
        data = {k: v for k, v in batch.items() if k != "log_std"}
        totals = torch.zeros(4)  # loss_pi, loss_v, loss_c, clip fraction
        steps, kl, passes = 0, 0.0, 0
        for _ in range(self.update_iters):
            perm = torch.from_numpy(self.rng.permutation(n))
            shuffled = {k: v[perm] for k, v in data.items()}  # one gather per pass, then views
            for start in range(0, n, self.batch_size):
                mb = {k: v[start:start + self.batch_size] for k, v in shuffled.items()}
                loss_v, loss_c = self.critic_losses(mb)

                log_prob = self.actor.log_prob(mb["obs"], mb["act"])
                ratio = torch.exp(log_prob - mb["logp"])
                clipped = torch.clamp(ratio, 1 - self.clip, 1 + self.clip)
                loss_pi = -torch.min(ratio * mb["adv"], clipped * mb["adv"]).mean()
                if self.entropy_coef:
                    loss_pi = loss_pi - self.entropy_coef * self.actor.entropy()

                # actor and critics have disjoint parameters: one backward serves both
                self.gradient_step(loss_pi + self.extra_actor_loss(mb, log_prob) + loss_v + loss_c)

                with torch.no_grad():
                    clip_frac = ((ratio - 1).abs() > self.clip).float().mean()
                    totals += torch.stack([loss_pi, loss_v, loss_c, clip_frac]).detach()
                steps += 1
            passes += 1
            kl = self.kl_from_old(batch)
            if kl > self.target_kl:  # early stop after a full pass, as the reference library does
                break
        loss_pi, loss_v, loss_c, clip_frac = (totals / max(steps, 1)).tolist()
        return {"loss_pi": loss_pi, "loss_v": loss_v, "loss_c": loss_c, "clip_frac": clip_frac,
                "entropy": self.actor.entropy().item(), "kl": kl, "update_iters_done": passes}
