"""Killed runs resume exactly; checkpoints are atomic, rotated, safe to load; logs stay whole."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from safecrl import checkpoint
from safecrl.metrics import read_csv
from safecrl.run_log import CsvFile

ROOT = Path(__file__).resolve().parent.parent
# two tasks, one env, a checkpoint every 1,000 steps: a run of a few seconds
SHORT = ["task_sequence.tasks=[nominal,back]", "task_sequence.steps_per_task=3000",
         "algo.steps_per_epoch=500", "algo.update_iters=2", "algo.hidden_sizes=[16,16]",
         "num_envs=1", "env.max_episode_steps=200", "checkpoint.every_steps=1000",
         "eval.every_steps=1500", "eval.episodes=2", "tensorboard=false", "progress=false"]


def cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "safecrl", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def run_and_kill(run_dir: Path, args: list[str], after: str) -> None:
    """Start a run and SIGKILL it as soon as checkpoint ``after`` exists (mid-run)."""
    proc = subprocess.Popen([sys.executable, "-m", "safecrl", *args, f"hydra.run.dir={run_dir}"],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    target = run_dir / "checkpoints" / after
    deadline = time.monotonic() + 240
    while not target.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"


def assert_same_outputs(a: Path, b: Path) -> None:
    for name in ("episodes.csv", "metrics.json", "eval.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    # updates.csv carries wall-clock speeds; everything else in it is deterministic too
    ua, ub = (pd.read_csv(d / "updates.csv").drop(columns="steps_per_s") for d in (a, b))
    pd.testing.assert_frame_equal(ua, ub)


# each case pairs mechanisms whose state differs in kind, so seven runs cover them all
@pytest.mark.parametrize("preset,after", [
    # a Lagrange multiplier and EWC anchors/Fishers, killed just after a task boundary
    (["algo=ppo_lag", "continual_mechanism=ewc"], "step_000000003000.pt"),
    # FOCOPS's multiplier, and CLEAR's reservoir with its stored behaviour policy and values,
    # killed mid-task
    (["algo=clear", "safety_mechanism=focops"], "step_000000004000.pt"),
    # the PID multiplier and MAS's importances on the eager update step (the compiled one,
    # algo.compile=auto, is the default of the others), just after a task boundary
    (["algo=cppo_pid", "continual_mechanism=mas", "algo.compile=false"], "step_000000003000.pt"),
    # CUP's projection (it draws from the base's rng) with L2's anchors
    (["algo=cup", "continual_mechanism=l2"], "step_000000003000.pt"),
    # Saute's budget entry (a wrapper's state, mid-episode) with a replay reservoir storing it,
    # its advantages standardised as the released code's (the last epoch's advantages kept)
    (["algo=ppo_saute", "continual_mechanism=replay", "continual_mechanism.stored_advantage=episode_end"],
     "step_000000004000.pt"),
    # SI's path integral and visit start, killed mid-visit, on PPO-Lag's multiplier
    (["algo=ppo_si", "safety_mechanism=lagrangian"], "step_000000004000.pt"),
    # PackNet's owners, views and frozen entries (the compiled step's mask), killed mid-task
    # between two prunes
    (["algo=ppo_lag", "continual_mechanism=packnet", "task_sequence.tasks=[nominal,back,nominal]"],
     "step_000000004000.pt"),
])
def test_a_killed_run_resumes_to_exactly_the_uninterrupted_result(tmp_path, preset, after):
    args = preset + [a for a in SHORT if a.split("=")[0] not in {p.split("=")[0] for p in preset}]
    whole = cli(*args, f"hydra.run.dir={tmp_path / 'whole'}")
    assert whole.returncode == 0, whole.stderr[-2000:]
    run_and_kill(tmp_path / "killed", args, after)
    rows_at_kill = len(read_csv(tmp_path / "killed" / "episodes.csv"))
    resumed = cli(f"resume={tmp_path / 'killed'}")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resuming from" in resumed.stdout + resumed.stderr
    assert rows_at_kill < len(read_csv(tmp_path / "whole" / "episodes.csv"))
    assert_same_outputs(tmp_path / "whole", tmp_path / "killed")


def test_resume_refuses_other_overrides_and_a_dir_holding_a_run_is_refused(tmp_path):
    run = tmp_path / "run"
    first = cli("algo=ppo", *SHORT, "task_sequence.steps_per_task=500", f"hydra.run.dir={run}")
    assert first.returncode == 0, first.stderr[-2000:]
    saved = (run / ".hydra" / "config.yaml").read_bytes()
    again = cli("algo=ppo_lag", *SHORT, f"hydra.run.dir={run}")
    assert again.returncode != 0
    assert again.stderr.strip().splitlines()[-1].startswith("safecrl: invalid config: hydra.run.dir=")
    assert (run / ".hydra" / "config.yaml").read_bytes() == saved  # the run's record is intact
    refused = cli(f"resume={run}", "algo.update_iters=7")
    assert refused.returncode != 0 and "refused: algo.update_iters=7" in refused.stderr
    allowed = cli(f"resume={run}", "progress=false")  # a finished run: resuming changes nothing
    assert allowed.returncode == 0, allowed.stderr[-2000:]


def test_a_relaunched_multirun_job_resumes_instead_of_starting_over(tmp_path):
    sweep = tmp_path / "sweep"
    args = ["--multirun", "algo=ppo", *SHORT, "task_sequence.steps_per_task=500", "seed=0,1",
            f"hydra.sweep.dir={sweep}", "hydra.sweep.subdir=s${seed}"]
    first = cli(*args)
    assert first.returncode == 0, first.stderr[-2000:]
    before = {d: (sweep / d / "episodes.csv").read_bytes() for d in ("s0", "s1")}
    again = cli(*args)
    assert again.returncode == 0, again.stderr[-2000:]
    assert (again.stdout + again.stderr).count("resuming from") == 2
    assert before == {d: (sweep / d / "episodes.csv").read_bytes() for d in ("s0", "s1")}


class MarkerOnLoad:
    """Unpickling this would create a directory: proof that code ran."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (str(self.marker),))


