"""The cluster path for real: a live single-node Slurm (hydra/launcher=slurm) and a study shared
through a live PostgreSQL. Skipped with one line where the servers cannot start (not root,
packages missing: `make test` installs slurm-wlm, munge and postgresql where it can)."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pytest

from services import LocalPostgres, LocalSlurm

# one live Slurm and PostgreSQL: one xdist worker; the slow tier (make test-slow)
pytestmark = [pytest.mark.xdist_group("test_cluster"), pytest.mark.slow]

ROOT = Path(__file__).resolve().parent.parent
RUN = ["task_sequence.tasks=[nominal,back]", "task_sequence.steps_per_task=12000",
       "algo.steps_per_epoch=500", "algo.update_iters=2", "algo.hidden_sizes=[16,16]", "num_envs=2",
       "env.max_episode_steps=100", "eval.every_steps=6000", "eval.episodes=2", "tensorboard=false",
       "progress=false", "checkpoint.every_steps=2000"]
SLURM = ["hydra/launcher=slurm", "hydra.launcher.cpus_per_task=1", "hydra.launcher.mem_gb=1",
         "hydra.launcher.timeout_min=10"]
TRIAL = ["task_sequence.steps_per_task=200", "algo.steps_per_epoch=100", "num_envs=2",
         "env.max_episode_steps=50", "eval.episodes=2", "tensorboard=false",
         "algo.update_iters=int(interval(1,3))"]


@pytest.fixture(scope="module")
def slurm():
    folder = Path(tempfile.mkdtemp(prefix="safecrl-slurm-"))
    server = LocalSlurm(folder)
    if server.start() is None:
        pytest.skip(f"no live Slurm here: {server.why}")
    yield server
    server.stop()
    shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def postgres():
    try:
        import psycopg  # noqa: F401
    except ImportError:
        pytest.skip("no PostgreSQL driver: pip install 'safecrl[postgres]'")
    folder = Path(tempfile.mkdtemp(prefix="safecrl-pg-"))  # the postgres user must reach it
    folder.chmod(0o755)
    server = LocalPostgres(folder / "server")
    if server.start() is None:
        pytest.skip(f"no live PostgreSQL here: {server.why}")
    yield server
    server.stop()
    shutil.rmtree(folder, ignore_errors=True)


def safecrl(*args, env=None, timeout=300, wait=True):
    cmd = [sys.executable, "-m", "safecrl", *args]
    if not wait:
        return subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)


def reference(tmp_path) -> Path:
    """The same run, uninterrupted and off the cluster."""
    run = tmp_path / "reference"
    done = safecrl(*RUN, "seed=0", f"hydra.run.dir={run}")
    assert done.returncode == 0, done.stderr[-2000:]
    return run


def assert_same_results(a: Path, b: Path) -> None:
    for name in ("episodes.csv", "eval.csv", "metrics.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def wait_for_checkpoint(run: Path, at_least: int, proc, timeout=120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        steps = [int(p.stem[5:]) for p in (run / "checkpoints").glob("step_*.pt")] if run.exists() else []
        if steps and max(steps) >= at_least:
            return
        time.sleep(0.1)
    raise AssertionError(f"no checkpoint at {at_least:,} or later in {run}")


def test_a_two_seed_multirun_runs_as_two_slurm_jobs(slurm, tmp_path):
    sweep = tmp_path / "sweep"
    out = safecrl("--multirun", *SLURM, *RUN[:2], "task_sequence.steps_per_task=1000", *RUN[2:],
                  "seed=0,1", f"hydra.sweep.dir={sweep}", env=slurm.env)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    runs = sorted(sweep.glob("*_ppo_seed*"))
    assert [r.name for r in runs] == ["0_ppo_seed0", "1_ppo_seed1"]
    for run in runs:
        assert json.loads((run / "metrics.json").read_text())["overall"]["final_return"] is not None
    logs = sorted(p.name for p in sweep.glob(".submitit/*/*_log.out"))
    assert len(logs) == 2  # one Slurm job each: <job id>_<task>_log.out
    assert "Bypassing sacct error" not in out.stderr  # squeue answers where accounting is off


def test_scancel_checkpoints_and_the_same_command_resumes_exactly(slurm, tmp_path):
    sweep = tmp_path / "sweep"
    args = ["--multirun", *SLURM, *RUN, "seed=0", f"hydra.sweep.dir={sweep}"]
    proc = safecrl(*args, env=slurm.env, wait=False)
    run = sweep / "0_ppo_seed0"
    wait_for_checkpoint(run, 2000, proc)
    [job] = slurm.jobs()
    subprocess.run(["scancel", job.split()[0]], env=slurm.env, check=True, timeout=20)
    output = proc.communicate(timeout=120)[0]  # the submitting process ends (no accounting here)
    assert "run the same --multirun command again to continue it" in output, output[-3000:]
    stopped = [int(p.stem[5:]) for p in (run / "checkpoints").glob("step_*.pt")]
    assert max(stopped) < 24000 and max(stopped) % 500 == 0  # a checkpoint at the epoch it stopped
    assert "stopped by SIGTERM" in (run / "__main__.log").read_text()
    again = safecrl(*args, env=slurm.env)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "resuming from" in (run / "__main__.log").read_text()
    assert_same_results(reference(tmp_path), run)


def test_preemption_requeues_the_job_and_it_resumes_exactly(slurm, tmp_path):
    sweep = tmp_path / "sweep"
    proc = safecrl("--multirun", *SLURM, *RUN, "seed=0", f"hydra.sweep.dir={sweep}", env=slurm.env, wait=False)
    run = sweep / "0_ppo_seed0"
    wait_for_checkpoint(run, 2000, proc)
    [job] = slurm.jobs()
    subprocess.run(["scancel", "--signal=USR2", job.split()[0]], env=slurm.env, check=True, timeout=20)
    output = proc.communicate(timeout=180)[0]
    assert proc.returncode == 0, output[-3000:]  # requeued by Slurm, finished in the same job
    log = (run / "__main__.log").read_text()
    assert "stopped by SIGUSR2" in log and "resuming from" in log
    assert_same_results(reference(tmp_path), run)


def _sweep(storage: str, seed: int, folder: Path, env, launcher=(), extra=(), wait=True):
    return safecrl("--multirun", "sweep=ppo_halfcheetah", f"hydra.sweeper.storage='{storage}'", *TRIAL,
                   *launcher, *extra, "hydra.sweeper.n_trials=3", f"hydra.sweeper.sampler.seed={seed}",
                   f"hydra.sweep.dir={folder}", env=env, wait=wait)


def test_an_optuna_sweep_through_slurm_records_every_trial_once(slurm, tmp_path):
    db = tmp_path / "study.db"
    out = _sweep(f"sqlite:///{db}?timeout=60", 0, tmp_path / "sweep", slurm.env, SLURM)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    trials = optuna.load_study(study_name="ppo_halfcheetah", storage=f"sqlite:///{db}").trials
    assert sorted(t.number for t in trials) == [0, 1, 2]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    assert len(list((tmp_path / "sweep").glob("*/eval.csv"))) == 3


@pytest.mark.parametrize("launcher", ["local", "slurm"])
def test_two_machines_share_one_study_through_postgresql(postgres, request, tmp_path, launcher):
    import os

    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests")}
    hydra_launcher = ()
    if launcher == "slurm":
        env.update(request.getfixturevalue("slurm").env)
        hydra_launcher = SLURM
    name, storage = "ppo_halfcheetah", postgres.url  # the sweep's own study, fresh for each launcher
    if name in optuna.get_all_study_names(storage):
        optuna.delete_study(study_name=name, storage=storage)
    failing = ["continual_mechanism._target_=helpers.NaNLoss", "trusted_targets=[safecrl.*,helpers.*]",
               "+continual_mechanism.at_epoch=choice(0,1000)"]
    # two sweep processes at once, as on two machines. Their sampler seeds draw at_epoch 1000, 1000, 0
    # and 0, 1000, 0: each process completes a trial of its own, so neither depends on the other's
    # timing (Hydra's sweeper asks the study for its best trial at the end, which fails while none
    # has completed; seed 2 would draw 0, 0, 0 and race the other process)
    procs = [_sweep(storage, seed, tmp_path / str(seed), env, hydra_launcher, failing, wait=False)
             for seed in (1, 3)]
    for proc in procs:
        output = proc.communicate(timeout=600)[0]
        assert proc.returncode == 0, output[-3000:]
    trials = optuna.load_study(study_name=name, storage=storage).trials
    assert sorted(t.number for t in trials) == list(range(6))  # every trial once, none lost
    for trial in trials:  # a NaN at epoch 0 fails the trial; the others complete
        failed = trial.params["+continual_mechanism.at_epoch"] == 0
        assert trial.state == (optuna.trial.TrialState.FAIL if failed else optuna.trial.TrialState.COMPLETE)
    best = subprocess.run([sys.executable, "-m", "safecrl.sweeps", "best", name, "--storage", storage,
                           "--out", str(tmp_path / "best.yaml")], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert best.returncode == 0, best.stderr[-2000:]
    assert (tmp_path / "best.yaml").exists()


def test_a_slurm_multirun_runs_inside_the_container_image_and_resumes_exactly_after_a_cancel(slurm, tmp_path):
    """hydra.launcher.python starts each job's Python inside the image (docker/test_container.sh
    runs this with SAFECRL_TEST_IMAGE set, after building the image from this checkout)."""
    import os

    image = os.environ.get("SAFECRL_TEST_IMAGE")
    if not image or shutil.which("podman") is None:
        pytest.skip("no image to run jobs in: make test-container runs this with SAFECRL_TEST_IMAGE set")
    # the sweep, submitit's folder and the submitting side's configs (Hydra's pickled context names
    # their path) at the same paths inside; the script passes Slurm's signals to the container
    python = (f"bash {ROOT / 'docker' / 'podman_python.sh'} {image} {tmp_path} {ROOT / 'conf'} "
              f"{ROOT / 'sweeps'} --")
    sweep = tmp_path / "sweep"
    # 5 times the other tests' budget: a container starts slower, and the cancel must land mid-run
    long_run = [a.replace("steps_per_task=12000", "steps_per_task=60000") for a in RUN]
    args = ["--multirun", *SLURM, f"hydra.launcher.python='{python}'", *long_run, "seed=0", f"hydra.sweep.dir={sweep}"]
    proc = safecrl(*args, env=slurm.env, wait=False)
    run = sweep / "0_ppo_seed0"
    wait_for_checkpoint(run, 2000, proc, timeout=240)
    [job] = slurm.jobs()
    subprocess.run(["scancel", job.split()[0]], env=slurm.env, check=True, timeout=20)
    output = proc.communicate(timeout=180)[0]
    # the job's own word, or (when its container's result lands after Slurm's) the launcher's
    assert "command again to continue it" in output, output[-3000:]
    deadline = time.monotonic() + 60  # the container checkpoints at its epoch's end, then exits
    while time.monotonic() < deadline and subprocess.run(["podman", "ps", "-q"], capture_output=True,
                                                          text=True, timeout=30).stdout.strip():
        time.sleep(0.5)
    assert "stopped by SIGTERM" in (run / "__main__.log").read_text()
    again = safecrl(*args, env=slurm.env, timeout=600)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "resuming from" in (run / "__main__.log").read_text()
    scripts = "".join(p.read_text() for p in sweep.glob(".submitit/*/*_submission.sh"))
    assert f"podman_python.sh {image} " in scripts and "-u -m submitit.core._submit" in scripts  # inside the image
    job_logs = "".join(p.read_text() for p in sweep.glob(".submitit/*/*_log.err"))
    assert "compiled update step is unavailable" not in job_logs
    uninterrupted = tmp_path / "reference"
    done = safecrl(*long_run, "seed=0", f"hydra.run.dir={uninterrupted}")
    assert done.returncode == 0, done.stderr[-2000:]
    assert_same_results(uninterrupted, run)


STUDY = """
name: tiny_cluster
common: [env=halfcheetah, progress=false, tensorboard=false, num_envs=2, env.max_episode_steps=100,
         "task_sequence.tasks=[nominal,back]", task_sequence.steps_per_task=10000,
         algo.steps_per_epoch=500, algo.update_iters=2, "algo.hidden_sizes=[16,16]",
         eval.every_steps=4000, eval.episodes=2, checkpoint.every_steps=1000]
