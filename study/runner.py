"""``python -m study``: run a study (a matrix of full runs), resume it, keep its results.

A study is a YAML file in ``study/`` (or any path): common overrides, the algorithms, and sets
of runs, each with its seeds and overrides (e.g. ``conventions=paper_code``). Every run is an
ordinary ``python -m safecrl`` run in ``study_runs/<study>/<set>/<algo>/seed<k>/``.

    python -m study run halfcheetah_paper --jobs 2      # start or continue, 2 at a time
    python -m study run halfcheetah_paper --only A_paper,P/ppo/seed1   # just these, in this order
    python -m study run ant_paper --launcher slurm --slurm partition=cpu   # one Slurm job per run
    python -m study status halfcheetah_paper            # what is done, running, waiting
    python -m study export halfcheetah_paper            # finished runs -> results/
    python -m study doc halfcheetah_paper               # results/ -> docs/reproduction.md

``run`` is also how a study continues: finished runs are skipped, interrupted ones resume from
their newest checkpoint (``resume=``, exact), the others start. When a run finishes, its results
are exported to ``results/<study>/<set>/<algo>/seed<k>/``: the resolved config, the overrides and
config choices, ``metrics.json``, gzipped ``episodes.csv``, ``eval.csv`` and ``updates.csv``, and
``run_info.json`` (wall time and peak memory of each stretch it ran); never checkpoints or
TensorBoard files. ``--commit`` commits each export to git as it lands (only those files); a stop
(SIGTERM, Ctrl-C) lets an export and its commit finish first, and the next ``run`` commits any
finished run's results that a crash left uncommitted. Several ``run`` processes may share a
study: each run is locked while one of them runs it.

``--launcher slurm`` hands the waiting runs to Slurm instead, one job each, with the options of
``hydra/launcher=slurm`` (``--slurm KEY=VALUE`` changes them; ``python=`` runs the jobs inside
a container image). Each job resumes from its run's checkpoint when requeued; the study process
exports each run as its job ends, and may be stopped and started again: it watches the jobs it
finds still queued or running instead of submitting them twice. ``status`` shows the jobs' states.
"""

from __future__ import annotations

import argparse
import fcntl
import gzip
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from omegaconf import OmegaConf

from safecrl import checkpoint
from safecrl.metrics import training_seconds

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


# --- results ---------------------------------------------------------------------------------
def _gzip(src: Path, dst: Path) -> None:
    """A gzip whose bytes depend on the content only (no name, mtime 0)."""
    with open(src, "rb") as f_in, open(dst, "wb") as raw, \
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0, compresslevel=9) as f_out:
        shutil.copyfileobj(f_in, f_out)


def export(run: StudyRun) -> Path:
    """Copy a finished run's results (small files only) to ``results/``."""
    src, dst = run.run_dir, run.results_dir
    dst.mkdir(parents=True, exist_ok=True)
    saved = src / "run_config"
    config = OmegaConf.load(saved / "config.yaml")
    (dst / "config.yaml").write_text(OmegaConf.to_yaml(config, resolve=True))
    shutil.copyfile(saved / "overrides.yaml", dst / "overrides.yaml")
    choices = OmegaConf.load(saved / "hydra.yaml").hydra.runtime.choices
    (dst / "choices.yaml").write_text(OmegaConf.to_yaml(choices))
    shutil.copyfile(src / "metrics.json", dst / "metrics.json")
    for name in LOGS:
        if (src / name).exists():
            _gzip(src / name, dst / f"{name}.gz")
    segments_file = run.beside("segments.json")
    segments = json.loads(segments_file.read_text()) if segments_file.exists() else []
    walls = [s["wall_s"] for s in segments]
    info = {"study": run.study, "set": run.set, "algo": run.algo, "seed": run.seed,
            "overrides": list(run.overrides), "segments": segments,
            # the sum of the stretches' wall times, null when a stretch's end was not seen
            "wall_s": round(sum(walls), 1) if walls and None not in walls else None,
            "training_s": round(training_seconds(src) or 0.0, 1),
            "peak_rss_mb": max((s["peak_rss_mb"] for s in segments if s["peak_rss_mb"]), default=None)}
    # the commits its stretches ran from (a resume may come from another checkout); dirty: any
    # stretch ran with tracked files changed from its commit
    commits = list(dict.fromkeys(s["commit"] for s in segments if s.get("commit")))
    info["commits"] = commits
    info["dirty"] = any(s.get("dirty") for s in segments) if commits else None
    platform_file = saved / "platform.json"  # versions and CPU: bit-exactness holds on one platform
    if platform_file.exists():
        info["platform"] = json.loads(platform_file.read_text())
    (dst / "run_info.json").write_text(json.dumps(info, indent=2) + "\n")
    return dst