def test_a_checkpoint_carrying_a_pickled_object_is_refused_and_nothing_runs(tmp_path):
    run = tmp_path / "run"
    first = cli("algo=ppo", *SHORT, "task_sequence.steps_per_task=500", f"hydra.run.dir={run}")
    assert first.returncode == 0, first.stderr[-2000:]
    marker = tmp_path / "code_ran"
    torch.save({"learner": MarkerOnLoad(marker)}, run / "checkpoints" / "step_000000009999.pt")
    proc = cli(f"resume={run}")
    assert proc.returncode != 0
    assert "refused" in proc.stderr.strip().splitlines()[-1] and "step_000000009999.pt" in proc.stderr
    assert not marker.exists()


def test_a_truncated_newest_checkpoint_is_skipped_for_the_previous_one(tmp_path):
    args = ["algo=ppo_lag", *SHORT]
    whole = cli(*args, f"hydra.run.dir={tmp_path / 'whole'}")
    assert whole.returncode == 0, whole.stderr[-2000:]
    run_and_kill(tmp_path / "killed", args, "step_000000003000.pt")
    newest = checkpoint.list_checkpoints(tmp_path / "killed")[-1]
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    resumed = cli(f"resume={tmp_path / 'killed'}")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert f"skipping checkpoint: {newest}" in resumed.stdout + resumed.stderr
    assert_same_outputs(tmp_path / "whole", tmp_path / "killed")


def test_a_run_with_no_checkpoint_yet_restarts_cleanly(compose_cfg, tmp_path):
    from conftest import TINY

    from safecrl.runner import Runner

    overrides = TINY + ["task_sequence.tasks=[nominal,back]", "num_envs=2"]
    Runner(compose_cfg(overrides), tmp_path / "whole").run()
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "episodes.csv").write_text("global_step,task_index\n5,0\n7,")  # a killed start
    runner = Runner(compose_cfg(overrides), partial, resume=True)
    assert runner.resumed_from is None
    runner.run()
    assert (partial / "episodes.csv").read_bytes() == (tmp_path / "whole" / "episodes.csv").read_bytes()