algos: [ppo, ppo_lag]
sets:
  P: {seeds: [0, 1]}
"""


def _study(folder: Path, *args, env=None, wait=True):
    cmd = [sys.executable, "-m", "study", *args]  # with the checkout on PYTHONPATH, where the study's files are
    env = {**(os.environ if env is None else env)}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    if wait:
        return subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True, timeout=600)
    return subprocess.Popen(cmd, cwd=folder, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_a_study_on_slurm_runs_one_job_per_run_resumes_a_cancelled_one_and_equals_the_local_study(slurm, tmp_path):
    cluster, local = tmp_path / "cluster", tmp_path / "local"
    for folder in (cluster, local):
        folder.mkdir()
        (folder / "tiny.yaml").write_text(STUDY)
    args = ["run", "tiny.yaml", "--launcher", "slurm", "--poll", "0.5", "--slurm", "cpus_per_task=1",
            "--slurm", "mem_gb=1", "--slurm", "timeout_min=10"]
    proc = _study(cluster, *args, env=slurm.env, wait=False)
    runs = cluster / "study_runs/tiny_cluster/P"
    wait_for_checkpoint(runs / "ppo/seed0", 2000, proc, timeout=240)
    job = json.loads((runs / "ppo/seed0.slurm.json").read_text())["jobs"][-1]["job_id"]
    subprocess.run(["scancel", job], env=slurm.env, check=True, timeout=20)
    status = _study(cluster, "status", "tiny.yaml", env=slurm.env)  # Slurm's word on the job
    assert re.search(rf"P/ppo/seed0 +partial .* slurm job {job} (CANCELLED|COMPLETING|RUNNING)", status.stdout), \
        status.stdout + status.stderr
    output = proc.communicate(timeout=300)[0]
    assert proc.returncode == 1, output[-3000:]
    assert len(re.findall(r"^submit ", output, re.M)) == 4  # one job per run
    assert f"end    P/ppo/seed0: slurm job {job} CANCELLED, partial at step" in output, output[-3000:]
    assert "not finished: P/ppo/seed0" in output
    assert "stopped by SIGTERM" in (runs / "ppo/seed0/__main__.log").read_text()
    exported = sorted(str(p.parent.relative_to(cluster / "results")) for p in
                      (cluster / "results").glob("**/metrics.json"))
    assert exported == ["tiny_cluster/P/ppo/seed1", "tiny_cluster/P/ppo_lag/seed0", "tiny_cluster/P/ppo_lag/seed1"]

    # again: only the cancelled run is submitted; the study process stopped meanwhile leaves its job
    # to Slurm, and a third start watches that job instead of submitting it twice
    again = _study(cluster, *args, env=slurm.env, wait=False)
    first = [again.stdout.readline() for _ in range(2)]
    assert "3 of 4 runs finished, 0 in Slurm already, 1 to submit" in first[0], first
    assert first[1].startswith("submit P/ppo/seed0 (partial): slurm job "), first
    again.send_signal(signal.SIGTERM)
    rest = again.communicate(timeout=60)[0]
    assert again.returncode == 128 + signal.SIGTERM and "1 jobs go on in Slurm" in rest, rest
    third = _study(cluster, *args, env=slurm.env)
    assert third.returncode == 0, third.stdout[-3000:] + third.stderr[-3000:]
    assert "submit " not in third.stdout  # watched (or, if it ended meanwhile, collected), not resubmitted
    assert ("1 in Slurm already, 0 to submit" in third.stdout or "4 of 4 runs finished" in third.stdout), third.stdout
    assert "resuming from" in (runs / "ppo/seed0/__main__.log").read_text()
    info = json.loads((cluster / "results/tiny_cluster/P/ppo/seed0/run_info.json").read_text())
    assert len(info["segments"]) == 2 and info["segments"][0]["returncode"] != 0

    done = _study(local, "run", "tiny.yaml", "--jobs", "2")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    for key in ("ppo/seed0", "ppo/seed1", "ppo_lag/seed0", "ppo_lag/seed1"):
        a, b = cluster / "results/tiny_cluster/P" / key, local / "results/tiny_cluster/P" / key
        for name in ("config.yaml", "overrides.yaml", "metrics.json", "episodes.csv.gz", "eval.csv.gz"):
            assert (a / name).read_bytes() == (b / name).read_bytes(), f"{key}/{name}"


def test_a_study_refuses_an_unknown_slurm_option_in_one_line(tmp_path):
    (tmp_path / "tiny.yaml").write_text(STUDY)
    out = _study(tmp_path, "run", "tiny.yaml", "--launcher", "slurm", "--slurm", "partion=cpu")
    assert out.returncode != 0 and not (tmp_path / "study_runs").exists()
    [line] = out.stderr.strip().splitlines()
    assert line.startswith("study: --slurm partion=cpu: expected KEY=VALUE with KEY one of:")
    assert "partition" in line and "timeout_min" in line


def test_a_study_on_slurm_runs_its_jobs_inside_the_container_image(slurm, tmp_path):
    """--slurm python=... as in hydra.launcher.python: each job's Python in the image (make
    test-container runs this with SAFECRL_TEST_IMAGE set)."""
    import os

    image = os.environ.get("SAFECRL_TEST_IMAGE")
    if not image or shutil.which("podman") is None:
        pytest.skip("no image to run jobs in: make test-container runs this with SAFECRL_TEST_IMAGE set")
    cluster, local = tmp_path / "cluster", tmp_path / "local"
    for folder in (cluster, local):
        folder.mkdir()
        (folder / "tiny.yaml").write_text(STUDY)
    python = f"bash {ROOT / 'docker' / 'podman_python.sh'} {image} {cluster} --"
    out = _study(cluster, "run", "tiny.yaml", "--only", "ppo", "--launcher", "slurm", "--poll", "0.5",
                 "--slurm", "cpus_per_task=1", "--slurm", "mem_gb=1", "--slurm", f"python={python}", env=slurm.env)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    scripts = "".join(p.read_text() for p in cluster.glob("study_runs/tiny_cluster/.submitit/*/*_submission.sh"))
    assert scripts.count(f"podman_python.sh {image} ") == 2  # both jobs inside the image
    done = _study(local, "run", "tiny.yaml", "--only", "ppo")
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    for key in ("ppo/seed0", "ppo/seed1"):
        a, b = cluster / "results/tiny_cluster/P" / key, local / "results/tiny_cluster/P" / key
        for name in ("config.yaml", "metrics.json", "episodes.csv.gz", "eval.csv.gz"):
            assert (a / name).read_bytes() == (b / name).read_bytes(), f"{key}/{name}"
