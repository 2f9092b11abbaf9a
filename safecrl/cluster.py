"""Slurm through submitit, as ``hydra/launcher=slurm`` uses it: two repairs of what a live
cluster shows.

* submitit asks ``sacct`` for the state of its jobs. Many small clusters run no accounting;
  then sacct fails, every state stays unknown, and a cancelled job (which never writes its
  result) leaves the submitting process waiting forever. Where sacct says accounting is
  disabled, ``squeue -t all`` answers instead (it lists ended jobs for MinJobAge seconds).
* A job that ended without a result (cancelled, killed, out of requeues) fails only itself:
  the sweep records it as failed, logs one line with what to do, and collects the others.

Inside a job, safecrl's own handlers turn SIGTERM (``scancel``) into a checkpoint and
metrics.json at the end of the epoch in progress, and SIGUSR2 (pre-emption, time-out) into the
same followed by submitit's requeue (safecrl/runner.py).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import subprocess
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import yaml

from hydra.core.config_store import ConfigStore
from hydra.core.utils import JobReturn, JobStatus
from hydra_plugins.hydra_submitit_launcher import submitit_launcher
from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf, SlurmQueueConf
from omegaconf import OmegaConf
from submitit.core.utils import UncompletedJobError
from submitit.slurm.slurm import SlurmInfoWatcher, SlurmJob

from safecrl.paths import CONFIG_PATH

log = logging.getLogger("safecrl")


@functools.lru_cache(maxsize=None)
def accounting_available() -> bool:
    """Whether sacct answers on this cluster (cached for the process)."""
    try:
        out = subprocess.run(["sacct", "-n", "-X", "-j", "1"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.returncode == 0


def _squeue_command(ids: list[str], fields: str = "%i|%T|%N") -> list[str]:
    """squeue in sacct's ``-P`` format; ``-t all`` keeps ended jobs (for MinJobAge seconds)."""
    return ["squeue", "-h", "-t", "all", "-o", fields, "-j", ",".join(ids)]


class QueueInfoWatcher(SlurmInfoWatcher):
    """sacct where accounting runs, else squeue in sacct's format."""

    def _make_command(self):
        command = super()._make_command()
        if command is None or accounting_available():
            return command
        return _squeue_command([command[i + 1] for i, part in enumerate(command) if part == "-j"])

    def read_info(self, string):
        if not isinstance(string, str):
            string = string.decode()
        if not string.startswith("JobID"):  # squeue's lines: give them sacct's header
            string = "JobID|State|NodeList\n" + string
        return super().read_info(string)


@contextmanager
def _failed_jobs_fail_alone():
    """Within the block, a job that ended without a result returns a FAILED JobReturn."""
    original = SlurmJob.results

    def results(self):
        try:
            return original(self)
        except UncompletedJobError as err:
            reason = [line for line in str(err).splitlines() if line.strip()][-1:] or [""]
            log.error("Slurm job %s (%s) did not finish: %s; run the same command again to continue it "
                      "from its checkpoint", self.job_id, self.watcher.get_state(self.job_id), reason[0][:300])
            return [JobReturn(status=JobStatus.FAILED, _return_value=err)]

    SlurmJob.results = results
    try:
        yield
    finally:
        SlurmJob.results = original


@contextmanager
def _jobs_start_python_with(command: str | None):
    """Within the block, submitit's executors start each job's Python with ``command`` (e.g.
    ``apptainer exec safecrl.sif python``, or ``podman run ... IMAGE python``): its ``python``
    option, which Hydra's launcher does not pass on."""
    if not command:
        yield
        return
    import submitit

    original = submitit.AutoExecutor

    def executor(*args, **kwargs):
        return original(*args, slurm_python=command, **kwargs)

    submitit.AutoExecutor = executor
    try:
        yield
    finally:
        submitit.AutoExecutor = original


# states of a job that may still run: Slurm's own (PREEMPTED: submitit requeues it)
ACTIVE_STATES = {"PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "REQUEUED",
                 "REQUEUE_HOLD", "REQUEUE_FED", "RESIZING", "SIGNALING", "STAGE_OUT", "PREEMPTED"}