def results_repo() -> Path:
    """The checkout the results go to: the one holding RESULTS_ROOT (this directory's, by default).
    The study's document is built there, with that checkout's report code, and committed there."""
    top = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True,
                         cwd=RESULTS_ROOT if RESULTS_ROOT.is_dir() else RESULTS_ROOT.parent)
    return Path(top.stdout.strip()) if top.returncode == 0 else Path.cwd()


def publish(name: str, run: StudyRun, do_commit: bool) -> None:
    """Export a finished run; rebuild the study's document (its data changed); commit both."""
    exported = export(run).resolve()
    paths = [exported]
    repo = results_repo()
    spec = OmegaConf.load(study_file(name))
    if "doc" in spec:  # in a fresh process: a study runs for days, its report code may change meanwhile
        built = subprocess.run([sys.executable, "-m", "study", "doc", str(study_file(name).resolve()),
                                "--results", str(RESULTS_ROOT.resolve())], capture_output=True,
                               text=True, cwd=repo)
        if built.returncode:
            print(f"study: the document did not build:\n{built.stderr}", flush=True)
        else:
            out = repo / spec.doc.out
            paths += [out, out.parent / out.stem]
    if do_commit:
        commit(paths, f"results: {run.study}/{run.key}", cwd=repo)


def uncommitted(path: Path) -> bool:
    """Whether git holds changes under ``path`` that are not committed (new files included)."""
    status = subprocess.run(["git", "status", "--porcelain", "--", str(path.resolve())], capture_output=True,
                            text=True, cwd=results_repo())
    return status.returncode == 0 and bool(status.stdout.strip())


def code_version(root: Path = CODE_ROOT) -> dict:
    """The git commit of the checkout the runs' code comes from, and whether its tracked files
    differ from it (both null outside a git checkout, e.g. an installed wheel)."""
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=root)
    if head.returncode != 0:
        return {"commit": None, "dirty": None}
    status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                            text=True, cwd=root)
    return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip())}


def commit(paths: list[Path], message: str, attempts: int = 20, cwd: Path | None = None) -> bool:
    """``git add`` + ``git commit`` of just these paths (in the checkout ``cwd``); retried while
    git's index is locked. A path that neither exists nor is tracked (a document's figure folder
    before it has figures) is left out: git would refuse the whole command for it."""
    paths = [p for p in paths if Path(p).exists() or subprocess.run(
        ["git", "ls-files", "--error-unmatch", "--", str(p)], capture_output=True, cwd=cwd).returncode == 0]
    for attempt in range(attempts):
        add = subprocess.run(["git", "add", "--", *map(str, paths)], capture_output=True, text=True, cwd=cwd)
        done = add.returncode == 0 and subprocess.run(
            ["git", "commit", "-q", "-m", message, "--", *map(str, paths)],
            capture_output=True, text=True, cwd=cwd).returncode == 0
        if done:
            return True
        time.sleep(3 + attempt)
    print(f"study: could not commit {message!r}; commit it by hand", flush=True)
    return False


# --- running -----------------------------------------------------------------------------------
CODE_VERSION: dict = {}  # filled once by the study process that runs the stretches


def _record_segment(run: StudyRun, started: float, rusage=None, returncode: int | None = None) -> None:
    """One stretch of a run: written when it starts (wall time unknown: a stretch whose study
    process was killed keeps null there) and completed when it ends."""
    path = run.beside("segments.json")
    segments = json.loads(path.read_text()) if path.exists() else []
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started))
    if segments and segments[-1]["started"] == stamp and segments[-1]["wall_s"] is None:
        segments.pop()
    segments.append({"started": stamp, "host": socket.gethostname(), **CODE_VERSION,
                     "wall_s": None if rusage is None else round(time.time() - started, 1),
                     "peak_rss_mb": None if rusage is None else round(rusage.ru_maxrss / 1024, 1),
                     "returncode": returncode})
    path.write_text(json.dumps(segments, indent=2) + "\n")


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


