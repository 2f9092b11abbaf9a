"""Actor, critics and the observation normaliser."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}
# orthogonal: hidden gain sqrt(2), zero biases, a small actor output (the reference library's);
# torch_default: nn.Linear's own uniform init, which the paper's released code keeps
WEIGHT_INITS = ("orthogonal", "torch_default")
LOG_2PI = math.log(2 * math.pi)


def mlp(sizes: list[int], activation: str, output_gain: float,
        weight_init: str = "orthogonal") -> nn.Sequential:
    """Fully connected net; ``weight_init`` one of WEIGHT_INITS (orthogonal: hidden gain
    sqrt(2), the chosen output gain, zero biases)."""
    if weight_init not in WEIGHT_INITS:
        raise ValueError(f"algo.weight_init={weight_init!r}: allowed: {', '.join(WEIGHT_INITS)}")
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 1):
        linear = nn.Linear(sizes[i], sizes[i + 1])
        last = i == len(sizes) - 2
        if weight_init == "orthogonal":
            nn.init.orthogonal_(linear.weight, gain=output_gain if last else math.sqrt(2))
            nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not last:
            layers.append(ACTIVATIONS[activation]())
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """Diagonal Gaussian policy with a state-independent log standard deviation."""

    def __init__(self, obs_dim: int, act_dim: int, hidden_sizes: list[int], activation: str,
                 log_std_init: float = 0.0, weight_init: str = "orthogonal"):
        super().__init__()
        self.mean = mlp([obs_dim, *hidden_sizes, act_dim], activation, output_gain=0.01,
                        weight_init=weight_init)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))
        self.act_dim = act_dim

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi(act | obs): the module's call is its log-likelihood (for torch.func)."""
        return self.log_prob(obs, act)

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.mean(obs), self.log_std.exp(), validate_args=False)

    def masked_mean(self, obs: torch.Tensor, keep: torch.Tensor) -> torch.Tensor:
        """The mean action with every parameter where the flat 0/1 ``keep`` (``parameters()``
        order) is 0 read as 0: a task's view of the actor (PackNet); the module is left as it is."""
        sizes = [p.numel() for p in self.parameters()]
        params = {name: (p.reshape(-1) * k).view_as(p)
                  for (name, p), k in zip(self.named_parameters(), keep.split(sizes))}
        mean_params = {name[len("mean."):]: v for name, v in params.items() if name.startswith("mean.")}
        return torch.func.functional_call(self.mean, mean_params, (obs,))

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi(act | obs), summed over action dims (written out: ~2x fewer ops than Normal)."""
        z = (act - self.mean(obs)) * torch.exp(-self.log_std)
        return -0.5 * z.pow(2).sum(-1) - self.log_std.sum() - 0.5 * LOG_2PI * self.act_dim

    def entropy(self) -> torch.Tensor:
        """Entropy of the Gaussian; the same for every state since the std is state-independent."""
        return (self.log_std + 0.5 * (1.0 + LOG_2PI)).sum()


class Critic(nn.Module):
    def __init__(self, obs_dim: int, hidden_sizes: list[int], activation: str,
                 weight_init: str = "orthogonal"):
        super().__init__()
        self.net = mlp([obs_dim, *hidden_sizes, 1], activation, output_gain=1.0, weight_init=weight_init)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).squeeze(-1)


class RunningNormalizer:
    """Running mean/variance of observations (parallel Welford); output clipped to +-clip
    (``clip=None``: not clipped, as Gymnasium's NormalizeObservation). The std is
    sqrt(var + eps), so its floor is sqrt(eps) = 1e-4, as in Gymnasium (and the paper's code)."""

    def __init__(self, size: int, clip: float | None = 5.0, eps: float = 1e-8):
        self.mean = np.zeros(size)
        self.var = np.ones(size)
        self.count = 0.0
        self.clip, self.eps = clip, eps

    def snapshot(self, state: dict | None = None) -> "RunningNormalizer":
        """A separate normaliser with this one's clip and eps and its statistics (or ``state``'s):
        frozen, in that later updates of this one leave it alone."""
        copy = RunningNormalizer(len(self.mean), self.clip, self.eps)
        copy.load_state_dict(self.state_dict() if state is None else state)
        return copy

    def update(self, batch: np.ndarray) -> None:
        n = batch.shape[0]
        if n == 1:  # one env copy (the paper's protocol): the lines below with n = 1, b_var = 0 spelled
            total = self.count + 1  # out, the same roundings for fewer array operations
            delta = batch[0] - self.mean
            self.mean = self.mean + delta / total
            self.var = (self.var * self.count + delta**2 * self.count / total) / total
            self.count = total
            return
        b_mean, b_var = batch.mean(0), batch.var(0)
        total = self.count + n
        delta = b_mean - self.mean
        self.mean = self.mean + delta * n / total
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
        self.var = m2 / total
        self.count = total

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        normalized = (obs - self.mean) / np.sqrt(self.var + self.eps)
        return normalized if self.clip is None else np.clip(normalized, -self.clip, self.clip)

    def state_dict(self) -> dict:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.mean = np.array(state["mean"], dtype=np.float64)  # a NumPy array or a tensor
        self.var = np.array(state["var"], dtype=np.float64)
        self.count = float(state["count"])


def normalize_per_step(normalizer: RunningNormalizer | None, values: np.ndarray,
                       valid: np.ndarray) -> np.ndarray:
    """A rollout's [T, N] scalars (rewards or costs) standardised as a per-step env wrapper would
    have: row by row in collection order, each row's valid entries first added to the running
    statistics, then standardised by them. ``normalizer=None``: the values unchanged."""
    if normalizer is None:
        return values
    out = values.copy()
    for t in np.flatnonzero(valid.any(1)):
        row = values[t, valid[t]][:, None].astype(np.float64)
        normalizer.update(row)
        out[t, valid[t]] = normalizer(row)[:, 0]
    return out
