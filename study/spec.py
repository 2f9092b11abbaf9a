"""A study's spec: its YAML (common overrides, algorithms, sets with seeds and overrides), the
runs it names (``StudyRun``), where each lives, and how far each has come."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

from omegaconf import OmegaConf

from safecrl import checkpoint


CODE_ROOT = Path(__file__).resolve().parent.parent  # the checkout this code (and its runs) come from


STUDY_DIR = CODE_ROOT / "study"


RUNS_ROOT = Path("study_runs")


RESULTS_ROOT = Path("results")  # --results: e.g. main's results/ while the runs go on in a pinned worktree


LOGS = ("episodes.csv", "eval.csv", "updates.csv")


@dataclass(frozen=True)
class StudyRun:
    study: str
    set: str
    algo: str
    seed: int
    overrides: tuple[str, ...]

    @property
    def key(self) -> str:
        return f"{self.set}/{self.algo}/seed{self.seed}"

    @property
    def run_dir(self) -> Path:
        return RUNS_ROOT / self.study / self.set / self.algo / f"seed{self.seed}"

    def beside(self, suffix: str) -> Path:
        """The study's own files for this run, next to its directory (log, lock, segments)."""
        return self.run_dir.parent / f"{self.run_dir.name}.{suffix}"

    @property
    def saved_config(self) -> Path:
        """The config the run saved when it started: there once the run directory is here."""
        return self.run_dir / "run_config" / "config.yaml"

    @property
    def results_dir(self) -> Path:
        return RESULTS_ROOT / self.study / self.set / self.algo / f"seed{self.seed}"


def put_checkout_on_pythonpath() -> None:
    """What this process starts (a document's rebuild, a check's rerun, Slurm's jobs, which inherit
    the environment) imports the study from this same checkout."""
    paths = os.environ.get("PYTHONPATH", "").split(os.pathsep)
    if str(CODE_ROOT) not in paths:
        os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(CODE_ROOT), *paths) if p)


def study_file(name: str) -> Path:
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.exists():
        return path
    path = STUDY_DIR / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in STUDY_DIR.glob("*.yaml")))
        raise SystemExit(f"study: no study {name!r} (a YAML path, or one of: {known})")
    return path


def load_study(name: str, sets: list[str] | None = None) -> tuple[str, list[StudyRun]]:
    """The study's runs in the order they start: seed by seed, set by set, algo by algo, so a
    first complete table comes early."""
    spec = OmegaConf.to_container(OmegaConf.load(study_file(name)), resolve=True)
    study = spec["name"]
    unknown = set(sets or []) - set(spec["sets"])
    if unknown:
        raise SystemExit(f"study: --sets {','.join(sorted(unknown))}: not in {study} "
                         f"(sets: {', '.join(spec['sets'])})")
    runs = []
    chosen = {k: v for k, v in spec["sets"].items() if not sets or k in sets}
    max_seeds = max(len(s["seeds"]) for s in chosen.values())
    for position in range(max_seeds):
        for set_name, entry in chosen.items():
            if position >= len(entry["seeds"]):
                continue
            seed = entry["seeds"][position]
            for algo in entry.get("algos", spec["algos"]):
                overrides = [*spec.get("common", []), f"algo={algo}", f"seed={seed}",
                             *entry.get("overrides", []), *entry.get("algo_overrides", {}).get(algo, [])]
                runs.append(StudyRun(study, set_name, algo, int(seed), tuple(overrides)))
    return study, runs


def select(runs: list[StudyRun], only: list[str]) -> list[StudyRun]:
    """The runs named by ``only`` (run keys, SET/ALGO, algos or sets), in the order named: a
    priority list; the study's own order within each name. A name that matches no run is an
    error (a typo would otherwise run nothing, silently)."""
    def names(run):
        return (run.key, f"{run.set}/{run.algo}", run.algo, run.set)

    unmatched = [o for o in only if not any(o in names(r) for r in runs)]
    if unmatched:
        sets = sorted({r.set for r in runs})
        raise SystemExit(f"study: --only {','.join(unmatched)}: no such run; give run keys "
                         f"(SET/ALGO/seedN), SET/ALGO, algos or sets (sets: {', '.join(sets)})")

    def first_match(run):
        return next((i for i, o in enumerate(only) if o in names(run)), None)
    return sorted((r for r in runs if first_match(r) is not None), key=first_match)


# --- the state of one run ------------------------------------------------------------------
def total_steps(run_dir: Path) -> int | None:
    return _sequence_steps(run_dir / "run_config" / "config.yaml")


def _sequence_steps(config: Path) -> int | None:
    if not config.exists():
        return None
    seq = OmegaConf.load(config).task_sequence
    steps = seq.steps_per_task
    return int(steps) * len(seq.tasks) if isinstance(steps, int) else sum(int(s) for s in steps)


def state(run: StudyRun) -> tuple[str, int]:
    """("finished" | "partial" | "new", steps reached). A run whose results are committed but
    whose run directory is not here (a new machine keeps only what is committed) is finished."""
    if not run.saved_config.exists():
        if (run.results_dir / "metrics.json").exists():
            return "finished", _sequence_steps(run.results_dir / "config.yaml")
        return "new", 0
    total = total_steps(run.run_dir)
    points = [int(p.stem.split("_")[1]) for p in checkpoint.list_checkpoints(run.run_dir)]
    reached = max(points, default=0)
    if reached == total and (run.run_dir / "metrics.json").exists():
        return "finished", reached
    return "partial", reached


def run_arguments(run: StudyRun) -> list[str]:
    """What follows ``python -m safecrl`` for this run: a start, or a resume where it began."""
    if run.saved_config.exists():
        return [f"resume={run.run_dir}", "progress=false"]  # continues exactly
    return [*run.overrides, f"hydra.run.dir={run.run_dir}"]


def command(run: StudyRun) -> list[str]:
    return [sys.executable, "-m", "safecrl", *run_arguments(run)]