def run_study(name: str, jobs: int, sets: list[str] | None, do_commit: bool,
              only: list[str] | None = None) -> int:
    study, runs = load_study(name, sets)
    if only:
        runs = select(runs, only)
    waiting = []
    for run in runs:
        status, _ = state(run)
        if status == "finished":  # a stop or a crash may have cut its export or its commit
            if not (run.results_dir / "metrics.json").exists() or (do_commit and uncommitted(run.results_dir)):
                publish(name, run, do_commit)
        else:
            waiting.append(run)
    print(f"study {study}: {len(runs) - len(waiting)} of {len(runs)} runs finished, "
          f"{len(waiting)} to run, {jobs} at a time", flush=True)
    active: dict[int, tuple[StudyRun, subprocess.Popen, float, object]] = {}
    failed = []

    publishing = {"now": False, "stop": None}  # a stop waits for an export and its commit to end

    def stop(signum, frame):  # forward the stop: the runs checkpoint now and resume from it later
        for _, proc, _, _ in active.values():
            proc.send_signal(signum)
        if publishing["now"]:
            publishing["stop"] = signum
        else:
            wait_for_checkpoints(signum)

    def wait_for_checkpoints(signum):
        deadline = time.time() + 120  # a run checkpoints at the end of its epoch (stop_grace_s)
        while active and time.time() < deadline:  # record each stretch: its wall time and memory
            pid, status_code, rusage = os.wait4(-1, os.WNOHANG)
            if pid in active:
                run, _, started, lock = active.pop(pid)
                _record_segment(run, started, rusage, os.waitstatus_to_exitcode(status_code))
                print(f"stop   {run.key}: checkpointed at step {state(run)[1]:,}", flush=True)
                lock.close()
            elif not pid:
                time.sleep(0.2)
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    while waiting or active:
        while waiting and len(active) < jobs:
            run = waiting.pop(0)
            run.run_dir.parent.mkdir(parents=True, exist_ok=True)
            lock = open(run.beside("lock"), "w")
            try:  # another study process may be running it
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                lock.close()
                print(f"skip   {run.key} (running in another process)", flush=True)
                continue
            status, reached = state(run)
            if status == "finished":  # finished by another process meanwhile
                lock.close()
                continue
            print(f"start  {run.key} ({status}{f', from step {reached:,}' if reached else ''})", flush=True)
            log = open(run.beside("log"), "a")
            started = time.time()
            proc = subprocess.Popen(command(run), stdout=log, stderr=subprocess.STDOUT)
            log.close()
            _record_segment(run, started)
            active[proc.pid] = (run, proc, started, lock)
        if not active:
            break
        pid, status_code, rusage = os.wait4(-1, 0)
        if pid not in active:
            continue
        run, proc, started, lock = active.pop(pid)
        returncode = os.waitstatus_to_exitcode(status_code)
        proc.returncode = returncode
        _record_segment(run, started, rusage, returncode)
        status, reached = state(run)
        print(f"end    {run.key}: exit {returncode}, {status} at step {reached:,}, "
              f"{(time.time() - started) / 60:.1f} min", flush=True)
        if status == "finished":
            publishing["now"] = True
            publish(name, run, do_commit)
            publishing["now"] = False
        else:
            failed.append(run)
        lock.close()
        if publishing["stop"] is not None:  # stopped while publishing: the runs have the signal
            wait_for_checkpoints(publishing["stop"])
    if failed:
        print("not finished: " + ", ".join(r.key for r in failed) + " (see their .log next to "
              "each run directory; run the same command again to continue)", flush=True)
    return 1 if failed else 0


# --- on a Slurm cluster --------------------------------------------------------------------------
class StudyJob:
    """One study run as one Slurm job (submitit's callable). The job trains in its own process
    exactly as ``python -m safecrl`` does, resuming where the run has begun. Slurm's signals
    reach safecrl's own handlers: ``scancel`` checkpoints and stops; pre-emption or a time
    limit (SIGUSR2) checkpoints, then submitit requeues this job (``checkpoint``), which resumes."""

    def __init__(self, run: StudyRun, workdir: str):
        self.run, self.workdir = run, workdir
        self.code = dict(CODE_VERSION)  # the submitting checkout's commit, for the job's stretches

    def __call__(self) -> str:
        import resource

        os.chdir(self.workdir)  # the study's relative paths, as on the submitting machine
        self.run.run_dir.parent.mkdir(parents=True, exist_ok=True)
        lock = open(self.run.beside("lock"), "w")
        try:  # a second job or a local study process on the same run: refuse, change nothing
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SystemExit(f"study: {self.run.key} is running elsewhere; this job stops") from None
        started, returncode = time.time(), 0
        CODE_VERSION.update(self.code)
        _record_segment(self.run, started)
        try:
            from safecrl.__main__ import main

            sys.argv = ["safecrl", *run_arguments(self.run)]
            main()
        except SystemExit as err:  # a stop, a refusal, or submitit's exit after a requeue
            returncode = err.code if isinstance(err.code, int) else 1
            raise
        finally:
            _record_segment(self.run, started, resource.getrusage(resource.RUSAGE_SELF), returncode)
            lock.close()
        return state(self.run)[0]

    def checkpoint(self, *args, **kwargs):
        """submitit's requeue: the same job again (it resumes from the run's checkpoint)."""
        from submitit.helpers import DelayedSubmission

        return DelayedSubmission(StudyJob(self.run, self.workdir))


