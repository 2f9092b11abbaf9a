"""Hyperparameter sweeps: the objective a run returns, and the best trial of a study.

A sweep (a file in ``sweeps/``, run as ``python -m safecrl --multirun sweep=NAME``) trains
each trial on the paper's proxy task and maximises what the run returns, computed from its
last evaluation (``eval.csv``: ``eval.episodes`` per task, deterministic actions):

* ``return``: the mean evaluation return on the first task of the sequence;
* ``return_minus_cost``: that return minus ``cost_weight`` times the mean evaluation cost;
* ``continual``: the mean of the final return on the second task and on the first task,
  revisited after training on the second (FACTS section 6).

    python -m safecrl.sweeps best NAME [--storage URL] [--out FILE]

prints the study's best trial and writes it as a tuned-numbers file (by default
``conf/tuned/<env>/<algo>.yaml``), ready to commit.
"""

from __future__ import annotations

import argparse
import fcntl
import math
import time
from pathlib import Path

from hydra.experimental.callback import Callback

from safecrl.metrics import read_csv
from safecrl.paths import CONFIG_PATH, SWEEPS_DIR

KINDS = ("return", "return_minus_cost", "continual")


def objective(run_dir: Path, kind: str, tasks: list[str], cost_weight: float = 1.0) -> float:
    """The sweep objective of a finished run (NaN when it has no evaluation to score)."""
    path = Path(run_dir) / "eval.csv"
    if kind not in KINDS:
        raise ValueError(f"objective.kind={kind!r}: allowed: {', '.join(KINDS)}")
    if not path.exists():
        return math.nan
    evals = read_csv(path)
    last = evals[evals["global_step"] == evals["global_step"].max()]
    per_task = last.groupby("eval_task")[["return", "cost"]].mean()

    def mean(task: str, column: str) -> float:
        return float(per_task.loc[task, column]) if task in per_task.index else math.nan

    if kind == "continual":
        if len(tasks) < 2:
            raise ValueError("objective.kind=continual needs at least two tasks in the sequence")
        return (mean(tasks[1], "return") + mean(tasks[0], "return")) / 2
    score = mean(tasks[0], "return")
    if kind == "return_minus_cost":
        score -= cost_weight * mean(tasks[0], "cost")
    return score


def prepare_storage(url: str) -> None:
    """Create a study storage's tables once, before any sweep process uses it.

    Optuna creates them on first use, and two processes doing that at the same moment on a new
    SQLite file collide (a unique-constraint error in its schema table). An exclusive lock next
    to an SQLite file serialises the creation; other databases get a few retries."""
    import optuna
    from sqlalchemy.exc import SQLAlchemyError

    if url.startswith("sqlite:///"):
        path = Path(url[len("sqlite:///"):].split("?", 1)[0])
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path.with_name(path.name + ".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            optuna.storages.RDBStorage(url)
        return
    for attempt in range(5):
        try:
            optuna.storages.RDBStorage(url)
            return
        except SQLAlchemyError:
            if attempt == 4:
                raise
            time.sleep(1.0 + attempt)


class PrepareStudyStorage(Callback):
    """Hydra callback (set in sweeps/base/optuna_tpe.yaml): before the sweeper opens its
    study, create the storage's tables safely (see ``prepare_storage``)."""

    def on_multirun_start(self, config, **kwargs) -> None:
        storage = config.hydra.sweeper.get("storage")
        if storage:
            prepare_storage(str(storage))


def _sweep_config(name: str):
    from hydra import compose, initialize_config_dir

    from safecrl.paths import CONFIG_DIR

    with initialize_config_dir(config_dir=CONFIG_DIR):
        return compose(config_name="config", overrides=[f"sweep={name}"], return_hydra_config=True)


def tuned_file(params: dict, comment: str, left_out: list | None = None, family: str | None = None) -> str:
    """A ``conf/tuned`` file for the given trial parameters (the sweep's config keys); keys a
    tuned file cannot set (a search key of your own) go to ``left_out`` when given. ``family``:
    the family's file the trials ran on (the preset had none), which the new file starts from so
    that the numbers the sweep did not search stay the trials' own."""
    algo, tuned = {}, {}
    for key, value in params.items():
        if key == "search.width":
            algo["hidden_sizes"] = f"[{value}, {value}]"
        elif key.startswith("algo."):
            algo[key.split(".", 1)[1]] = value
        elif key.startswith("tuned."):
            tuned[key.split(".", 1)[1]] = value
        elif left_out is not None:
            left_out.append(key)
        else:
            raise ValueError(f"{key}: not a key a tuned file sets")
    lines = ["# @package _global_", f"# {comment}"]
    if family:
        lines += [f"# the numbers not searched: {family}'s, which the trials ran with", "defaults:",
                  f"  - {family}", "  - _self_"]
    for section, values in (("algo", algo), ("tuned", tuned)):
        if values:
            lines.append(f"{section}:")
            lines += [f"  {k}: {v}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def best(name: str, storage: str | None, out: str | None) -> Path:
    import optuna

    cfg = _sweep_config(name)
    sweeper = cfg.hydra.sweeper
    storage = storage or sweeper.storage
    study = optuna.load_study(study_name=sweeper.study_name, storage=storage)
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise SystemExit(f"safecrl.sweeps: study {sweeper.study_name!r} in {storage} has no complete trial yet")
    trial = study.best_trial
    failed = sum(t.state == optuna.trial.TrialState.FAIL for t in study.trials)
    print(f"study {study.study_name}: {len(study.trials)} trials ({len(complete)} complete, {failed} failed)")
    print(f"best: trial {trial.number}, objective {trial.value:.4g}")
    for key, value in trial.params.items():
        print(f"  {key}={value}")
    env, algo = cfg.hydra.runtime.choices["env"], cfg.hydra.runtime.choices["algo"]
    left_out: list[str] = []
    from safecrl.tuned import family_file

    text = tuned_file(trial.params, f"{algo} on {env}: best of study {study.study_name} (trial "
                                    f"{trial.number}, objective {trial.value:.4g}, "
                                    f"{len(complete)} complete trials)", left_out, family=family_file(env, algo))
    if left_out:
        print(f"left out of the tuned file (not tuned numbers): {', '.join(left_out)}")
    if out == "-":  # print it only
        print(text, end="")
        return None
    path = Path(out) if out else CONFIG_PATH / "tuned" / env / f"{algo}.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    print(f"wrote {path}")
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.sweeps", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    best_cmd = commands.add_parser("best", help="print a study's best trial and write it as a tuned file")
    best_cmd.add_argument("name", help="the sweep's name (a file in sweeps/)")
    best_cmd.add_argument("--storage", help="the study's storage URL (default: the sweep's own)")
    best_cmd.add_argument("--out", help="where to write the tuned file (default: conf/tuned/<env>/<algo>.yaml; "
                                        "'-': print it only)")
    args = parser.parse_args(argv)
    if not (SWEEPS_DIR / f"{args.name}.yaml").exists():
        raise SystemExit(f"safecrl.sweeps: no sweep {args.name!r} in sweeps/")
    best(args.name, args.storage, args.out)


if __name__ == "__main__":
    main()
