"""PPO: clipped surrogate with a target-KL early stop, on the shared on-policy base."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from safecrl.algos.base import OnPolicyBase


class PPO(OnPolicyBase):
    def __init__(self, *args, clip: float = 0.2, entropy_coef: float = 0.0, target_kl: float = 0.02,
                 **kwargs):
        super().__init__(*args, **kwargs)
        self.clip, self.entropy_coef, self.target_kl = clip, entropy_coef, target_kl

    def _optimize(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        n = len(batch["obs"])
        sums = {"loss_pi": 0.0, "loss_v": 0.0, "loss_c": 0.0, "entropy": 0.0, "clip_frac": 0.0}
        steps, kl, iters_done = 0, 0.0, 0
        for _ in range(self.update_iters):
            for idx in np.array_split(self.rng.permutation(n), max(1, round(n / self.batch_size))):
                mb = {k: v[idx] for k, v in batch.items() if k != "log_std"}
                loss_v, loss_c = self.critic_step(mb)

                dist = self.actor.distribution(mb["obs"])
                log_prob = dist.log_prob(mb["act"]).sum(-1)
                ratio = torch.exp(log_prob - mb["logp"])
                clipped = torch.clamp(ratio, 1 - self.clip, 1 + self.clip)
                surrogate = torch.min(ratio * mb["adv"], clipped * mb["adv"]).mean()
                entropy = dist.entropy().sum(-1).mean()
                loss_pi = -surrogate - self.entropy_coef * entropy
                loss = loss_pi + self.extra_actor_loss(mb, log_prob)

                self.actor_optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
                self.actor_optimizer.step()

                steps += 1
                sums["loss_pi"] += loss_pi.item()
                sums["loss_v"] += loss_v
                sums["loss_c"] += loss_c
                sums["entropy"] += entropy.item()
                sums["clip_frac"] += ((ratio - 1).abs() > self.clip).float().mean().item()
            iters_done += 1
            kl = self.kl_from_old(batch)
            if kl > self.target_kl:  # early stop after a full pass, as the reference library does
                break
        info = {k: v / max(steps, 1) for k, v in sums.items()}
        info.update(kl=kl, update_iters_done=iters_done)
        return info
