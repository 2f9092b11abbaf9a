"""Find runs under the given directories, read them, and skip what cannot be used."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import OmegaConf

from safecrl.metrics import log_path, read_csv, run_config_file, write_metrics


@dataclass
class Run:
    path: Path
    env: str
    algo: str  # the preset, with "+mechanism" where a group was overridden
    settings: tuple[str, ...]  # the other overrides that may change results
    seed: int
    tasks: list[str]
    steps_per_task: list[int]
    episodes: pd.DataFrame
    metrics: dict
    evals: pd.DataFrame | None = None
    cost_limit: float | None = None
    skipped_reason: str | None = field(default=None, repr=False)
    config: Any = field(default=None, repr=False)  # the run's resolved config.yaml, as loaded


# overrides that do not change what is being compared: they never split a group
_NEUTRAL = ("seed=", "hydra.", "progress=", "tensorboard=", "logger=", "eval.", "metrics.", "num_envs=",
            "torch_threads=", "trusted_targets=")


def _choices_and_overrides(run_dir: Path):
    """The config-group choices and command-line overrides of a run directory (``.hydra/``) or
    of an exported result (``choices.yaml``, ``overrides.yaml``: the study runner, ``python -m study``)."""
    if (run_dir / ".hydra" / "hydra.yaml").exists():
        choices = OmegaConf.load(run_dir / ".hydra" / "hydra.yaml").hydra.runtime.choices
        return choices, OmegaConf.load(run_dir / ".hydra" / "overrides.yaml")
    return OmegaConf.load(run_dir / "choices.yaml"), OmegaConf.load(run_dir / "overrides.yaml")


def algorithm_label(run_dir: Path) -> tuple[str, tuple[str, ...]]:
    """The preset + each overridden mechanism group, and the run's other settings (overrides
    that may change results), which decide whether runs of one label can be pooled."""
    choices, raw_overrides = _choices_and_overrides(run_dir)
    label = choices.get("algo", "?")
    overrides = [str(o).lstrip("+~") for o in raw_overrides]
    for group in ("safety_mechanism", "continual_mechanism"):
        for override in overrides:
            if override.startswith(f"{group}="):
                label += "+" + override.split("=", 1)[1]
    settings = tuple(sorted(o for o in overrides if not o.startswith(_NEUTRAL) and not o.startswith(
        ("algo=", "env=", "safety_mechanism=", "continual_mechanism="))))
    return label, settings


def load_run(run_dir: Path) -> Run:
    cfg = OmegaConf.load(run_config_file(run_dir))
    episodes = read_csv(run_dir / "episodes.csv")
    missing = {"global_step", "task_index", "task", "return", "cost"} - set(episodes.columns)
    if missing:
        raise ValueError(f"episodes.csv lacks {sorted(missing)}")
    tasks = list(cfg.task_sequence.tasks)
    steps = cfg.task_sequence.steps_per_task
    steps = list(steps) if not isinstance(steps, int) else [steps] * len(tasks)
    if episodes.empty or episodes["global_step"].max() < sum(steps):
        raise ValueError(f"unfinished ({0 if episodes.empty else episodes['global_step'].max():,} "
                         f"of {sum(steps):,} steps)")
    metrics_file = run_dir / "metrics.json"
    if metrics_file.exists():
        metrics = json.loads(metrics_file.read_text())
    else:
        metrics = write_metrics(run_dir, **OmegaConf.to_container(cfg.get("metrics", {}), resolve=True))
    evals = read_csv(run_dir / "eval.csv") if log_path(run_dir, "eval.csv").exists() else None
    label, settings = algorithm_label(run_dir)
    limit = OmegaConf.select(cfg, "safety_mechanism.cost_limit", default=OmegaConf.select(cfg, "env.cost_limit"))
    return Run(run_dir, str(cfg.env.name), label, settings, int(cfg.seed), tasks, steps,
               episodes, metrics, evals, None if limit is None else float(limit), config=cfg)


def find_runs(roots: list[str]) -> tuple[list[Run], list[tuple[Path, str]]]:
    """All runs below ``roots`` (a run: a folder with .hydra/ and episodes.csv, or an exported
    result with choices.yaml and episodes.csv.gz)."""
    runs, skipped = [], []
    seen = set()
    for root in roots:
        root = Path(root).resolve()
        markers = sorted([*root.rglob(".hydra"), *root.rglob("choices.yaml")])
        for marker in markers:
            run_dir = marker.parent
            has_episodes = log_path(run_dir, "episodes.csv").exists()
            if run_dir in seen or not has_episodes:
                if not has_episodes and run_dir not in seen:
                    skipped.append((run_dir, "no episodes.csv"))
                seen.add(run_dir)
                continue
            seen.add(run_dir)
            try:
                runs.append(load_run(run_dir))
            except Exception as err:  # a corrupt or unfinished run is listed, not fatal
                skipped.append((run_dir, f"{type(err).__name__}: {err}".splitlines()[0]))
    return runs, skipped
