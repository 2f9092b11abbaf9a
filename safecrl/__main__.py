"""``python -m safecrl [overrides]``: train through a task sequence (Hydra app).

``python -m safecrl resume=RUN_DIR`` continues the run in RUN_DIR from its newest valid
checkpoint, with the run's own saved config. A multirun job whose directory already holds
the same job (a re-launched sweep, a pre-empted Slurm job) resumes the same way.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from safecrl.paths import CONFIG_DIR  # re-exported: tests and tools import it from here
# ${safecrl.or:a,b}: a unless it is null (oc.select returns a null that exists, since OmegaConf 2.4)
if not OmegaConf.has_resolver("safecrl.or"):
    _register = getattr(OmegaConf, "register_resolver", None) or OmegaConf.register_new_resolver  # 2.4 | 2.3
    _register("safecrl.or", lambda value, default: default if value is None else value)
if not OmegaConf.has_resolver("safecrl.options"):  # --help's lists: the config groups' own files
    import textwrap

    from safecrl.presets import options

    (getattr(OmegaConf, "register_resolver", None) or OmegaConf.register_new_resolver)(
        "safecrl.options", lambda group: textwrap.fill(", ".join(options(group)), 98, initial_indent=" " * 23,
                                                       subsequent_indent=" " * 23).lstrip())
from safecrl.tuned import describe as describe_tuned
SAVED_CONFIG = "run_config"  # the run's own copy of .hydra/, which a later launch overwrites
# overrides a resume may carry: they cannot change what the run computes
RESUME_OVERRIDES = {"resume", "progress", "tensorboard"}


def _holds_run(run_dir: Path) -> bool:
    return any((run_dir / name).exists() for name in (SAVED_CONFIG, "episodes.csv", "checkpoints"))


def _keep_hydra_files(run_dir: Path) -> None:
    """Copy Hydra's record of this run (.hydra/) to where later launches cannot overwrite it."""
    shutil.copytree(run_dir / ".hydra", run_dir / SAVED_CONFIG, dirs_exist_ok=True)


def _restore_hydra_files(run_dir: Path) -> None:
    """Undo a later launch's overwrite of .hydra/ with the run's own record."""
    if (run_dir / SAVED_CONFIG).is_dir():
        shutil.copytree(run_dir / SAVED_CONFIG, run_dir / ".hydra", dirs_exist_ok=True)


def _saved_overrides(run_dir: Path) -> list[str]:
    return list(OmegaConf.load(run_dir / SAVED_CONFIG / "overrides.yaml"))


def _resume_config(cfg: DictConfig, run_dir: Path, overrides: list[str]) -> DictConfig:
    from safecrl.config_check import ConfigError

    if not (run_dir / SAVED_CONFIG / "config.yaml").is_file():
        raise ConfigError(f"resume={run_dir}: not a safecrl run directory (no {SAVED_CONFIG}/config.yaml)")
    refused = [o for o in overrides if o.split("=", 1)[0].lstrip("+~") not in RESUME_OVERRIDES]
    if refused:
        raise ConfigError(f"resume={run_dir}: the run continues with its own config; refused: "
                          f"{' '.join(refused)} (allowed with resume: {', '.join(sorted(RESUME_OVERRIDES))})")
    saved = OmegaConf.load(run_dir / SAVED_CONFIG / "config.yaml")
    for key in RESUME_OVERRIDES - {"resume"}:
        if key in cfg and any(o.split("=", 1)[0] == key for o in overrides):
            saved[key] = cfg[key]
    return saved


_STARTED = time.time()  # files Hydra wrote for this launch are newer than this


def _remove_if_empty_run(run_dir: Path, job_name: str) -> None:
    """A run refused before training leaves nothing behind: the files Hydra wrote for this
    launch go (its .hydra/ records and the job's log, all newer than this process), and so do
    .hydra/ and the directory if that left them empty. Nothing else is touched: a refused
    ``resume=`` of a folder that holds no run keeps that folder's own files as they were."""
    def ours(path: Path) -> bool:
        return path.is_file() and path.stat().st_mtime >= _STARTED - 1
    hydra_files = [run_dir / ".hydra" / n for n in ("config.yaml", "hydra.yaml", "overrides.yaml")]
    for path in [*hydra_files, run_dir / f"{job_name}.log"]:
        if ours(path):
            path.unlink()
    for folder in (run_dir / ".hydra", run_dir):
        try:
            folder.rmdir()  # only when empty
        except OSError:
            return


class SafecrlExit(SystemExit):
    """safecrl's own one-line refusal or stop (other SystemExits, e.g. submitit's after a
    requeue, pass through untouched)."""


class JobFailed(RuntimeError):
    """A multirun job's failure: an ordinary exception, so the sweeper records the trial as
    failed and goes on (SystemExit would end the whole sweep)."""


