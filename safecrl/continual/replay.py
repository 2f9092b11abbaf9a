"""Experience replay: a reservoir of past samples; with its behaviour-cloning terms, CLEAR.

Each epoch's samples (observation, action, behaviour log-prob, and the advantage the actor
maximised) enter a reservoir buffer that keeps a uniform sample of everything seen. Each actor
minibatch is then matched by replayed samples, 50/50 by default, handed to the base through the
``surrogate_samples`` hook: it scores them with its own surrogate (PPO's clipped one, in the
same fused pass as the minibatch; TRPO's, one draw per epoch) against their stored log-probs.

Memory is float32 with each observation stored once and no next-observation copy:
4 * (obs_dim + act_dim + 2) bytes per transition (Ant: 460 B, so 5M transitions = 2.3 GB;
+8 B with ``critic_targets``), committed by the OS only as the buffer fills.

Conventions (docs/conventions.md; the paper's code, ``clear.py``, in brackets):
- ``critic_targets``: the critics also regress on the replayed samples' stored lambda-returns
  [true] or learn from current data only [safecrl: false];
- ``draw``: fresh replayed samples for every minibatch [safecrl: per_minibatch], or one
  epoch-sized draw (without replacement) shuffled anew for each pass [per_epoch];
- ``insert``: the epoch's samples enter the reservoir after the update [safecrl: after_update]
  or before it, so an epoch can replay its own samples [during_collection];
- ``stored_obs``: raw observations, normalised with the current statistics when replayed
  [safecrl: raw], or as normalised when collected [normalized];
- ``stored_advantage``: the advantage the actor maximised, standardised over its finished epoch
  [safecrl: epoch], or the reward advantage standardised when its episode ended, over the
  whole epoch buffer as it was then [episode_end]: ``clear.py`` stores each finished path from
  ``buffer.get(dont_reset=True)``, whose statistics span this epoch's finished paths and, in
  every other slot, the previous epoch's advantages (zeros in the first epoch). The released
  replay has no safety mechanism, so episode_end stores no safety term.

CLEAR (Rolnick et al. 2019) adds behaviour cloning on the replayed samples, which the paper's
replay leaves out (``algo=exp_replay`` is the paper's method, ``algo=clear`` the full one):
- ``policy_cloning``: the weight of KL(behaviour policy || current policy) on the replayed
  states, an extra actor loss; the behaviour policy's mean and log-std are stored with each
  sample (+8 B per action dimension). CLEAR's weight: 0.01.
- ``value_cloning``: the critics regress on the replayed states toward the values they gave
  those states when they were collected (stored, +8 B), each replayed sample weighted like one
  of the batch's own (the base's mean over both). CLEAR weights its value cloning (0.005)
  apart from its value loss; the hook has no weight of its own, so this one is the base's.
"""

from __future__ import annotations

import numpy as np
import torch

from safecrl.algos.hooks import Mechanism

DRAWS = ("per_minibatch", "per_epoch")
INSERTS = ("after_update", "during_collection")
STORED_OBS = ("raw", "normalized")
STORED_ADVANTAGES = ("epoch", "episode_end")


def standardized_at_episode_ends(raw: np.ndarray, valid: np.ndarray, done: np.ndarray,
                                 previous: np.ndarray) -> np.ndarray:
    """[T, N] advantages as the released ``clear.py`` stored them. Each env's path is standardised
    when it ends (the epoch's last step for a path still running; envs in index order within a
    step) by the mean and unbiased std of the whole buffer then: this epoch's raw advantages in
    the slots of the paths ended so far, ``previous`` (the last epoch's) in the others."""
    slots = np.where(valid, previous, 0.0).astype(np.float64)
    n = int(valid.sum())
    total, squares = slots[valid].sum(), np.square(slots[valid]).sum()  # kept as slots change
    out = np.zeros(raw.shape, dtype=np.float32)
    start = np.zeros(raw.shape[1], dtype=np.int64)
    ends = {(int(t), int(i)) for t, i in zip(*np.nonzero(done & valid))}
    ends |= {(int(np.flatnonzero(valid[:, i])[-1]), i) for i in range(raw.shape[1]) if valid[:, i].any()}
    for t, i in sorted(ends):  # by step, then env: the released loop's order
        rows = slice(start[i], t + 1)
        new, old = raw[rows, i].astype(np.float64), slots[rows, i]
        total += new.sum() - old.sum()
        squares += np.square(new).sum() - np.square(old).sum()
        slots[rows, i] = new
        mean = total / n
        std = np.sqrt(max(squares - total * mean, 0.0) / max(n - 1, 1))
        out[rows, i] = (new - mean) / (std + 1e-8)
        start[i] = t + 1
    return out


