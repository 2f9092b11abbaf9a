"""The diagonal Gaussian policy's terms in closed form, with their gradients: what a mechanism's
own actor loss is built of when it skips autograd (FOCOPS, CUP; ``FlatNetworks.rule_gradients``)."""

from __future__ import annotations

import math

import torch

LOG_2PI = math.log(2 * math.pi)


def gaussian_kl_terms(mean: torch.Tensor, log_std: torch.Tensor, ref_mean: torch.Tensor,
                      ref_log_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """KL(N(mean, e^log_std) || N(ref_mean, e^ref_log_std)) per row, summed over the action's
    dimensions, with its gradients: d/d mean per row [rows, A], and d/d log_std [A], the same
    for every row (one log-std for all states). ``log_std``, ``ref_log_std``: [A]."""
    var_ratio = torch.exp(2.0 * (log_std - ref_log_std))
    scaled = (mean - ref_mean) * torch.exp(-2.0 * ref_log_std)
    kl = 0.5 * ((mean - ref_mean) * scaled + var_ratio - 1.0).sum(-1) - (log_std - ref_log_std).sum()
    return kl, scaled, var_ratio - 1.0


def likelihood_ratio_terms(mean: torch.Tensor, log_std: torch.Tensor, act: torch.Tensor,
                           logp_old: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """pi(act | s) / exp(logp_old) per row for the Gaussian N(mean, e^log_std), with its
    gradients per row: d/d mean [rows, A] and d/d log_std [rows, A]."""
    inv_std = torch.exp(-log_std)
    z = (act - mean) * inv_std
    log_prob = -0.5 * (z * z).sum(-1) - log_std.sum() - 0.5 * LOG_2PI * mean.shape[-1]
    ratio = torch.exp(log_prob - logp_old).unsqueeze(-1)
    return ratio[..., 0], ratio * z * inv_std, ratio * (z * z - 1.0)