@hydra.main(config_path=CONFIG_DIR, config_name="config")
def main(cfg: DictConfig) -> float | None:
    """Train; returns the run's sweep objective (``objective``, from its last evaluation)."""
    try:
        return _main(cfg)
    except SafecrlExit as err:
        if HydraConfig.get().mode == RunMode.MULTIRUN:
            raise JobFailed(str(err.code)) from None
        raise


def _record_platform(run_dir: Path, resume: bool) -> None:
    """The run's platform in run_config/platform.json; a resume on another one is announced."""
    import json
    import logging

    from safecrl.platform_info import describe

    path, here = run_dir / SAVED_CONFIG / "platform.json", describe()
    if not resume or not path.exists():
        path.write_text(json.dumps(here, indent=2) + "\n")
        return
    first = json.loads(path.read_text())
    if first != here:
        changed = sorted(k for k in ("python", "machine", "cpu", "cpu_vector_flags") if first.get(k) != here.get(k)) + sorted(
            k for k, v in here["packages"].items() if first.get("packages", {}).get(k) != v)
        logging.getLogger("safecrl").warning(
            "resuming on another platform than the run started on (%s differ): the continuation is "
            "exact on the same platform only", ", ".join(changed))


def _announce(run_dir: Path, hydra_cfg, resume: bool) -> None:
    """Where the run writes and what it is, before the first step (a long run's first line)."""
    import logging

    saved = run_dir / SAVED_CONFIG / "hydra.yaml"
    choices = (OmegaConf.load(saved).hydra.runtime.choices if resume and saved.exists()
               else hydra_cfg.runtime.choices)
    logging.getLogger("safecrl").info(
        "run directory: %s (%s on %s, conventions=%s%s); watch it with: tensorboard --logdir %s",
        run_dir, choices.get("algo"), choices.get("env"), choices.get("conventions"),
        "; resuming" if resume else "", run_dir)
    # which tuned file the run composed with, as it was when it started (files may change since)
    record = run_dir / SAVED_CONFIG / "tuned.txt"
    if not resume:
        record.write_text(describe_tuned(choices) + "\n")
    logging.getLogger("safecrl").info(record.read_text().strip() if record.exists() else
                                      "tuned numbers: those of the run's saved config (run_config/config.yaml)")


def _main(cfg: DictConfig) -> float | None:
    from safecrl.algos.hooks import NumericalFault
    from safecrl.checkpoint import UnsafeCheckpoint
    from safecrl.config_check import ConfigError
    from safecrl.runner import Runner, RunStopped

    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    overrides = list(hydra_cfg.overrides.task)
    existing = _holds_run(run_dir)
    try:
        if cfg.get("resume"):
            if Path(cfg.resume).resolve() != run_dir.resolve():
                raise ConfigError(f"resume={cfg.resume}: set hydra.run.dir to the same directory, "
                                  "or leave it at its default")
            cfg = _resume_config(cfg, run_dir, overrides)
            _restore_hydra_files(run_dir)
            resume = True
        elif existing:
            same_job = (hydra_cfg.mode == RunMode.MULTIRUN and (run_dir / SAVED_CONFIG).is_dir()
                        and _saved_overrides(run_dir) == overrides)
            _restore_hydra_files(run_dir)
            if not same_job:
                raise ConfigError(f"hydra.run.dir={run_dir}: holds another run; continue it with "
                                  f"resume={run_dir}, or choose a new directory")
            resume = True  # a re-launched multirun job: continue where it stopped
        else:
            resume = False
        runner = Runner(cfg, run_dir, resume=resume)
        if not resume:
            _keep_hydra_files(run_dir)
        _record_platform(run_dir, resume)
    except ConfigError as err:
        if not existing:
            _remove_if_empty_run(run_dir, hydra_cfg.job.name)
        raise SafecrlExit(f"safecrl: invalid config: {err}") from None
    except UnsafeCheckpoint as err:
        raise SafecrlExit(f"safecrl: {err}") from None
    _announce(run_dir, hydra_cfg, resume)
    try:
        runner.run()
    except RunStopped as err:  # already logged, with the command that continues the run
        if hydra_cfg.mode == RunMode.MULTIRUN:  # a job: the same --multirun command continues it
            raise JobFailed(f"{err.args[0].split('; continue with')[0]}; run the same --multirun "
                            "command again to continue it") from None
        raise SafecrlExit(128 + err.signum) from None
    except NumericalFault as err:
        raise SafecrlExit(f"safecrl: stopped by a numerical fault: {err}; reason in "
                         f"{run_dir / 'fault.json'}; last good checkpoint: {runner.last_checkpoint}") from None
    if not cfg.eval.enabled:
        return None
    from safecrl.sweeps import objective

    return objective(run_dir, cfg.objective.kind, list(cfg.task_sequence.tasks), cfg.objective.cost_weight)


if __name__ == "__main__":
    main()
