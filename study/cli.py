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
    python -m study report DIRS --out DIR               # safecrl.report's tables, the paper's beside ours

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
import json
import os
import shutil
import sys
from pathlib import Path

from omegaconf import OmegaConf


from study import spec as study_spec
from study.export import CODE_VERSION, code_version, publish
from study.scheduler import _current_job, check_run, run_study, run_study_on_slurm
from study.spec import _sequence_steps, load_study, select, state, study_file, total_steps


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
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["report"]:  # its own options, --help included (argparse's REMAINDER misses a leading one)
        from study.beside_paper import main as report_main

        return report_main(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m study", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    report = sub.add_parser("report", add_help=False, help="safecrl.report's tables and figures of many runs, "
                            "with the paper's numbers beside ours (python -m study report --help)")
    report.add_argument("arguments", nargs=argparse.REMAINDER)
    for name, help_text in (("run", "start or continue the study's runs"),
                            ("status", "list every run: finished, partial (the step it reached) or new"),
                            ("export", "copy every finished run's results to results/"),
                            ("doc", "build the study's document from its committed results alone"),
                            ("check", "rerun the first epochs of committed runs from this checkout and compare")):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("study", help="a study in study/ (e.g. halfcheetah_paper) or a YAML path")
        p.add_argument("--sets", help="comma-separated sets to include (default: all)")
        p.add_argument("--results", default=str(study_spec.RESULTS_ROOT), metavar="DIR",
                       help="where results are kept (default: results/); e.g. main's results/ while the runs go "
                            "on in a pinned worktree: --commit then commits there (docs/runs.md)")
        if name in ("run", "export"):
            p.add_argument("--commit", action="store_true", help="git-commit each run's results as they land")
        if name == "check":
            p.add_argument("--only", required=True, help="comma-separated run keys (P/ppo/seed0) to check")
            p.add_argument("--epochs", type=int, default=2, help="epochs to rerun (default 2)")
            p.add_argument("--with", dest="extra", action="append", default=[], metavar="KEY=VALUE",
                           help="an override added to each rerun, e.g. algo.compiled_tanh=aten: does this "
                                "checkout with a floating-point-order change switched back give the committed bytes?")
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
    study_spec.RESULTS_ROOT = Path(args.results)
    if args.command != "status" and args.results != "results" and not study_spec.RESULTS_ROOT.is_dir():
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
        print(build(study_spec.RESULTS_ROOT / spec.name, Path(spec.doc.template), Path(spec.doc.out),
                    env=spec.doc.get("env", "halfcheetah")))
    elif args.command == "check":
        import tempfile

        study, runs = load_study(args.study, sets)
        chosen = select(runs, args.only.split(","))
        same = True
        with tempfile.TemporaryDirectory() as tmp:
            for run in chosen:
                result = check_run(run, args.epochs, Path(tmp), args.extra)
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
