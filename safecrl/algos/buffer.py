"""Rollout storage for one epoch and generalised advantage estimation.

Data is laid out [T, N] (time x parallel env). The last row may be only partly filled
when the epoch's step budget is not a multiple of N (task switches land on exact global
steps); ``valid`` marks the filled entries. ``values`` has T + 1 rows: row t + 1 holds the
value of the state reached after row t, so row T bootstraps the unfinished episodes, and
for an env that did not step in the last row its (unused) value there is the bootstrap.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch


class Minibatch(Mapping):
    """One minibatch of a pass, read like a dict of tensors. A key's rows are gathered for the
    whole pass when some minibatch first reads it (``index_select`` in ``perm`` order, then one
    split into views): keys nobody reads (PPO's batch carries a dozen, its step reads six) cost
    nothing, and every key read gives the values an eager gather would."""

    __slots__ = ("_pass", "_index")

    def __init__(self, pass_rows: "_PassRows", index: int):
        self._pass, self._index = pass_rows, index

    def __getitem__(self, key: str) -> torch.Tensor:
        return self._pass.chunks(key)[self._index]

    def __iter__(self):
        return iter(self._pass.data)

    def __len__(self) -> int:
        return len(self._pass.data)


class _PassRows:
    """A pass's gathered and split tensors, by key, made on first use."""

    __slots__ = ("data", "perm", "size", "_chunks")

    def __init__(self, data: dict[str, torch.Tensor], perm: torch.Tensor, size: int):
        self.data, self.perm, self.size, self._chunks = data, perm, size, {}

    def chunks(self, key: str) -> tuple[torch.Tensor, ...]:
        chunks = self._chunks.get(key)
        if chunks is None:
            chunks = self._chunks[key] = torch.split(torch.index_select(self.data[key], 0, self.perm), self.size)
        return chunks


def shuffled_minibatches(data: dict[str, torch.Tensor], perm: torch.Tensor, size: int):
    """One pass's minibatches over ``data`` in ``perm`` order (``Minibatch`` mappings of the
    same keys). Each tensor read is gathered once per pass with ``index_select`` (the same copy
    as ``tensor[perm]`` at a fifth of its time for rows of 53 floats) and split into views (one
    split per tensor instead of a slice per tensor and minibatch: the same values, for a
    fraction of the Python calls)."""
    rows = _PassRows(data, perm, size)
    for index in range(-(-len(perm) // size)):
        yield Minibatch(rows, index)


class RolloutBuffer:
    def __init__(self, rows: int, num_envs: int, obs_dim: int, act_dim: int):
        shape = (rows, num_envs)
        self.rows, self.num_envs = rows, num_envs
        self.obs = np.zeros((*shape, obs_dim), dtype=np.float32)  # normalised, as the actor saw it
        self.raw_obs = np.zeros((*shape, obs_dim), dtype=np.float32)  # as the env gave it
        self.act = np.zeros((*shape, act_dim), dtype=np.float32)  # unclipped sample
        self.act_mean = np.zeros((*shape, act_dim), dtype=np.float32)  # for the KL early stop
        self.logp = np.zeros(shape, dtype=np.float32)
        self.reward = np.zeros(shape, dtype=np.float32)
        self.cost = np.zeros(shape, dtype=np.float32)
        self.value_r = np.zeros((rows + 1, num_envs), dtype=np.float32)
        self.value_c = np.zeros((rows + 1, num_envs), dtype=np.float32)
        self.terminated = np.zeros(shape, dtype=bool)  # true end: no bootstrap
        self.done = np.zeros(shape, dtype=bool)  # episode ended here (terminated or truncated)
        # value of the final observation where an episode was truncated (time limit)
        self.bootstrap_r = np.zeros(shape, dtype=np.float32)
        self.bootstrap_c = np.zeros(shape, dtype=np.float32)
        self.valid = np.zeros(shape, dtype=bool)
        self.log_std = None  # actor log-std at collection time
        self.adv_r = None  # [T, N] GAE advantages before standardisation, set by the update

    def next_values(self, values: np.ndarray, bootstrap: np.ndarray) -> np.ndarray:
        """V(s_{t+1}) per entry: the next row's value, or the final obs's value at a truncation."""
        truncated = self.done & ~self.terminated
        return np.where(truncated, bootstrap, values[1:])

    def advantages(self, rewards: np.ndarray, values: np.ndarray, bootstrap: np.ndarray,
                   gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray]:
        """GAE(lambda) advantages and lambda-returns, both [T, N]; zero where not valid."""
        next_v = self.next_values(values, bootstrap)
        delta = rewards + gamma * next_v * ~self.terminated - values[:-1]
        delta = np.where(self.valid, delta, 0.0)
        carry = gamma * lam * ~self.done
        adv = np.zeros_like(delta)
        running = np.zeros(self.num_envs, dtype=np.float32)
        for t in range(self.rows - 1, -1, -1):
            running = delta[t] + carry[t] * running
            adv[t] = running
        return adv, adv + values[:-1]

    def flat(self, **arrays: np.ndarray) -> dict[str, torch.Tensor]:
        """Valid entries of the given [T, N, ...] arrays, flattened to torch tensors."""
        mask = self.valid
        return {k: torch.as_tensor(np.ascontiguousarray(v[mask])) for k, v in arrays.items()}
