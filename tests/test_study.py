"""python -m study: a study runs, continues after a kill, and exports its results as data
that safecrl.metrics and safecrl.report read."""

import gzip
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from safecrl.metrics import main as metrics_main
from safecrl.report.__main__ import build_report

TINY_STUDY = """
name: tiny
common: [env=halfcheetah, progress=false, tensorboard=false, num_envs=2, env.max_episode_steps=50,
         task_sequence.steps_per_task=3000, "task_sequence.tasks=[nominal,back,nominal]",
         algo.steps_per_epoch=500, algo.update_iters=2, "algo.hidden_sizes=[16,16]",
         eval.every_steps=1500, eval.episodes=2, checkpoint.every_steps=500]
algos: [ppo_lag]
sets:
  A: {seeds: [0]}
  B: {seeds: [0]}     # the same run again: the uninterrupted twin of A's
  P: {seeds: [1], overrides: [conventions=paper_code], algos: [ppo_ewc]}
"""


# the study's command with the checkout on PYTHONPATH, run where the study's files are
WITH_CHECKOUT = {**os.environ, "PYTHONPATH": os.pathsep.join(
    p for p in (str(Path(__file__).resolve().parent.parent), os.environ.get("PYTHONPATH")) if p)}


def study(tmp_path, *args, wait=True):
    cmd = [sys.executable, "-m", "study", *args]
    if wait:
        return subprocess.run(cmd, cwd=tmp_path, env=WITH_CHECKOUT, capture_output=True, text=True, timeout=600)
    return subprocess.Popen(cmd, cwd=tmp_path, env=WITH_CHECKOUT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def test_a_killed_study_continues_exactly_and_exports_its_results(tmp_path):
    (tmp_path / "tiny.yaml").write_text(TINY_STUDY)
    proc = study(tmp_path, "run", "tiny.yaml", "--jobs", "1", "--only", "A", wait=False)
    checkpoints = tmp_path / "study_runs/tiny/A/ppo_lag/seed0/checkpoints"
    deadline = time.time() + 120
    while time.time() < deadline and not any(int(p.stem[5:]) >= 4000 for p in checkpoints.glob("step_*.pt")):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the study process and its run, mid-run
    proc.wait()
    assert not (tmp_path / "results/tiny/A").exists()

    done = study(tmp_path, "run", "tiny.yaml", "--jobs", "2")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "start  A/ppo_lag/seed0 (partial, from step" in done.stdout  # resumed, not restarted
    again = study(tmp_path, "run", "tiny.yaml")
    assert "3 of 3 runs finished, 0 to run" in again.stdout

    results = tmp_path / "results/tiny"
    a, b = results / "A/ppo_lag/seed0", results / "B/ppo_lag/seed0"
    assert sorted(p.name for p in a.iterdir()) == [
        "choices.yaml", "config.yaml", "episodes.csv.gz", "eval.csv.gz", "metrics.json",
        "overrides.yaml", "run_info.json", "updates.csv.gz"]
    for name in ("episodes.csv.gz", "eval.csv.gz", "metrics.json"):  # killed + resumed = uninterrupted
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    info = json.loads((a / "run_info.json").read_text())
    assert len(info["segments"]) == 2 and info["peak_rss_mb"] > 50
    assert info["segments"][0]["wall_s"] is None and info["wall_s"] is None  # the killed stretch
    assert 0 < info["training_s"] < 120
    assert "conventions=paper_code" in (results / "P/ppo_ewc/seed1/overrides.yaml").read_text()
    resolved = (results / "P/ppo_ewc/seed1/config.yaml").read_text()
    assert "${" not in resolved and "penalty_gradient: false" in resolved

    # the data stands alone: metrics recomputed from the gzipped episodes equal the run's own
    own = (a / "metrics.json").read_text()
    metrics_main([str(a)])
    assert (a / "metrics.json").read_text() == own
    episodes = pd.read_csv(gzip.open(a / "episodes.csv.gz"))
    assert episodes["global_step"].max() == 9000
    index = build_report([str(results)], tmp_path / "report")
    table = (tmp_path / "report/halfcheetah_results.md").read_text()
    assert index.exists() and "| PPO-Lag | 2 |" in table  # A and B pooled as two seeds of one setting
    assert "| PPO+EWC | 1 |" in table

    status = study(tmp_path, "status", "tiny.yaml")
    assert status.stdout.count(" finished ") == 3 and status.stdout.count("exported") == 3
    assert "tiny: 3 finished" in status.stdout

    # this checkout is the committed computation: its rerun of the first epochs gives the same
    # bytes, and with a changed number it does not, and is placed among the committed seeds
    same = study(tmp_path, "check", "tiny.yaml", "--only", "A/ppo_lag/seed0", "--epochs", "2")
    assert same.returncode == 0, same.stdout + same.stderr
    checked = json.loads(same.stdout)
    assert checked["updates.csv"]["identical"] and checked["updates.csv"]["lines"] >= 2  # stopped at an epoch's end
    assert checked["episodes.csv"]["identical"] and "spread" not in checked
    other = study(tmp_path, "check", "tiny.yaml", "--only", "A/ppo_lag/seed0", "--with", "algo.update_iters=1")
    assert other.returncode == 1, other.stdout + other.stderr
    differs = json.loads(other.stdout)
    assert differs["with"] == ["algo.update_iters=1"] and not differs["updates.csv"]["identical"]
    assert differs["spread"]["seeds"] == ["seed0"] and differs["spread"]["return"]["epochs"] >= 2

    # a new machine keeps only what is committed: results without run directories are done
    shutil.rmtree(tmp_path / "study_runs")
    fresh = study(tmp_path, "run", "tiny.yaml")
    assert fresh.returncode == 0 and "3 of 3 runs finished, 0 to run" in fresh.stdout
    status = study(tmp_path, "status", "tiny.yaml")
    assert "tiny: 3 finished" in status.stdout and "9,000 / 9,000" in status.stdout
    exported = study(tmp_path, "export", "tiny.yaml")  # nothing here to export: the results stand
    assert exported.returncode == 0 and exported.stdout == "", exported.stderr
    assert (a / "metrics.json").read_text() == own


def test_unknown_study_and_set_are_one_line_errors(tmp_path):
    (tmp_path / "tiny.yaml").write_text(TINY_STUDY)
    missing = study(tmp_path, "status", "nope")
    assert missing.returncode != 0 and "no study 'nope'" in missing.stderr
    assert "halfcheetah_paper" in missing.stderr
    bad_set = study(tmp_path, "status", "tiny.yaml", "--sets", "Z")
    assert bad_set.returncode != 0 and "--sets Z: not in tiny" in bad_set.stderr
    assert Path(tmp_path).joinpath("study_runs").exists() is False


def test_only_selects_and_orders_the_runs_it_names():
    from study.spec import load_study, select

    _, runs = load_study("halfcheetah_paper")
    chosen = [r.key for r in select(runs, ["P/exp_replay/seed2", "L", "P/exp_replay/seed1"])]
    assert chosen == ["P/exp_replay/seed2", "L/ppo_ewc/seed0", "L/safe_ewc/seed0", "L/cf_ewc/seed0",
                      "L/ppo_ewc/seed1", "L/safe_ewc/seed1", "L/cf_ewc/seed1", "P/exp_replay/seed1"]


def test_only_takes_set_slash_algo_and_refuses_a_name_that_matches_no_run():
    from study.spec import load_study, select

    _, runs = load_study("halfcheetah_paper")
    assert [r.key for r in select(runs, ["L/safe_ewc"])] == ["L/safe_ewc/seed0", "L/safe_ewc/seed1"]
    with pytest.raises(SystemExit, match=r"--only L/safe_ewk: no such run.*sets: .*L"):
        select(runs, ["L/safe_ewk", "P"])


def test_a_stopped_study_records_each_stretch_it_stopped(tmp_path):
    (tmp_path / "tiny.yaml").write_text(TINY_STUDY)
    proc = study(tmp_path, "run", "tiny.yaml", "--jobs", "1", "--only", "B", wait=False)
    checkpoints = tmp_path / "study_runs/tiny/B/ppo_lag/seed0/checkpoints"
    deadline = time.time() + 120
    while time.time() < deadline and not any(checkpoints.glob("step_*.pt")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)  # the study process alone: it forwards the stop to its run
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM and "stop   B/ppo_lag/seed0: checkpointed at step" in out
    segment = json.loads((tmp_path / "study_runs/tiny/B/ppo_lag/seed0.segments.json").read_text())[-1]
    assert segment["wall_s"] > 0 and segment["peak_rss_mb"] > 50 and segment["returncode"] is not None
    assert "partial" in study(tmp_path, "status", "tiny.yaml").stdout


def git_repo(path: Path):
    """A fresh git repository at ``path`` with one empty commit; returns git there (its stdout)."""
    def git(*args):
        return subprocess.run(["git", *args], cwd=path, capture_output=True, text=True, check=True).stdout

    git("init", "-q")
    git("config", "user.email", "study@example.org")
    git("config", "user.name", "study")
    git("commit", "-q", "--allow-empty", "-m", "start")
    return git


def test_a_finished_run_whose_commit_was_cut_is_committed_at_the_next_start(tmp_path):
    """A stop or a crash can land between a run's export and its commit (the export and the
    document's rebuild take seconds): the next start finds the results uncommitted and commits them."""
    (tmp_path / "tiny.yaml").write_text(TINY_STUDY)

    git = git_repo(tmp_path)
    first = study(tmp_path, "run", "tiny.yaml", "--only", "P", "--commit")
    assert first.returncode == 0, first.stdout + first.stderr
    run = "results/tiny/P/ppo_ewc/seed1"
    assert "metrics.json" in git("ls-files", run)
    git("rm", "-q", "-r", "--cached", run)
    git("commit", "-q", "-m", "as if the runner had been stopped before its commit")
    assert git("status", "--porcelain", run).startswith("??")

    again = study(tmp_path, "run", "tiny.yaml", "--only", "P", "--commit")
    assert again.returncode == 0 and "1 of 1 runs finished, 0 to run" in again.stdout, again.stdout
    assert "metrics.json" in git("ls-files", run) and git("status", "--porcelain", run) == ""
    assert git("log", "-1", "--format=%s").strip() == "results: tiny/P/ppo_ewc/seed1"
    unchanged = study(tmp_path, "run", "tiny.yaml", "--only", "P", "--commit")  # committed: left alone
    assert unchanged.returncode == 0 and git("log", "-1", "--format=%s").strip() == "results: tiny/P/ppo_ewc/seed1"


def test_a_commit_leaves_out_a_path_that_does_not_exist_yet(tmp_path, monkeypatch):
    """A document without figures yet has no figure folder: the results still get committed."""
    from study.export import commit

    monkeypatch.chdir(tmp_path)
    for args in (["init", "-q"], ["config", "user.email", "s@example.org"], ["config", "user.name", "s"]):
        subprocess.run(["git", *args], check=True)
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "metrics.json").write_text("{}")
    assert commit([Path("results"), Path("docs/figures_not_made_yet")], "results: one run", attempts=1)
    listed = subprocess.run(["git", "ls-files"], capture_output=True, text=True, check=True).stdout
    assert listed.split() == ["results/metrics.json"]


