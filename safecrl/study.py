"""``python -m safecrl.study``: run a study (a matrix of full runs), resume it, keep its results.

A study is a YAML file in ``study/`` (or any path): common overrides, the algorithms, and sets
of runs, each with its seeds and overrides (e.g. ``conventions=paper_code``). Every run is an
ordinary ``python -m safecrl`` run in ``study_runs/<study>/<set>/<algo>/seed<k>/``.

    python -m safecrl.study run halfcheetah_paper --jobs 2      # start or continue, 2 at a time
    python -m safecrl.study run halfcheetah_paper --only A_paper,P/ppo/seed1   # just these, in this order
    python -m safecrl.study status halfcheetah_paper            # what is done, running, waiting
    python -m safecrl.study export halfcheetah_paper            # finished runs -> results/
    python -m safecrl.study doc halfcheetah_paper               # results/ -> docs/reproduction.md

``run`` is also how a study continues: finished runs are skipped, interrupted ones resume from
their newest checkpoint (``resume=``, exact), the others start. When a run finishes, its results
are exported to ``results/<study>/<set>/<algo>/seed<k>/``: the resolved config, the overrides and
config choices, ``metrics.json``, gzipped ``episodes.csv``, ``eval.csv`` and ``updates.csv``, and
``run_info.json`` (wall time and peak memory of each stretch it ran); never checkpoints or
TensorBoard files. ``--commit`` commits each export to git as it lands (only those files); a stop
(SIGTERM, Ctrl-C) lets an export and its commit finish first, and the next ``run`` commits any
finished run's results that a crash left uncommitted. Several ``run`` processes may share a
study: each run is locked while one of them runs it.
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

STUDY_DIR = Path(__file__).resolve().parent.parent / "study"
RUNS_ROOT = Path("study_runs")
RESULTS_ROOT = Path("results")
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


def study_file(name: str) -> Path:
    path = Path(name)
    if path.suffix in (".yaml", ".yml") and path.exists():
        return path
    path = STUDY_DIR / f"{name}.yaml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in STUDY_DIR.glob("*.yaml")))
        raise SystemExit(f"safecrl.study: no study {name!r} (a YAML path, or one of: {known})")
    return path


def load_study(name: str, sets: list[str] | None = None) -> tuple[str, list[StudyRun]]:
    """The study's runs in the order they start: seed by seed, set by set, algo by algo, so a
    first complete table comes early."""
    spec = OmegaConf.to_container(OmegaConf.load(study_file(name)), resolve=True)
    study = spec["name"]
    unknown = set(sets or []) - set(spec["sets"])
    if unknown:
        raise SystemExit(f"safecrl.study: --sets {','.join(sorted(unknown))}: not in {study} "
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


def command(run: StudyRun) -> list[str]:
    base = [sys.executable, "-m", "safecrl"]
    if run.saved_config.exists():
        return [*base, f"resume={run.run_dir}", "progress=false"]  # continues exactly
    return [*base, *run.overrides, f"hydra.run.dir={run.run_dir}"]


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
    (dst / "run_info.json").write_text(json.dumps(info, indent=2) + "\n")
    return dst


def publish(name: str, run: StudyRun, do_commit: bool) -> None:
    """Export a finished run; rebuild the study's document (its data changed); commit both."""
    exported = export(run)
    paths = [exported]
    spec = OmegaConf.load(study_file(name))
    if "doc" in spec:  # in a fresh process: a study runs for days, its report code may change meanwhile
        built = subprocess.run([sys.executable, "-m", "safecrl.study", "doc", name], capture_output=True, text=True)
        if built.returncode:
            print(f"safecrl.study: the document did not build:\n{built.stderr}", flush=True)
        else:
            out = Path(spec.doc.out)
            paths += [out, out.parent / out.stem]
    if do_commit:
        commit(paths, f"results: {run.study}/{run.key}")


def uncommitted(path: Path) -> bool:
    """Whether git holds changes under ``path`` that are not committed (new files included)."""
    status = subprocess.run(["git", "status", "--porcelain", "--", str(path)], capture_output=True, text=True)
    return status.returncode == 0 and bool(status.stdout.strip())