def _job_record(run: StudyRun) -> dict:
    path = run.beside("slurm.json")
    return json.loads(path.read_text()) if path.exists() else {"jobs": []}


def _current_job(run: StudyRun) -> str | None:
    jobs = _job_record(run)["jobs"]
    return jobs[-1]["job_id"] if jobs else None


def run_study_on_slurm(name: str, sets: list[str] | None, do_commit: bool, only: list[str] | None,
                       options: dict, jobs: int | None, poll_s: float) -> int:
    """Hand the study's waiting runs to Slurm, one job each, with ``hydra/launcher=slurm``'s
    options; export (and commit) each run as its job ends. Jobs already queued or running for
    a run (an earlier ``run`` submitted them) are watched, not submitted again. Stopping this
    process leaves the jobs to Slurm: the same command later collects them."""
    from safecrl.cluster import ACTIVE_STATES, job_states, slurm_executor

    study, runs = load_study(name, sets)
    if only:
        runs = select(runs, only)
    waiting = []
    for run in runs:
        if state(run)[0] == "finished":
            if not (run.results_dir / "metrics.json").exists() or (do_commit and uncommitted(run.results_dir)):
                publish(name, run, do_commit)
        else:
            waiting.append(run)
    known = job_states([j for j in map(_current_job, waiting) if j])
    watched = {run.key: run for run in waiting if known.get(_current_job(run)) in ACTIVE_STATES}
    to_submit = [run for run in waiting if run.key not in watched]
    limit = jobs or len(waiting) or 1
    print(f"study {study}: {len(runs) - len(waiting)} of {len(runs)} runs finished, "
          f"{len(watched)} in Slurm already, {len(to_submit)} to submit"
          f"{f', {limit} at a time' if jobs else ''}", flush=True)
    for run in watched.values():
        print(f"watch  {run.key} (slurm job {_current_job(run)}, {known[_current_job(run)]})", flush=True)
    executor = slurm_executor(RUNS_ROOT / study / ".submitit" / "%j", options)
    workdir = os.getcwd()
    stopping = {"signum": None}
    signal.signal(signal.SIGTERM, lambda signum, frame: stopping.update(signum=signum))
    signal.signal(signal.SIGINT, lambda signum, frame: stopping.update(signum=signum))
    seen: set[str] = set()
    submitted_at: dict[str, float] = {}
    failed = []
    while (to_submit or watched) and stopping["signum"] is None:
        while to_submit and len(watched) < limit:
            run = to_submit.pop(0)
            run.run_dir.parent.mkdir(parents=True, exist_ok=True)
            executor.update_parameters(name=f"{study}/{run.key}")
            job = executor.submit(StudyJob(run, workdir))
            record = _job_record(run)
            record["jobs"].append({"job_id": job.job_id, "submitted": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                   "status_at_submit": state(run)[0]})
            run.beside("slurm.json").write_text(json.dumps(record, indent=2) + "\n")
            submitted_at[job.job_id] = time.time()
            watched[run.key] = run
            print(f"submit {run.key} ({state(run)[0]}): slurm job {job.job_id}", flush=True)
        time.sleep(poll_s)
        current = {key: _current_job(run) for key, run in watched.items()}
        states = job_states(list(current.values()))
        for key, job_id in current.items():
            job_state = states[job_id]
            if job_state in ACTIVE_STATES:
                seen.add(job_id)
                continue
            # UNKNOWN: ended and forgotten, or (briefly, right after sbatch) not yet listed
            if job_state == "UNKNOWN" and job_id not in seen and time.time() - submitted_at.get(job_id, 0) < 120:
                continue
            run = watched.pop(key)
            status, reached = state(run)
            print(f"end    {key}: slurm job {job_id} {job_state}, {status} at step {reached:,}", flush=True)
            if status == "finished":
                publish(name, run, do_commit)
            else:
                failed.append(run)
    if stopping["signum"] is not None:
        print(f"study: stopped watching; {len(watched)} jobs go on in Slurm "
              f"({', '.join(_current_job(r) for r in watched.values())}); the same command collects "
              "them, `scancel` stops them", flush=True)
        return 128 + stopping["signum"]
    if failed:
        print("not finished: " + ", ".join(r.key for r in failed) + " (see their job logs in "
              f"{RUNS_ROOT / study / '.submitit'}; run the same command again to continue)", flush=True)
    return 1 if failed else 0