def test_checkpoints_are_written_whole_and_only_the_newest_are_kept(tmp_path):
    for step in (100, 200, 300, 400):
        checkpoint.save({"global_step": step, "w": torch.ones(3)},
                        checkpoint.checkpoint_path(tmp_path, step), keep=2)
    names = [p.name for p in checkpoint.list_checkpoints(tmp_path)]
    assert names == ["step_000000000300.pt", "step_000000000400.pt"]
    assert not list((tmp_path / "checkpoints").glob("*.tmp"))
    state, path = checkpoint.load_latest(tmp_path)
    assert state["global_step"] == 400 and path.name == names[-1]


def test_csv_rows_reach_the_file_as_whole_lines_and_resume_drops_later_rows(tmp_path):
    path = tmp_path / "log.csv"
    log = CsvFile(path, ["step", "value"])
    log.write([1, 0.5])
    log.flush()
    mark = log.offset
    log.write([2, 0.25])
    assert path.read_bytes() == b"step,value\r\n1,0.5\r\n"  # unflushed rows are not on disk at all
    log.flush()
    log.close()
    assert mark == len("step,value\r\n1,0.5\r\n")
    again = CsvFile(path, ["step", "value"], resume_at=mark)  # back to the checkpoint's offset
    again.write([2, 0.75])
    again.close()
    assert read_csv(path)["value"].tolist() == [0.5, 0.75]
    with open(path, "a") as f:
        f.write("3,0.1")  # a line cut short by a disk fault
    assert read_csv(path)["step"].tolist() == [1, 2]


def test_a_dict_csv_widens_its_header_for_late_columns_and_resumes_by_rows(tmp_path):
    path = tmp_path / "updates.csv"
    log = CsvFile(path)
    log.write({"step": 1, "skipped": 1})  # e.g. a first update dropped under fault.on_nan=skip
    log.flush()
    log.write({"step": 2, "skipped": 0, "loss_pi": 0.5})
    log.flush()
    assert log.rows == 2
    log.write({"step": 3, "skipped": 0, "loss_pi": 0.25})
    log.close()
    frame = read_csv(path)
    assert list(frame.columns) == ["step", "skipped", "loss_pi"]  # widened, nothing dropped
    assert frame["skipped"].tolist() == [1, 0, 0] and frame["loss_pi"].tolist()[1:] == [0.5, 0.25]
    again = CsvFile(path, resume_rows=2)
    again.write({"step": 3, "skipped": 0, "loss_pi": 0.75})
    again.close()
    frame = read_csv(path)
    assert frame["step"].tolist() == [1, 2, 3] and frame["loss_pi"].tolist()[1:] == [0.5, 0.75]


def test_resume_refuses_to_start_over_a_run_whose_checkpoints_are_gone(tmp_path):
    run = tmp_path / "run"
    first = cli("algo=ppo", *SHORT, "task_sequence.steps_per_task=500", f"hydra.run.dir={run}")
    assert first.returncode == 0, first.stderr[-2000:]
    episodes = (run / "episodes.csv").read_bytes()
    for path in checkpoint.list_checkpoints(run):
        path.unlink()  # e.g. deleted to free disk
    proc = cli(f"resume={run}")
    assert proc.returncode != 0 and "no readable checkpoint" in proc.stderr.strip().splitlines()[-1]
    assert (run / "episodes.csv").read_bytes() == episodes  # nothing wiped


def test_a_refused_config_never_deletes_a_directory_it_did_not_create(tmp_path):
    mine = tmp_path / "mine"
    (mine / "important.log").mkdir(parents=True)
    (mine / "important.log" / "results.txt").write_text("keep me")
    (mine / "train.log").write_text("old log")
    proc = cli("algo.batch_size=0", f"hydra.run.dir={mine}")
    assert proc.returncode != 0
    assert (mine / "important.log" / "results.txt").read_text() == "keep me"
    assert (mine / "train.log").read_text() == "old log"


