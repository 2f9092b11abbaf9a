"""Running a study's runs: locally, N at a time, each in its own process (stopped and continued
exactly), or one Slurm job each; checking a committed run's first epochs against a rerun."""

from __future__ import annotations

import fcntl
import gzip
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

from study import spec as study_spec
from study.export import CODE_VERSION, _record_segment, publish, uncommitted
from study.spec import StudyRun, command, load_study, run_arguments, select, state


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
    executor = slurm_executor(study_spec.RUNS_ROOT / study / ".submitit" / "%j", options)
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
              f"{study_spec.RUNS_ROOT / study / '.submitit'}; run the same command again to continue)", flush=True)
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


def epoch_means(episodes: Path, epoch_ends: list[int], column: str) -> list[float | None]:
    """The mean of ``column`` over the episodes that ended in each epoch (``epoch_ends``: the
    global steps at which the epochs' updates ran); None for an epoch in which none ended."""
    lines = _lines(episodes, epoch_ends[-1] if epoch_ends else 0)
    at = lines[0].split(",").index(column)
    sums, counts = [0.0] * len(epoch_ends), [0] * len(epoch_ends)
    for line in lines[1:]:
        row = line.split(",")
        epoch = next(i for i, end in enumerate(epoch_ends) if int(float(row[0])) <= end)
        sums[epoch] += float(row[at])
        counts[epoch] += 1
    return [s / n if n else None for s, n in zip(sums, counts)]


def _placement(mine: list[float | None], theirs: list[list[float | None]]) -> tuple[int, list[float]]:
    """How many of ``mine``'s epochs lie inside ``theirs``' range, and each epoch's |z| among them."""
    inside, distances = 0, []
    for epoch, value in enumerate(mine):
        values = [t[epoch] for t in theirs if t[epoch] is not None]
        if value is None or not values:
            continue
        inside += min(values) <= value <= max(values)
        std = statistics.stdev(values) if len(values) > 1 else 0.0
        if std > 0:
            distances.append(abs(value - statistics.fmean(values)) / std)
    return inside, distances


def seed_spread(ours: Path, seeds: list[Path], epoch_ends: list[int]) -> dict:
    """Where a rerun that is not byte-identical stands among the committed seeds, epoch by epoch:
    how many of its per-epoch mean returns and costs lie inside the seeds' range, and the median
    distance from the seeds' mean in their standard deviations; beside them what one more seed
    of the same computation gives (an independent draw among n: inside their range with chance
    (n-1)/(n+1); its |z| is |t_(n-1)| * sqrt(1 + 1/n)). The test for "the same computation,
    other rounding" where bit-exactness cannot hold (another CPU, a proven floating-point
    reordering): a rerun of the same computation places like one more seed."""
    import scipy.stats  # here: the study's other commands start without it

    result = {"seeds": [p.parent.name for p in seeds]}
    for column in ("return", "cost"):
        mine = epoch_means(ours, epoch_ends, column)
        theirs = [epoch_means(p, epoch_ends, column) for p in seeds]
        inside, distances = _placement(mine, theirs)
        result[column] = {"ours": [None if v is None else round(v, 3) for v in mine],
                          "inside_range": inside, "epochs": len(mine),
                          "median_abs_z": round(statistics.median(distances), 2) if distances else None}
        n = len([t for t in theirs if any(v is not None for v in t)])
        if n >= 2:  # what one more seed of the same computation gives (independent draws)
            result[column]["chance_inside"] = round((n - 1) / (n + 1), 3)
            result[column]["chance_median_abs_z"] = round(float(
                (1 + 1 / n) ** 0.5 * scipy.stats.t.ppf(0.75, n - 1)), 2)
    return result


def check_run(run: StudyRun, epochs: int, workdir: Path, extra: list[str] = ()) -> dict:
    """Train the first ``epochs`` epochs of ``run`` from this checkout as the study would (plus
    the overrides ``extra``), and compare its episodes and updates with the committed results,
    line by line."""
    committed = run.results_dir
    if not (committed / "updates.csv.gz").exists():
        raise SystemExit(f"study: check {run.key}: no committed results in {committed}")
    run_dir = workdir / run.key
    proc = subprocess.Popen([sys.executable, "-m", "safecrl", *run.overrides, *extra, f"hydra.run.dir={run_dir}"],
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
    result = {"run": run.key, **({"with": list(extra)} if extra else {}), "epochs": len(mine) - 1, "until_step": until}
    for name in ("updates.csv", "episodes.csv"):
        ours, theirs = _lines(run_dir / name, until), _lines(committed / f"{name}.gz", until)
        first = next((i for i, (a, b) in enumerate(zip(ours, theirs)) if a != b), None)
        if first is None and len(ours) != len(theirs):
            first = min(len(ours), len(theirs))
        result[name] = {"lines": len(ours) - 1, "identical": first is None,
                        "first_difference": None if first is None else {"ours": ours[first] if first < len(ours) else None,
                                                                        "committed": theirs[first] if first < len(theirs) else None}}
    if not result["episodes.csv"]["identical"]:
        result["spread"] = seed_spread(run_dir / "episodes.csv", sorted(committed.parent.glob("seed*/episodes.csv.gz")),
                                       [int(line.split(",")[0]) for line in mine[1:]])
    info = committed / "run_info.json"
    result["committed_cpu_flags"] = json.loads(info.read_text()).get("platform", {}).get("cpu_vector_flags") \
        if info.exists() else None
    return result