def test_a_stop_during_an_export_lets_the_export_end_then_stops_the_other_run(tmp_path, monkeypatch):
    """A stop that arrives while a finished run is exported and committed is forwarded to the
    runs still training at once, but the study process exits only when the export has ended."""
    import study.scheduler as study_module

    (tmp_path / "two.yaml").write_text(TINY_STUDY.replace("name: tiny", "name: two") + """\
  SHORT: {seeds: [0], overrides: ["task_sequence.tasks=[nominal]", task_sequence.steps_per_task=1000]}
  LONG: {seeds: [0], overrides: [task_sequence.steps_per_task=30000]}
""")
    monkeypatch.chdir(tmp_path)
    real_publish, published = study_module.publish, []

    def publish_hit_by_a_stop(name, run, do_commit):
        os.kill(os.getpid(), signal.SIGTERM)  # the handler runs here, mid-publish
        real_publish(name, run, do_commit)
        published.append(run.key)

    monkeypatch.setattr(study_module, "publish", publish_hit_by_a_stop)
    handlers = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    try:
        with pytest.raises(SystemExit) as stopped:
            study_module.run_study("two.yaml", jobs=2, sets=None, do_commit=False, only=["SHORT", "LONG"])
        assert stopped.value.code == 128 + signal.SIGTERM
    finally:
        signal.signal(signal.SIGTERM, handlers[0])
        signal.signal(signal.SIGINT, handlers[1])
    assert published == ["SHORT/ppo_lag/seed0"]  # the export ran to its end
    assert (tmp_path / "results/two/SHORT/ppo_lag/seed0/metrics.json").exists()
    short = json.loads((tmp_path / "results/two/SHORT/ppo_lag/seed0/run_info.json").read_text())
    assert short["segments"][-1]["returncode"] == 0
    long_run = study_module.load_study("two.yaml", ["LONG"])[1][0]
    status, reached = study_module.state(long_run)
    assert status == "partial" and 0 < reached < 90000  # stopped by the forwarded signal, checkpointed
    segment = json.loads(long_run.beside("segments.json").read_text())[-1]
    assert segment["wall_s"] > 0 and segment["returncode"] is not None


