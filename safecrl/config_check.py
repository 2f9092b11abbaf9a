"""Check a composed config before any training, with one-line errors naming the key."""

from __future__ import annotations

import difflib
import importlib
import inspect

from omegaconf import DictConfig, ListConfig

from safecrl.algos.networks import ACTIVATIONS


class ConfigError(ValueError):
    pass


def _positive_int(cfg: DictConfig, key: str) -> None:
    value = cfg
    for part in key.split("."):
        value = value.get(part) if isinstance(value, DictConfig) else None
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"{key}={value!r}: must be a positive integer")


def _switch(cfg: DictConfig, key: str) -> None:
    group, _, name = key.partition(".")
    value = cfg[group].get(name, False)  # absent: the constructor's default
    if not isinstance(value, bool):
        raise ConfigError(f"{key}={value!r}: allowed: true, false")


def constructor_keys(target: str) -> set[str] | None:
    """The keyword arguments a ``_target_`` class accepts, through its base classes' __init__
    (``**kwargs`` passes on to the next); None when it takes any keyword at all."""
    module, _, name = target.rpartition(".")
    cls = getattr(importlib.import_module(module), name)
    if hasattr(cls, "config_keys"):  # a base: its settings objects' fields and its own arguments
        return cls.config_keys()
    keys: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in klass.__dict__:
            continue
        params = inspect.signature(klass.__dict__["__init__"]).parameters.values()
        keys |= {p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)} - {"self"}
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            return keys
    return None


def _known_keys(cfg: DictConfig, group: str, passed: set[str]) -> None:
    """Every key of a group names an argument of its class (safecrl's own classes only): a typo
    is refused here, with the nearest names, not by the constructor after the envs are built."""
    target = cfg[group].get("_target_")
    if not isinstance(target, str) or not target.startswith("safecrl."):
        return
    allowed = constructor_keys(target)
    if allowed is None:
        return
    allowed -= passed  # what the runner passes itself (obs_dim, mechanisms, seed, ...)
    for key in cfg[group]:
        if key != "_target_" and key not in allowed:
            near = [a for a in sorted(allowed) if key in a.split("_")]  # lr -> actor_lr, critic_lr
            near += [a for a in difflib.get_close_matches(key, sorted(allowed), n=3, cutoff=0.6) if a not in near]
            hint = f"did you mean {' or '.join(near)}? " if near else ""
            raise ConfigError(f"{group}.{key}: not a key of {target.rsplit('.', 1)[1]}; {hint}"
                              f"(python -m safecrl --cfg job lists every key of {group})")


# what the runner passes to each group's class itself: never a config key
PASSED = {"algo": {"obs_dim", "act_dim", "act_low", "act_high", "mechanisms", "total_steps", "seed"},
          "safety_mechanism": set(), "continual_mechanism": set()}


def _conventions_complete(cfg: DictConfig) -> None:
    """A conventions file of one's own must set every switch: the modules' configs read each
    one from ``conventions`` (conf/conventions/safecrl.yaml lists them with their defaults)."""
    from omegaconf import OmegaConf

    from safecrl.paths import CONFIG_PATH

    every = OmegaConf.load(CONFIG_PATH / "conventions" / "safecrl.yaml")
    have = cfg.get("conventions") or {}
    missing = [f"{group}.{key}" for group, keys in every.items() for key in keys
               if group not in have or key not in have[group]]
    if missing:
        raise ConfigError(f"conventions: lacks {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}; "
                          "start a conventions file from safecrl's: defaults: [safecrl, _self_]")


def check_config(cfg: DictConfig) -> None:
    _conventions_complete(cfg)
    for group, passed in PASSED.items():
        _known_keys(cfg, group, passed)
    for key in ("metrics.window", "metrics.boundary_episodes", "num_envs", "torch_threads",
                "env.max_episode_steps", "algo.steps_per_epoch", "algo.update_iters", "algo.batch_size",
                "checkpoint.every_steps", "checkpoint.keep", "eval.every_steps", "eval.episodes"):
        _positive_int(cfg, key)
    for key in ("algo.obs_normalize", "algo.reward_normalize", "algo.cost_normalize", "algo.action_clip"):
        _switch(cfg, key)
    if cfg.objective.kind not in ("return", "return_minus_cost", "continual"):
        raise ConfigError(f"objective.kind={cfg.objective.kind!r}: allowed: return, return_minus_cost, continual")
    if cfg.fault.on_nan not in ("stop", "skip"):
        raise ConfigError(f"fault.on_nan={cfg.fault.on_nan!r}: allowed: stop, skip")
    limit = cfg.safety_mechanism.get("cost_limit")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, float)) or limit < 0):
        raise ConfigError(f"safety_mechanism.cost_limit={limit!r}: must be a number >= 0 "
                          "(set per env with env.cost_limit)")
    if not isinstance(cfg.seed, int) or isinstance(cfg.seed, bool) or cfg.seed < 0:
        raise ConfigError(f"seed={cfg.seed!r}: must be a non-negative integer")
    tasks = cfg.task_sequence.tasks
    if not isinstance(tasks, ListConfig) or len(tasks) == 0:
        raise ConfigError(f"task_sequence.tasks={tasks!r}: must be a non-empty list of task names")
    steps = cfg.task_sequence.steps_per_task
    budgets = list(steps) if isinstance(steps, ListConfig) else [steps]
    if any(isinstance(s, bool) or not isinstance(s, int) or s < 1 for s in budgets):
        raise ConfigError(f"task_sequence.steps_per_task={steps!r}: must be a positive integer "
                          "(or one per task)")
    if isinstance(steps, ListConfig) and len(steps) != len(tasks):
        raise ConfigError(f"task_sequence.steps_per_task has {len(steps)} entries for "
                          f"{len(tasks)} tasks")
    hidden = cfg.algo.hidden_sizes
    if (not isinstance(hidden, ListConfig) or len(hidden) == 0
            or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hidden)):
        raise ConfigError(f"algo.hidden_sizes={hidden!r}: must be a non-empty list of positive ints")
    if cfg.algo.get("activation", "tanh") not in ACTIVATIONS:
        raise ConfigError(f"algo.activation={cfg.algo.activation!r}: allowed: {', '.join(ACTIVATIONS)}")
    if cfg.algo.get("lr_schedule", "constant") not in ("constant", "linear"):
        raise ConfigError(f"algo.lr_schedule={cfg.algo.lr_schedule!r}: allowed: constant, linear")
    horizon = cfg.algo.get("lr_schedule_steps")
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1):
        raise ConfigError(f"algo.lr_schedule_steps={horizon!r}: must be a positive integer (env steps) or null "
                          "(the whole run)")