def job_states(ids: list[str]) -> dict[str, str]:
    """Each job's state as Slurm tells it (sacct, else squeue); ``UNKNOWN`` for a job Slurm
    no longer lists (squeue forgets ended jobs after MinJobAge) or when neither answers."""
    states = dict.fromkeys(ids, "UNKNOWN")
    if not ids:
        return states
    command = (["sacct", "-n", "-X", "-P", "-o", "JobID,State", "-j", ",".join(ids)]
               if accounting_available() else _squeue_command(ids, "%i|%T"))
    try:
        out = subprocess.run(command, capture_output=True, text=True, timeout=60).stdout
    except (OSError, subprocess.TimeoutExpired):
        return states
    for line in out.splitlines():
        job_id, _, state = line.strip().partition("|")
        if job_id in states and state:
            states[job_id] = state.split()[0]  # "CANCELLED by 0" -> CANCELLED
    return states


@dataclass
class SafecrlSlurmConf(SlurmQueueConf):
    """Hydra's Slurm launcher options, plus ``python``: the command that starts Python in each
    job (null: the submitting interpreter), so a job can run inside a container image."""

    _target_: str = "safecrl.cluster.SlurmLauncher"
    python: Optional[str] = None


ConfigStore.instance().store(group="hydra/launcher", name="safecrl_slurm_schema", node=SafecrlSlurmConf,
                             provider="safecrl")


LAUNCHER_CONFIG = CONFIG_PATH / "hydra" / "launcher" / "slurm.yaml"
# set per job by whoever submits (a sweep: Hydra; a study: the study runner, python -m study), not by the user
SUBMITTER_KEYS = {"_target_", "submitit_folder", "name"}


def launcher_options(overrides: list[str]) -> dict:
    """``hydra/launcher=slurm``'s options (conf/hydra/launcher/slurm.yaml) with ``KEY=VALUE``
    overrides, for jobs that safecrl submits itself; an unknown key is a one-line error."""
    options = OmegaConf.to_container(OmegaConf.load(LAUNCHER_CONFIG), resolve=False)
    for key in ("defaults", *SUBMITTER_KEYS):
        options.pop(key, None)
    allowed = sorted(f.name for f in dataclasses.fields(SafecrlSlurmConf) if f.name not in SUBMITTER_KEYS)
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or key not in allowed:
            raise ValueError(f"--slurm {item}: expected KEY=VALUE with KEY one of: {', '.join(allowed)}")
        options[key] = yaml.safe_load(value) if value else None
    return options


def slurm_executor(folder: str | Path, options: dict):
    """A submitit executor set up as Hydra's Slurm launcher sets up its own from the same
    options (``python`` included): what ``hydra/launcher=slurm`` would submit, one job at a time."""
    import submitit

    options = dict(options)
    python = options.pop("python", None)
    init = {"folder": str(folder), "slurm_max_num_timeout": options.pop("max_num_timeout", 3)}
    if python:
        init["slurm_python"] = python
    executor = submitit.AutoExecutor(cluster="slurm", **init)
    base = set(OmegaConf.structured(BaseQueueConf).keys())
    executor.update_parameters(**{k if k in base else f"slurm_{k}": v for k, v in options.items()})
    if not isinstance(SlurmJob.watcher, QueueInfoWatcher):
        SlurmJob.watcher = QueueInfoWatcher(delay_s=SlurmJob.watcher._delay_s)
    return executor


class SlurmLauncher(submitit_launcher.SlurmLauncher):
    """Hydra's submitit Slurm launcher, with job states from squeue where sacct has no
    accounting, failed jobs recorded as failed instead of ending the sweep, and each job's
    Python started by ``hydra.launcher.python`` where it is set (a container)."""

    def __init__(self, python: str | None = None, **params) -> None:
        super().__init__(**params)
        self.python = python

    def launch(self, job_overrides, initial_job_idx):
        if not isinstance(SlurmJob.watcher, QueueInfoWatcher):
            SlurmJob.watcher = QueueInfoWatcher(delay_s=SlurmJob.watcher._delay_s)
        with _failed_jobs_fail_alone(), _jobs_start_python_with(self.python):
            return super().launch(job_overrides, initial_job_idx)