def test_runs_from_a_pinned_checkout_record_its_commit_and_land_in_another_checkouts_results(tmp_path):
    """docs/runs.md's workflow: the study runs in one checkout (a worktree pinned at a commit),
    its results go to main's results/ and are committed there; each run records the commit (and
    whether the tree was dirty) its code came from."""
    from study.export import code_version
    from study.spec import CODE_ROOT

    main_repo, work = tmp_path / "main", tmp_path / "work"
    (main_repo / "results").mkdir(parents=True)
    work.mkdir()
    (work / "tiny.yaml").write_text(TINY_STUDY)

    git = git_repo(main_repo)
    done = study(work, "run", "tiny.yaml", "--only", "P", "--commit", "--results", str(main_repo / "results"))
    assert done.returncode == 0, done.stdout + done.stderr
    run = "results/tiny/P/ppo_ewc/seed1"
    assert "metrics.json" in git("ls-files", run)
    assert git("log", "-1", "--format=%s").strip() == "results: tiny/P/ppo_ewc/seed1"
    assert not (work / "results").exists()
    info = json.loads((main_repo / run / "run_info.json").read_text())
    version = code_version()
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=CODE_ROOT, capture_output=True, text=True).stdout.strip()
    assert version["commit"] == head and info["commits"] == [head]
    assert info["dirty"] is version["dirty"] and info["segments"][0]["commit"] == head

    missing = study(work, "run", "tiny.yaml", "--results", str(tmp_path / "nowhere"))
    assert missing.returncode != 0 and "--results" in missing.stderr and "no such directory" in missing.stderr