# --- is this checkout the same computation as a committed run? -----------------------------------
def _lines(path: Path, until_step: int, drop: tuple[str, ...] = ("steps_per_s",)) -> list[str]:
    """A run log's lines up to ``until_step`` (its first column), without the timing columns."""
    text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
    rows = [line.split(",") for line in text.splitlines()]
    if not rows:
        return []
    keep = [i for i, col in enumerate(rows[0]) if col not in drop]
    body = [r for r in rows[1:] if len(r) == len(rows[0]) and int(float(r[0])) <= until_step]
    return [",".join(r[i] for i in keep) for r in [rows[0], *body]]


def check_run(run: StudyRun, epochs: int, workdir: Path) -> dict:
    """Train the first ``epochs`` epochs of ``run`` from this checkout as the study would, and
    compare its episodes and updates with the committed results, line by line."""
    committed = run.results_dir
    if not (committed / "updates.csv.gz").exists():
        raise SystemExit(f"study: check {run.key}: no committed results in {committed}")
    run_dir = workdir / run.key
    proc = subprocess.Popen([sys.executable, "-m", "safecrl", *run.overrides, f"hydra.run.dir={run_dir}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    updates = run_dir / "updates.csv"
    stopped = False
    while proc.poll() is None:  # a stop signal ends the run at the end of the epoch in progress
        done = max(0, len(updates.read_text().splitlines()) - 1) if updates.exists() else 0
        if done >= epochs and not stopped:
            proc.send_signal(signal.SIGTERM)
            stopped = True
        time.sleep(0.5)
    if not updates.exists():
        raise SystemExit(f"study: check {run.key}: the run failed: {proc.stderr.read()[-2000:]}")
    mine = _lines(updates, 10**12)
    until = int(mine[-1].split(",")[0]) if len(mine) > 1 else 0
    result = {"run": run.key, "epochs": len(mine) - 1, "until_step": until}
    for name in ("updates.csv", "episodes.csv"):
        ours, theirs = _lines(run_dir / name, until), _lines(committed / f"{name}.gz", until)
        first = next((i for i, (a, b) in enumerate(zip(ours, theirs)) if a != b), None)
        if first is None and len(ours) != len(theirs):
            first = min(len(ours), len(theirs))
        result[name] = {"lines": len(ours) - 1, "identical": first is None,
                        "first_difference": None if first is None else {"ours": ours[first] if first < len(ours) else None,
                                                                        "committed": theirs[first] if first < len(theirs) else None}}
    info = committed / "run_info.json"
    result["committed_cpu_flags"] = json.loads(info.read_text()).get("platform", {}).get("cpu_vector_flags") \
        if info.exists() else None
    return result


def print_status(name: str, sets: list[str] | None) -> None:
    study, runs = load_study(name, sets)
    counts: dict[str, int] = {}
    jobs = {run.key: _current_job(run) for run in runs if run.beside("slurm.json").exists()}
    if jobs:
        from safecrl.cluster import job_states

        job_state = job_states(list(jobs.values()))
    for run in runs:
        status, reached = state(run)
        total = total_steps(run.run_dir) or _sequence_steps(run.results_dir / "config.yaml")
        exported = (run.results_dir / "metrics.json").exists()
        counts[status] = counts.get(status, 0) + 1
        progress = f"{reached:>12,} / {total:,}" if total else ""
        job = f"slurm job {jobs[run.key]} {job_state[jobs[run.key]]}" if run.key in jobs and status != "finished" else ""
        print(f"{run.key:<28} {status:<9} {progress:<26} {'exported' if exported else '':<9} {job}".rstrip())
    print(f"{study}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))


def main(argv=None) -> None:
    global RESULTS_ROOT
    parser = argparse.ArgumentParser(prog="python -m study", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_text in (("run", "start or continue the study's runs"),
                            ("status", "list every run: finished, partial (the step it reached) or new"),
                            ("export", "copy every finished run's results to results/"),
                            ("doc", "build the study's document from its committed results alone"),
                            ("check", "rerun the first epochs of committed runs from this checkout and compare")):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("study", help="a study in study/ (e.g. halfcheetah_paper) or a YAML path")
        p.add_argument("--sets", help="comma-separated sets to include (default: all)")
        p.add_argument("--results", default=str(RESULTS_ROOT), metavar="DIR",
                       help="where results are kept (default: results/); e.g. main's results/ while the runs go "
                            "on in a pinned worktree: --commit then commits there (docs/runs.md)")
        if name in ("run", "export"):
            p.add_argument("--commit", action="store_true", help="git-commit each run's results as they land")
        if name == "check":
            p.add_argument("--only", required=True, help="comma-separated run keys (P/ppo/seed0) to check")
            p.add_argument("--epochs", type=int, default=2, help="epochs to rerun (default 2)")
        if name == "run":
            p.add_argument("--jobs", type=int, help="runs at a time (here: one core each, default 2; "
                                                    "on Slurm: jobs queued at once, default all)")
            p.add_argument("--only", help="comma-separated run keys (P/ppo/seed0), algos or sets: only those, in that order")
            p.add_argument("--launcher", choices=("local", "slurm"), default="local",
                           help="local: runs on this machine; slurm: one Slurm job per run (submitit)")
            p.add_argument("--slurm", action="append", default=[], metavar="KEY=VALUE",
                           help="a hydra/launcher=slurm option for the jobs (conf/hydra/launcher/slurm.yaml), "
                                "e.g. partition=cpu, timeout_min=600, python='apptainer exec safecrl.sif python'")
            p.add_argument("--poll", type=float, default=30.0, help="seconds between looks at the jobs (slurm)")
    args = parser.parse_args(argv)
    sets = args.sets.split(",") if args.sets else None
    RESULTS_ROOT = Path(args.results)
    if args.command != "status" and args.results != "results" and not RESULTS_ROOT.is_dir():
        raise SystemExit(f"study: --results {args.results}: no such directory")
    CODE_VERSION.update(code_version())
    if args.command == "status":
        try:
            print_status(args.study, sets)
        except BrokenPipeError:  # `status | head`: the reader has all it wanted
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    elif args.command == "doc":
        from study.pages import build

        spec = OmegaConf.load(study_file(args.study))
        if "doc" not in spec:
            raise SystemExit(f"study: {args.study} has no doc: (template, out) to build")
        print(build(RESULTS_ROOT / spec.name, Path(spec.doc.template), Path(spec.doc.out),
                    env=spec.doc.get("env", "halfcheetah")))
    elif args.command == "check":
        import tempfile

        study, runs = load_study(args.study, sets)
        chosen = select(runs, args.only.split(","))
        same = True
        with tempfile.TemporaryDirectory() as tmp:
            for run in chosen:
                result = check_run(run, args.epochs, Path(tmp))
                print(json.dumps(result), flush=True)
                same &= result["updates.csv"]["identical"] and result["episodes.csv"]["identical"]
        sys.exit(0 if same else 1)
    elif args.command == "export":
        study, runs = load_study(args.study, sets)
        for run in runs:
            if state(run)[0] == "finished" and run.saved_config.exists():  # else only committed
                publish(args.study, run, args.commit)
                print(run.results_dir)
    else:
        if args.jobs is not None and args.jobs < 1:
            raise SystemExit(f"study: --jobs={args.jobs}: must be a positive integer")
        only = args.only.split(",") if args.only else None
        if args.launcher == "local":
            if args.slurm:
                raise SystemExit("study: --slurm: only with --launcher slurm")
            sys.exit(run_study(args.study, args.jobs or 2, sets, args.commit, only))
        from safecrl.cluster import launcher_options

        try:
            options = launcher_options(args.slurm)
        except ValueError as err:
            raise SystemExit(f"study: {err}") from None
        if shutil.which("sbatch") is None:
            raise SystemExit("study: --launcher slurm: no sbatch here (run it where Slurm's commands are)")
        sys.exit(run_study_on_slurm(args.study, sets, args.commit, only, options, args.jobs, args.poll))


if __name__ == "__main__":
    main()