def test_sigterm_checkpoints_at_the_epoch_end_writes_metrics_and_resumes_exactly(tmp_path):
    args = ["algo=ppo_lag", *SHORT]
    whole = cli(*args, f"hydra.run.dir={tmp_path / 'whole'}")
    assert whole.returncode == 0, whole.stderr[-2000:]
    assert "finished: " in whole.stdout + whole.stderr  # the end-of-run summary
    run = tmp_path / "stopped"
    proc = subprocess.Popen([sys.executable, "-m", "safecrl", *args, f"hydra.run.dir={run}"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 240
    while not (run / "checkpoints" / "step_000000002000.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    output = proc.communicate(timeout=120)[0]
    assert proc.returncode == 143, output[-2000:]
    stopped = [line for line in output.splitlines() if "stopped by SIGTERM at step" in line]
    assert len(stopped) == 1 and f"continue with: python -m safecrl resume={run}" in stopped[0]
    step = int(stopped[0].split("at step ")[1].split(" ")[0].replace(",", ""))
    assert 2000 <= step < 6000 and step % 500 == 0  # at the end of an epoch, mid-run
    assert (run / "checkpoints" / f"step_{step:012d}.pt").exists()
    assert json.loads((run / "metrics.json").read_text())["overall"]["final_return"] is not None
    resumed = cli(f"resume={run}")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert_same_outputs(tmp_path / "whole", run)


def test_a_sigterm_repeated_at_once_is_one_stop_request_and_a_later_one_stops_now():
    """Slurm's scancel can reach a job's Python twice (slurmstepd, and srun forwarding): the run
    must still stop at its epoch's end. A repeat after the window, or a second Ctrl-C, stops now."""
    from safecrl.runner import _StopRequests

    with _StopRequests(grace_s=60, repeat_s=30) as stops:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)  # the same request, by another path
        assert stops.signum == signal.SIGTERM
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    with _StopRequests(grace_s=60, repeat_s=0), pytest.raises(SystemExit) as now:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)
    assert now.value.code == 128 + signal.SIGTERM
    with _StopRequests(grace_s=60, repeat_s=30), pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C twice: at once, whatever the window
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)  # no grace alarm left behind


def test_the_eta_after_a_resume_counts_only_this_processs_steps(tmp_path, monkeypatch, caplog):
    """90 of 100 steps were done before the resume; this process did 5 more in 50 s, so 5 steps
    remain at 10 s each: 50 s, not 50 s / 95 steps x 5 (the old rule, 2.6 s)."""
    import logging

    from safecrl.envs.task_sequence import TaskInfo
    from safecrl.run_log import RunLog

    first = RunLog(tmp_path, 100, tensorboard=False, progress=False)
    first.flush()
    state = first.state_dict(90)
    first.close()
    clock = iter([1000.0, 1050.0])
    monkeypatch.setattr("safecrl.run_log.time.perf_counter", lambda: next(clock))
    resumed = RunLog(tmp_path, 100, tensorboard=False, progress=False, resume=state)
    task = TaskInfo(index=0, name="nominal", visit=0, start_step=0, steps=100)
    with caplog.at_level(logging.INFO, logger="safecrl"):
        resumed.update(95, task, {}, sps=0.1)
    resumed.close()
    assert "eta   0.8 min" in caplog.text  # 50 s


def test_a_run_records_its_platform_and_a_resume_on_another_one_says_so(tmp_path):
    run = tmp_path / "run"
    killed_at = "step_000000002000.pt"
    run_and_kill(run, SHORT, killed_at)
    recorded = json.loads((run / "run_config" / "platform.json").read_text())
    assert recorded["packages"]["torch"] == torch.__version__ and recorded["python"]
    recorded["cpu"] = "another CPU"
    (run / "run_config" / "platform.json").write_text(json.dumps(recorded))
    resumed = cli(f"resume={run}")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resuming on another platform than the run started on (cpu differ)" in (run / "__main__.log").read_text()