def test_a_rerun_that_differs_is_placed_among_the_committed_seeds_epoch_by_epoch(tmp_path):
    from study.scheduler import epoch_means, seed_spread

    header = "global_step,task_index,task,visit,return,cost,length,success,cut,env_index\n"

    def episodes(name, rows):  # (step, return, cost) per episode
        path = tmp_path / name / "episodes.csv.gz"
        path.parent.mkdir()
        path.write_bytes(gzip.compress((header + "".join(
            f"{step},0,nominal,0,{ret},{cost},1000,,0,0\n" for step, ret, cost in rows)).encode()))
        return path

    ends = [100, 200, 300]  # three epochs; an episode at step 350 lies past the rerun's last update
    seeds = [episodes("seed0", [(50, 1, 0), (90, 3, 2), (150, 10, 0), (250, 20, 5), (350, 99, 9)]),
             episodes("seed1", [(60, 4, 1), (160, 14, 1), (260, 30, 3)]),
             episodes("seed2", [(70, 0, 0), (170, 12, 0), (270, 40, 1)])]
    assert epoch_means(seeds[0], ends, "return") == [2.0, 10.0, 20.0]
    ours = episodes("rerun", [(80, 3, 0.5), (180, 100, 0), (280, 25, 4)])
    spread = seed_spread(ours, seeds, ends)
    assert spread["seeds"] == ["seed0", "seed1", "seed2"]
    # returns: 3 in [0, 4]; 100 outside [10, 14]; 25 in [20, 40]
    assert spread["return"]["inside_range"] == 2 and spread["return"]["epochs"] == 3
    # |z| per epoch: (3-2)/2 = 0.5; (100-12)/2 = 44; (25-30)/10 = 0.5 -> median 0.5
    assert spread["return"]["median_abs_z"] == 0.5
    assert spread["cost"]["ours"] == [0.5, 0.0, 4.0] and spread["cost"]["inside_range"] == 3
    # one more seed among three: inside their range with chance 2/4; median |z| = t_2's 75% point * sqrt(4/3)
    assert spread["return"]["chance_inside"] == 0.5 and spread["return"]["chance_median_abs_z"] == 0.94