class ReservoirBuffer:
    """Uniform sample of a stream (Vitter's algorithm R, vectorised per batch)."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int = 0,
                 targets: bool = False, behaviour: bool = False):
        """``targets``: also keep a reward and a cost target per sample (the critics'
        lambda-returns or, for value cloning, their values); ``behaviour``: also the behaviour
        policy's mean and log-std (policy cloning)."""
        self.capacity = int(capacity)
        self.data = {
            "obs": np.zeros((capacity, obs_dim), dtype=np.float32),  # lazily committed zeros
            "act": np.zeros((capacity, act_dim), dtype=np.float32),
            "logp": np.zeros(capacity, dtype=np.float32),
            "adv": np.zeros(capacity, dtype=np.float32),
        }
        if targets:
            self.data["ret_r"] = np.zeros(capacity, dtype=np.float32)
            self.data["ret_c"] = np.zeros(capacity, dtype=np.float32)
        if behaviour:
            self.data["act_mean"] = np.zeros((capacity, act_dim), dtype=np.float32)
            self.data["log_std"] = np.zeros((capacity, act_dim), dtype=np.float32)
        self.size = 0  # filled slots
        self.seen = 0  # items offered so far
        self.rng = np.random.default_rng(seed)

    @property
    def bytes_per_transition(self) -> int:
        return sum(a.itemsize * (a[0].size if a.ndim > 1 else 1) for a in self.data.values())

    def add(self, **batch: np.ndarray) -> None:
        n = len(batch["obs"])
        fill = min(self.capacity - self.size, n)  # free slots take the first items
        for k, v in batch.items():
            self.data[k][self.size:self.size + fill] = v[:fill]
        # item t (0-based count of all items) replaces a random slot with probability capacity/(t+1)
        t = self.seen + np.arange(fill, n)
        slot = self.rng.integers(0, t + 1)
        keep = slot < self.capacity
        for k, v in batch.items():
            self.data[k][slot[keep]] = v[fill:][keep]  # on repeated slots the later item wins
        self.size += fill
        self.seen += n

    def state_dict(self) -> dict:
        """The filled part of the reservoir and its sampler (a checkpoint holds every item)."""
        return {"data": {k: torch.from_numpy(v[:self.size]) for k, v in self.data.items()},  # no copy
                "size": self.size, "seen": self.seen, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.seen = state["size"], state["seen"]
        for k, v in state["data"].items():
            self.data[k][:self.size] = v.numpy()
        self.rng.bit_generator.state = state["rng"]

    def sample(self, k: int, replace: bool = True) -> dict[str, torch.Tensor]:
        """k stored samples, drawn with replacement (or, ``replace=False``, min(k, size)
        distinct ones)."""
        if replace:
            idx = self.rng.integers(0, self.size, k)
        else:
            idx = self.rng.choice(self.size, min(k, self.size), replace=False)
        return {name: torch.from_numpy(arr[idx]) for name, arr in self.data.items()}


class ExperienceReplay(Mechanism):
    name = "continual"

    # replayed samples are gathered from the reservoir this many minibatches' worth at a time
    POOL_MINIBATCHES = 64

    def __init__(self, capacity: int = 5_000_000, replay_fraction: float = 0.5, seed: int = 0,
                 critic_targets: bool = False, draw: str = "per_minibatch",
                 insert: str = "after_update", stored_obs: str = "raw", stored_advantage: str = "epoch",
                 policy_cloning: float = 0.0, value_cloning: bool = False):
        if not 0.0 <= replay_fraction < 1.0:
            raise ValueError(f"continual_mechanism.replay_fraction={replay_fraction}: must be in [0, 1)")
        if policy_cloning < 0:
            raise ValueError(f"continual_mechanism.policy_cloning={policy_cloning}: must be >= 0")
        if critic_targets and value_cloning:
            raise ValueError("continual_mechanism.value_cloning=true: the critics' replayed targets are "
                             "either stored returns (critic_targets) or stored values (value_cloning), not both")
        for key, value, allowed in (("draw", draw, DRAWS), ("insert", insert, INSERTS),
                                    ("stored_obs", stored_obs, STORED_OBS),
                                    ("stored_advantage", stored_advantage, STORED_ADVANTAGES)):
            if value not in allowed:
                raise ValueError(f"continual_mechanism.{key}={value!r}: allowed: {', '.join(allowed)}")
        self.capacity, self.replay_fraction, self.seed = capacity, replay_fraction, seed
        self.critic_targets, self.draw, self.insert, self.stored_obs = (
            bool(critic_targets), draw, insert, stored_obs)
        self.stored_advantage = stored_advantage
        self._previous_adv: np.ndarray | None = None  # episode_end: the last epoch's [T, N] raw advantages
        self.policy_cloning, self.value_cloning = float(policy_cloning), bool(value_cloning)
        self._behaviour: dict[str, torch.Tensor] | None = None  # this step's replayed behaviour policy
        self.last_policy_kl = 0.0
        self.buffer: ReservoirBuffer | None = None
        self.replayed = 0
        self.current = 0
        self._pool: dict[str, torch.Tensor] | None = None  # sampled and normalised, not yet used
        self._pool_pos = 0
        self._pending_insert = False  # insert="during_collection": this epoch not stored yet

    def bind(self, learner) -> None:
        super().bind(learner)
        self.buffer = ReservoirBuffer(self.capacity, learner.obs_dim, learner.act_dim, self.seed,
                                      targets=self.critic_targets or self.value_cloning,
                                      behaviour=self.policy_cloning > 0)

    def surrogate_samples(self, batch):
        if self._pending_insert:  # the epoch enters before its first replayed minibatch
            self._store(self.learner.batch)
            self._pending_insert = False
        self._behaviour = None
        if self.buffer.size == 0 or self.replay_fraction == 0:
            return None
        n = len(batch["obs"])
        k = max(1, round(n * self.replay_fraction / (1 - self.replay_fraction)))  # k : n mix
        self.replayed += k
        self.current += n
        drawn = self._draw(k)
        if self.policy_cloning:  # kept for this step's actor_loss; the base scores the rest
            self._behaviour = {key: drawn.pop(key) for key in ("act_mean", "log_std")}
            self._behaviour["obs"] = drawn["obs"]
        return drawn

    def actor_loss(self, batch):
        """CLEAR's policy cloning: policy_cloning * KL(behaviour || current), summed over action
        dimensions and averaged over this step's replayed states."""
        if self._behaviour is None:
            return None
        b = self._behaviour
        mean, log_std = self.learner.actor.mean(b["obs"]), self.learner.actor.log_std
        # KL(N(m0, s0) || N(m1, s1)) = log s1/s0 + (s0^2 + (m0 - m1)^2) / (2 s1^2) - 1/2
        kl = (log_std - b["log_std"] + (torch.exp(2 * b["log_std"]) + (b["act_mean"] - mean).pow(2))
              / (2 * torch.exp(2 * log_std)) - 0.5).sum(-1).mean()
        self.last_policy_kl = float(kl.detach())
        return self.policy_cloning * kl

    def _draw(self, k: int) -> dict[str, torch.Tensor]:
        """k replayed samples. Per minibatch: uniform draws with replacement, gathered in bulk
        (one random gather over the big buffer per many minibatches: the same distribution at a
        fraction of the cost). Per epoch: one epoch-sized draw without replacement, taken in a
        fresh order for each pass. Raw observations are normalised with the current statistics."""
        if self._pool is None:
            if self.draw == "per_epoch":
                size = round(len(self.learner.batch["obs"]) * self.replay_fraction / (1 - self.replay_fraction))
                pool = self.buffer.sample(max(size, k), replace=False)
            else:  # minibatch-sized draws come pooled; a whole-epoch draw (TRPO) is taken as is
                pool = self.buffer.sample(k * self.POOL_MINIBATCHES if k <= 1024 else k)
            if self.stored_obs == "raw":
                pool["obs"] = torch.from_numpy(self.learner.normalize(pool["obs"].numpy()))
            self._pool, self._pool_pos = pool, 0
        elif self._pool_pos + k > len(self._pool["obs"]):
            if self.draw == "per_epoch":  # the next pass: the same samples in a new order
                order = torch.from_numpy(self.buffer.rng.permutation(len(self._pool["obs"])))
                self._pool = {key: value[order] for key, value in self._pool.items()}
                self._pool_pos = 0
            else:
                self._pool = None
                return self._draw(k)
        start, self._pool_pos = self._pool_pos, self._pool_pos + k
        return {key: value[start:self._pool_pos] for key, value in self._pool.items()}

    def _store(self, batch: dict[str, torch.Tensor]) -> None:
        fields = {"obs": batch["raw_obs" if self.stored_obs == "raw" else "obs"],
                  "act": batch["act"], "logp": batch["logp"], "adv": batch["adv"]}
        if self.stored_advantage == "episode_end":
            fields["adv"] = torch.from_numpy(self._released_advantages())
        if self.critic_targets:
            fields.update(ret_r=batch["ret_r"], ret_c=batch["ret_c"])
        if self.value_cloning:  # the critics' own values at collection, as their replayed targets
            fields.update(ret_r=batch["value_r"], ret_c=batch["value_c"])
        if self.policy_cloning:
            fields.update(act_mean=batch["act_mean"], log_std=batch["log_std"].expand_as(batch["act_mean"]))
        self.buffer.add(**{k: v.numpy() for k, v in fields.items()})

    def _released_advantages(self) -> np.ndarray:
        """This epoch's stored advantages under ``stored_advantage=episode_end``, flattened as the
        batch is (its valid entries, row-major)."""
        rollout = self.learner.rollout
        previous = self._previous_adv
        if previous is None or previous.shape != rollout.adv_r.shape:
            previous = np.zeros_like(rollout.adv_r)  # the released buffer starts zeroed
        out = standardized_at_episode_ends(rollout.adv_r, rollout.valid, rollout.done, previous)
        self._previous_adv = np.where(rollout.valid, rollout.adv_r, previous).astype(np.float32)
        return out[rollout.valid]

    def before_update(self, stats) -> None:
        self._pool = None  # the buffer and the normaliser changed since the last update
        self._pending_insert = self.insert == "during_collection"

    def after_update(self, stats) -> None:
        if self._pending_insert:  # no replayed minibatch this epoch: store it now
            self._store(self.learner.batch)
            self._pending_insert = False
        if self.insert == "after_update":
            self._store(self.learner.last_batch)

    def state_dict(self):
        state = {"buffer": self.buffer.state_dict()}
        if self._previous_adv is not None:
            state["previous_adv"] = torch.from_numpy(self._previous_adv)
        return state

    def load_state_dict(self, state):
        if state:
            self.buffer.load_state_dict(state["buffer"])
            if "previous_adv" in state:
                self._previous_adv = state["previous_adv"].numpy().copy()

    def log_values(self) -> dict[str, float]:
        total = self.replayed + self.current
        values = {"replay_fraction": self.replayed / total if total else 0.0,
                  "buffer_size": float(self.buffer.size),
                  "buffer_mb": self.buffer.size * self.buffer.bytes_per_transition / 2**20}
        if self.policy_cloning:
            values["policy_kl"] = self.last_policy_kl
        self.replayed = self.current = 0
        return values
