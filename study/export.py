"""A finished run's results as data: exported to ``results/`` (small, gzipped files), the study's
document rebuilt, committed to git; the commit each stretch ran from. The study's git is here."""

from __future__ import annotations

import gzip
import json
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

from omegaconf import OmegaConf

from safecrl.metrics import training_seconds

from study import spec as study_spec
from study.spec import CODE_ROOT, LOGS, StudyRun, study_file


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
                         cwd=study_spec.RESULTS_ROOT if study_spec.RESULTS_ROOT.is_dir() else study_spec.RESULTS_ROOT.parent)
    return Path(top.stdout.strip()) if top.returncode == 0 else Path.cwd()


def publish(name: str, run: StudyRun, do_commit: bool) -> None:
    """Export a finished run; rebuild the study's document (its data changed); commit both."""
    exported = export(run).resolve()
    paths = [exported]
    repo = results_repo()
    spec = OmegaConf.load(study_file(name))
    if "doc" in spec:  # in a fresh process: a study runs for days, its report code may change meanwhile
        built = subprocess.run([sys.executable, "-m", "study", "doc", str(study_file(name).resolve()),
                                "--results", str(study_spec.RESULTS_ROOT.resolve())], capture_output=True,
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
