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


class GaussianFisher:
    """v -> F v: the Fisher information of the diagonal Gaussian policy (state-independent
    log-std) at its current parameters, averaged over ``obs``, times a vector in the order of
    ``actor.parameters()``. It is the Hessian of the trust region's KL(old || new) where new =
    old, the point TRPO's conjugate gradient works at: J^T diag(1/sigma^2) J on the mean's
    parameters (J the mean's Jacobian, one forward tangent and one backward pass of the MLP),
    2 on each log-std, no cross terms; ``kl_action_dims="mean"`` divides by the action's dims.
    The same mathematics as double backward through the KL, in another rounding, at about a
    third of its cost: the activations are computed once and every product reuses them."""

    def __init__(self, actor, obs: torch.Tensor, kl_action_dims: str = "sum"):
        linears = [m for m in actor.mean if isinstance(m, torch.nn.Linear)]
        tanh = not any(isinstance(m, torch.nn.ReLU) for m in actor.mean)  # the activations: tanh or relu
        self.weights = [layer.weight.detach() for layer in linears]
        self.inputs, self.slopes = [obs], []  # each layer's input; each hidden activation's derivative
        with torch.no_grad():
            h = obs
            for layer in linears[:-1]:
                z = torch.addmm(layer.bias, h, layer.weight.t())
                h = torch.tanh(z) if tanh else torch.relu(z)
                self.slopes.append(1.0 - h * h if tanh else (z > 0).to(z.dtype))
                self.inputs.append(h)
            per_dim = 1.0 / (actor.act_dim if kl_action_dims == "mean" else 1)
            # 1/sigma^2 per dim, the states' mean taken in the backward pass's sums; the log-std's
            # 2 is the same in every state
            self.mean_scale = torch.exp(-2.0 * actor.log_std.detach()) * (per_dim / len(obs))
            self.log_std_scale = 2.0 * per_dim
        names = [name for name, _ in actor.named_parameters()]
        self.sizes = [p.numel() for p in actor.parameters()]
        self.log_std_index = names.index("log_std")
        # parameters() order -> (layer, weight or bias) of the mean's MLP
        self.slots = {i: (linears.index(actor.get_submodule(name.rsplit(".", 1)[0])), name.endswith("bias"))
                      for i, name in enumerate(names) if name != "log_std"}

    @torch.no_grad()
    def __call__(self, v: torch.Tensor) -> torch.Tensor:
        parts = v.split(self.sizes)
        dw = [None] * len(self.weights)
        db = [None] * len(self.weights)
        for i, (layer, is_bias) in self.slots.items():
            if is_bias:
                db[layer] = parts[i]
            else:
                dw[layer] = parts[i].view_as(self.weights[layer])
        # forward tangent of the mean: d mean = J v
        t = torch.addmm(db[0], self.inputs[0], dw[0].t())
        for layer in range(1, len(self.weights)):
            t = torch.addmm(db[layer], t * self.slopes[layer - 1], self.weights[layer].t())
            t.addmm_(self.inputs[layer], dw[layer].t())
        # back through the MLP: J^T diag(1/sigma^2) J v
        u = t * self.mean_scale
        grads_w = [None] * len(self.weights)
        grads_b = [None] * len(self.weights)
        for layer in range(len(self.weights) - 1, -1, -1):
            grads_w[layer] = u.t() @ self.inputs[layer]
            grads_b[layer] = u.sum(0)
            if layer:
                u = (u @ self.weights[layer]) * self.slopes[layer - 1]
        out = []
        for i in range(len(self.sizes)):
            if i == self.log_std_index:
                out.append(parts[i] * self.log_std_scale)
            else:
                layer, is_bias = self.slots[i]
                out.append(grads_b[layer] if is_bias else grads_w[layer].reshape(-1))
        return torch.cat(out)
