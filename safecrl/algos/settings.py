"""The on-policy base's settings, one object per concern, each field a key of the ``algo`` config
group under the same name (``algo.hidden_sizes`` is ``Networks.hidden_sizes``).

``OnPolicyBase.from_config(**keys)`` sorts a preset's flat keys into these objects; code that
builds a learner by hand may pass the objects themselves::

    PPO(obs_dim, act_dim, low, high, networks=Networks(hidden_sizes=(32, 32)), schedule=Schedule(batch_size=256))
"""

from __future__ import annotations

from dataclasses import dataclass, fields

EPISODE_WINDOW_SCOPES = ("task", "run")
EPISODE_STATS = ("window", "epoch_running_mean")
TIMEOUT_BOOTSTRAPS = ("normalized", "raw_obs")  # the final observation of a truncated episode


def _allowed(key: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"algo.{key}={value!r}: allowed: {', '.join(allowed)}")


@dataclass(frozen=True)
class Schedule:
    """How much each update sees and how often: env steps per epoch (summed over env copies),
    passes over the epoch's data, samples per minibatch (the key keeps its reference name)."""
    steps_per_epoch: int = 20000
    update_iters: int = 40
    batch_size: int = 64


@dataclass(frozen=True)
class Networks:
    """The actor's and both critics' shape and initial weights."""
    hidden_sizes: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    log_std_init: float = 0.0
    weight_init: str = "orthogonal"

    def __post_init__(self):
        object.__setattr__(self, "hidden_sizes", tuple(self.hidden_sizes))


@dataclass(frozen=True)
class Optimization:
    """The one Adam over the three networks: learning rates and their schedule, the critics' L2
    term and where it enters, the gradient clip; ``compile``: the compiled minibatch step, and
    ``compiled_tanh`` its tanh and ``compiled_matmul`` its matrix products (fused.py)."""
    actor_lr: float = 3e-4
    critic_lr: float = 3e-4
    lr_schedule: str = "constant"
    lr_schedule_steps: int | None = None
    critic_l2: float = 1e-3
    critic_l2_placement: str = "after_clip"
    max_grad_norm: float = 40.0
    grad_clip: str = "per_network"
    compile: bool | str = False
    compiled_tanh: str = "rational"
    compiled_matmul: str = "brgemm"


@dataclass(frozen=True)
class Returns:
    """Discounting, GAE and what the critics learn from: rewards' and costs' own gammas and
    lambdas, the critics' input at a time-out, OmniSafe's per-step reward and cost normalisation."""
    gamma: float = 0.99
    cost_gamma: float = 0.99
    gae_lambda: float = 0.95
    cost_gae_lambda: float = 0.95
    timeout_bootstrap: str = "normalized"
    reward_normalize: bool = False
    cost_normalize: bool = False

    def __post_init__(self):
        _allowed("timeout_bootstrap", self.timeout_bootstrap, TIMEOUT_BOOTSTRAPS)


@dataclass(frozen=True)
class Rollout:
    """What the policy sees and sends: observation normalisation and its clip, action clipping."""
    obs_normalize: bool = True
    obs_clip: float | None = 5.0
    action_clip: bool = True


@dataclass(frozen=True)
class EpisodeStats:
    """The finished episodes the mechanisms' statistics average: how many, over what scope,
    and how (the window's mean, or the released code's per-epoch running mean)."""
    episode_window: int = 100
    episode_window_scope: str = "task"
    episode_stats: str = "window"

    def __post_init__(self):
        _allowed("episode_window_scope", self.episode_window_scope, EPISODE_WINDOW_SCOPES)
        _allowed("episode_stats", self.episode_stats, EPISODE_STATS)


# the base's keyword for each settings object
SETTINGS = {"schedule": Schedule, "networks": Networks, "optimization": Optimization, "returns": Returns,
            "rollout": Rollout, "episodes": EpisodeStats}


def setting_keys() -> set[str]:
    return {f.name for kind in SETTINGS.values() for f in fields(kind)}


def split_keys(keys: dict) -> tuple[dict, dict]:
    """A preset's flat ``algo`` keys -> ({keyword: settings object}, the keys no settings object
    has: the subclass's own, e.g. PPO's ``clip``)."""
    settings = {name: kind(**{f.name: keys[f.name] for f in fields(kind) if f.name in keys})
                for name, kind in SETTINGS.items()}
    return settings, {k: v for k, v in keys.items() if k not in setting_keys()}