def commit(paths: list[Path], message: str, attempts: int = 20) -> bool:
    """``git add`` + ``git commit`` of just these paths; retried while git's index is locked."""
    for attempt in range(attempts):
        add = subprocess.run(["git", "add", "--", *map(str, paths)], capture_output=True, text=True)
        done = add.returncode == 0 and subprocess.run(
            ["git", "commit", "-q", "-m", message, "--", *map(str, paths)],
            capture_output=True, text=True).returncode == 0
        if done:
            return True
        time.sleep(3 + attempt)
    print(f"safecrl.study: could not commit {message!r}; commit it by hand", flush=True)
    return False


# --- running -----------------------------------------------------------------------------------
def _record_segment(run: StudyRun, started: float, rusage=None, returncode: int | None = None) -> None:
    """One stretch of a run: written when it starts (wall time unknown: a stretch whose study
    process was killed keeps null there) and completed when it ends."""
    path = run.beside("segments.json")
    segments = json.loads(path.read_text()) if path.exists() else []
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(started))
    if segments and segments[-1]["started"] == stamp and segments[-1]["wall_s"] is None:
        segments.pop()
    segments.append({"started": stamp, "host": socket.gethostname(),
                     "wall_s": None if rusage is None else round(time.time() - started, 1),
                     "peak_rss_mb": None if rusage is None else round(rusage.ru_maxrss / 1024, 1),
                     "returncode": returncode})
    path.write_text(json.dumps(segments, indent=2) + "\n")


def select(runs: list[StudyRun], only: list[str]) -> list[StudyRun]:
    """The runs named by ``only`` (run keys, algos or sets), in the order named: a priority
    list; the study's own order within each name."""
    def first_match(run):
        return next((i for i, o in enumerate(only) if o in (run.key, run.algo, run.set)), None)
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
    print(f"safecrl.study {study}: {len(runs) - len(waiting)} of {len(runs)} runs finished, "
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


def print_status(name: str, sets: list[str] | None) -> None:
    study, runs = load_study(name, sets)
    counts: dict[str, int] = {}
    for run in runs:
        status, reached = state(run)
        total = total_steps(run.run_dir) or _sequence_steps(run.results_dir / "config.yaml")
        exported = (run.results_dir / "metrics.json").exists()
        counts[status] = counts.get(status, 0) + 1
        progress = f"{reached:>12,} / {total:,}" if total else ""
        print(f"{run.key:<28} {status:<9} {progress:<26} {'exported' if exported else ''}")
    print(f"{study}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(prog="python -m safecrl.study", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, help_text in (("run", "start or continue the study's runs"),
                            ("status", "list every run: finished, partial (the step it reached) or new"),
                            ("export", "copy every finished run's results to results/"),
                            ("doc", "build the study's document from its committed results alone")):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("study", help="a study in study/ (e.g. halfcheetah_paper) or a YAML path")
        p.add_argument("--sets", help="comma-separated sets to include (default: all)")
        if name in ("run", "export"):
            p.add_argument("--commit", action="store_true", help="git-commit each run's results as they land")
        if name == "run":
            p.add_argument("--jobs", type=int, default=2, help="runs at a time (one core each; default 2)")
            p.add_argument("--only", help="comma-separated run keys (P/ppo/seed0), algos or sets: only those, in that order")
    args = parser.parse_args(argv)
    sets = args.sets.split(",") if args.sets else None
    if args.command == "status":
        try:
            print_status(args.study, sets)
        except BrokenPipeError:  # `status | head`: the reader has all it wanted
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    elif args.command == "doc":
        from safecrl.report.reproduction import build

        spec = OmegaConf.load(study_file(args.study))
        if "doc" not in spec:
            raise SystemExit(f"safecrl.study: {args.study} has no doc: (template, out) to build")
        print(build(RESULTS_ROOT / spec.name, Path(spec.doc.template), Path(spec.doc.out),
                    env=spec.doc.get("env", "halfcheetah")))
    elif args.command == "export":
        study, runs = load_study(args.study, sets)
        for run in runs:
            if state(run)[0] == "finished" and run.saved_config.exists():  # else only committed
                publish(args.study, run, args.commit)
                print(run.results_dir)
    else:
        if args.jobs < 1:
            raise SystemExit(f"safecrl.study: --jobs={args.jobs}: must be a positive integer")
        sys.exit(run_study(args.study, args.jobs, sets, args.commit,
                           args.only.split(",") if args.only else None))


if __name__ == "__main__":
    main()
