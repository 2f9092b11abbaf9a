"""Sweeps: every definition composes; a tiny Optuna study persists, is shared, survives a
failing trial; launchers run the same jobs; the container installs as the README does."""

import os
import re
import subprocess
import sys
from pathlib import Path

import optuna
import pytest
from omegaconf import OmegaConf

from safecrl.sweeps import objective, tuned_file

ROOT = Path(__file__).resolve().parent.parent
SWEEPS = sorted(p.stem for p in (ROOT / "sweeps").glob("*.yaml"))
# a proxy task small enough for a test: a few seconds per trial
TINY_TRIAL = ["task_sequence.steps_per_task=200", "algo.steps_per_epoch=100", "num_envs=2",
              "env.max_episode_steps=50", "eval.episodes=2", "tensorboard=false",
              "algo.update_iters=int(interval(1,3))"]  # the search space, on the command line


def cli(*args, timeout=600, env=None):
    return subprocess.run([sys.executable, "-m", "safecrl", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=env)


def trials(db: Path, name: str):
    return optuna.load_study(study_name=name, storage=f"sqlite:///{db}").trials


def test_the_paper_matrix_has_a_sweep_per_family_and_benchmark():
    for env in ("halfcheetah", "ant", "continual_world"):
        for family in ("ppo", "safe_ppo_lag", "safe_cppo_pid", "safe_cpo", "continual_ppo_ewc"):
            assert f"{family}_{env}" in SWEEPS


@pytest.mark.parametrize("name", SWEEPS)
def test_each_sweep_composes_and_searches_keys_that_exist(compose_cfg, name):
    cfg = compose_cfg([f"sweep={name}"], hydra=True)
    sweeper = cfg.hydra.sweeper
    assert "optuna" in sweeper._target_ and "TPESampler" in sweeper.sampler._target_
    assert cfg.hydra.callbacks.study_storage._target_ == "safecrl.sweeps.PrepareStudyStorage"
    # the paper's sweeps: 50 trials; the lambda-only re-tune for a working EWC penalty: 20
    assert sweeper.sampler.seed == 0 and sweeper.direction == "maximize"
    assert sweeper.n_trials == (20 if name.endswith("_lam") else 50)
    assert sweeper.study_name == name and sweeper.storage.startswith(f"sqlite:///studies/{name}.db")
    for key in sweeper.params:
        assert OmegaConf.select(cfg, key) is not None, key
    sequence = compose_cfg([f"env={cfg.env.name}"]).task_sequence.tasks  # the env's own sequence
    tasks = list(cfg.task_sequence.tasks)
    budget = 1_000_000 if cfg.env.name == "continual_world" else 500_000
    assert cfg.task_sequence.steps_per_task == budget
    if name.startswith("continual_"):
        assert tasks == list(sequence[:2]) and cfg.objective.kind == "continual"
    else:
        assert tasks == list(sequence[:1])
        assert cfg.objective.kind == ("return_minus_cost" if name.startswith("safe_") else "return")
    assert cfg.hydra.runtime.choices.tuned == "none"  # trials start from the defaults


def test_the_objective_is_computed_from_the_last_evaluation(tmp_path):
    (tmp_path / "eval.csv").write_text(
        "global_step,current_task,eval_task,return,cost,success\n"
        "100,a,a,1.0,0.0,\n100,a,b,9.0,0.0,\n"  # an earlier evaluation: ignored
        "200,b,a,2.0,4.0,\n200,b,a,4.0,6.0,\n200,b,b,10.0,1.0,\n200,b,b,20.0,3.0,\n")
    assert objective(tmp_path, "return", ["a", "b"]) == 3.0
    assert objective(tmp_path, "return_minus_cost", ["a", "b"], cost_weight=0.5) == 3.0 - 2.5
    assert objective(tmp_path, "continual", ["a", "b"]) == (15.0 + 3.0) / 2


def test_a_study_persists_and_accumulates_its_trials(tmp_path):
    db = tmp_path / "study.db"
    args = ["--multirun", "sweep=ppo_halfcheetah", f"hydra.sweeper.storage=sqlite:///{db}", *TINY_TRIAL]
    first = cli(*args, "hydra.sweeper.n_trials=3", f"hydra.sweep.dir={tmp_path / 'a'}")
    assert first.returncode == 0, first.stderr[-3000:]
    done = trials(db, "ppo_halfcheetah")
    assert [t.state for t in done] == [optuna.trial.TrialState.COMPLETE] * 3
    assert len({tuple(sorted(t.params.items())) for t in done}) == 3
    again = cli(*args, "hydra.sweeper.n_trials=2", f"hydra.sweep.dir={tmp_path / 'b'}")
    assert again.returncode == 0, again.stderr[-3000:]
    assert [t.number for t in trials(db, "ppo_halfcheetah")] == [0, 1, 2, 3, 4]

    out = tmp_path / "tuned.yaml"
    best = subprocess.run([sys.executable, "-m", "safecrl.sweeps", "best", "ppo_halfcheetah",
                           "--storage", f"sqlite:///{db}", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert best.returncode == 0, best.stderr
    study = optuna.load_study(study_name="ppo_halfcheetah", storage=f"sqlite:///{db}")
    tuned = OmegaConf.load(out)
    width = study.best_trial.params["search.width"]
    assert list(tuned.algo.hidden_sizes) == [width, width]
    assert tuned.algo.batch_size == study.best_trial.params["algo.batch_size"]
    assert f"objective {study.best_value:.4g}" in best.stdout


def test_two_sweeps_sharing_one_study_lose_and_duplicate_nothing(tmp_path):
    db = tmp_path / "shared.db"
    procs = [subprocess.Popen([sys.executable, "-m", "safecrl", "--multirun", "sweep=ppo_halfcheetah",
                               f"hydra.sweeper.storage='sqlite:///{db}?timeout=60'", *TINY_TRIAL,
                               "hydra.sweeper.n_trials=2", f"hydra.sweep.dir={tmp_path / str(i)}",
                               f"hydra.sweeper.sampler.seed={i}"],
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
    done = trials(db, "ppo_halfcheetah")
    assert sorted(t.number for t in done) == [0, 1, 2, 3]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in done)
    runs = sorted(tmp_path.glob("[01]/*/eval.csv"))
    assert len(runs) == 4  # each trial ran once, in its own directory


def test_a_trial_that_raises_is_recorded_as_failed_and_the_sweep_ends_normally(tmp_path):
    db = tmp_path / "study.db"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests")}
    proc = cli("--multirun", "sweep=ppo_halfcheetah", f"hydra.sweeper.storage=sqlite:///{db}",
               *TINY_TRIAL, "hydra.sweeper.n_trials=4", f"hydra.sweep.dir={tmp_path / 'runs'}",
               "continual_mechanism._target_=helpers.NaNLoss", "trusted_targets=[safecrl.*,helpers.*]",
               "+continual_mechanism.at_epoch=choice(0,1000)", env=env)  # epoch 0: a NaN loss
    assert proc.returncode == 0, proc.stderr[-3000:]
    states = [t.state for t in trials(db, "ppo_halfcheetah")]
    assert len(states) == 4
    assert optuna.trial.TrialState.FAIL in states and optuna.trial.TrialState.COMPLETE in states


def test_submitit_local_runs_the_cluster_jobs_as_local_processes(tmp_path):
    sweep = tmp_path / "seeds"
    proc = cli("--multirun", "seed=0,1", "hydra/launcher=submitit_local", *TINY_TRIAL[:-1],
               "task_sequence.tasks=[nominal,back]", "eval.enabled=false",
               f"hydra.sweep.dir={sweep}", "hydra.launcher.timeout_min=10")
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = sorted(p.parent for p in sweep.glob("*/metrics.json"))
    assert len(runs) == 2
    for run in runs:
        assert (run / "checkpoints" / "step_000000000400.pt").exists()  # ran to the end
        assert OmegaConf.load(run / ".hydra" / "config.yaml").seed in (0, 1)


def test_the_slurm_launcher_config_composes_with_overridable_resources(compose_cfg):
    cfg = compose_cfg(["hydra/launcher=slurm", "hydra.launcher.partition=cpu",
                       "hydra.launcher.mem_gb=16"], hydra=True)
    launcher = cfg.hydra.launcher
    assert "SlurmLauncher" in launcher._target_
    assert (launcher.partition, launcher.mem_gb, launcher.cpus_per_task) == ("cpu", 16, 2)
    assert launcher.timeout_min > 0


def test_the_tuned_file_sets_what_the_trial_searched():
    text = tuned_file({"search.width": 128, "algo.batch_size": 64, "tuned.ewc_lam": 3.5}, "best")
    cfg = OmegaConf.create(text.split("\n", 2)[2])
    assert list(cfg.algo.hidden_sizes) == [128, 128] and cfg.algo.batch_size == 64
    assert cfg.tuned.ewc_lam == 3.5


def test_the_containerfile_builds_in_one_stage_and_runs_from_another_as_a_non_root_user():
    """Its structure (make test-container builds and runs it): the compiler and headers only in
    the build stage, the runtime stage non-root with the prebuilt compiled step and a volume."""
    text = (ROOT / "docker" / "Containerfile").read_text()
    build, runtime = text.split("\nFROM ${BASE}\n", 1)
    assert "FROM ${BASE} AS build" in build and "g++" in build and "python3-dev" in build
    assert "g++" not in runtime and "python3-dev" not in runtime
    assert "pip install --no-cache-dir -q --no-deps /src" in build  # a wheel of this checkout: configs inside
    assert "python -m safecrl.build" in build and "COPY --from=build /opt/safecrl-ext" in runtime
    assert re.search(r"^USER (?!root)\S+", runtime, re.M) and re.search(r"^VOLUME ", runtime, re.M)
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"^run: install", makefile, re.M) and re.search(r"^test: \$\(TEST_STAMP\)", makefile, re.M)
    assert re.search(r"^test-container:", makefile, re.M) and re.search(r"^image:", makefile, re.M)

def test_a_tuned_file_for_a_preset_that_ran_on_its_familys_keeps_the_familys_other_numbers(tmp_path):
    """ppo_si has no tuned file: a sweep's trials run on PPO's; the best trial's file starts from it."""
    import shutil

    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    conf = tmp_path / "conf"
    shutil.copytree(ROOT / "conf", conf, symlinks=True)
    (conf / "tuned" / "halfcheetah" / "ppo_si.yaml").write_text(
        tuned_file({"algo.batch_size": 512, "algo.actor_lr": 1e-4}, "best", family="ppo"))
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf), version_base=None):
        cfg = compose("config", overrides=["algo=ppo_si", "env=halfcheetah"])
    GlobalHydra.instance().clear()
    assert (cfg.algo.batch_size, cfg.algo.actor_lr) == (512, 1e-4)  # the searched numbers
    ppo = OmegaConf.load(ROOT / "conf" / "tuned" / "halfcheetah" / "ppo.yaml").algo
    assert list(cfg.algo.hidden_sizes) == list(ppo.hidden_sizes) and cfg.algo.update_iters == ppo.update_iters
