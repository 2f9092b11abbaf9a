import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from safecrl import checkpoint
from safecrl.config_check import ConfigError
from safecrl.presets import options, preset_parts
from safecrl.runner import Runner

from conftest import TINY
from helpers import EVENTS

ROOT = Path(__file__).resolve().parent.parent
RECORDER = [
    "continual_mechanism._target_=helpers.RecordingMechanism",
    "trusted_targets=[safecrl.*,helpers.*]",
]


def run_sequence(compose_cfg, tmp_path, overrides):
    cfg = compose_cfg(TINY + RECORDER + overrides)
    Runner(cfg, tmp_path).run()
    return cfg, pd.read_csv(tmp_path / "episodes.csv")


@pytest.mark.parametrize("num_envs", [1, 2, 4])
def test_task_switches_land_on_exact_global_steps(compose_cfg, tmp_path, num_envs):
    # 250 steps per task is not a multiple of 4 envs, of the 100-step epoch or of the
    # 30-step episodes: every boundary must still fall exactly on 250, 500, ...
    cfg, episodes = run_sequence(compose_cfg, tmp_path, [
        f"num_envs={num_envs}", "task_sequence.steps_per_task=250", "env.max_episode_steps=30",
        "task_sequence.tasks=[nominal,back,nominal,front]",
    ])
    # every env step belongs to exactly one logged episode (finished or cut at the switch)
    steps_per_task = episodes.groupby("task_index")["length"].sum()
    assert steps_per_task.tolist() == [250, 250, 250, 250]
    for index, rows in episodes.groupby("task_index"):
        assert rows["global_step"].min() > 250 * index
        assert rows["global_step"].max() == 250 * (index + 1)
    # episodes that were running at a switch are cut there, never continued in the new body
    cut = episodes[episodes["cut"] == 1]
    assert len(cut) == len(cut.drop_duplicates(["task_index", "env_index"]))
    assert (cut["global_step"] % 250 == 0).all()
    assert (episodes["length"] <= 30).all()
    assert episodes.groupby("task_index")["task"].first().tolist() == ["nominal", "back", "nominal", "front"]
    assert episodes.groupby("task_index")["visit"].first().tolist() == [0, 0, 1, 0]
    assert episodes["success"].isna().all()


def test_continual_world_switches_on_exact_steps_and_logs_success(compose_cfg, tmp_path):
    cfg, episodes = run_sequence(compose_cfg, tmp_path, [
        "env=continual_world", "num_envs=2", "task_sequence.steps_per_task=130",
        "env.max_episode_steps=40"])
    assert episodes.groupby("task_index")["length"].sum().tolist() == [130] * 6
    assert episodes.groupby("task_index")["task"].first().tolist() == [
        "faucet-close", "button-press", "drawer-close"] * 2
    assert episodes.groupby("task_index")["visit"].first().tolist() == [0, 0, 0, 1, 1, 1]
    finished = episodes[episodes["cut"] == 0]
    assert finished["success"].isin([0, 1]).all() and len(finished) > 0
    assert (episodes["cost"] >= 0).all()


def test_hooks_fire_once_per_boundary_in_order(compose_cfg, tmp_path):
    run_sequence(compose_cfg, tmp_path, ["num_envs=2", "task_sequence.steps_per_task=150"])
    tasks = ["nominal", "back", "nominal", "front", "back", "nominal", "front", "nominal"]
    expected = []
    for i, name in enumerate(tasks):
        visit = tasks[:i].count(name)
        expected += [("start", i, name, visit, 150 * i), ("end", i, name, visit, 150 * (i + 1))]
    assert EVENTS == expected


def test_a_failing_run_keeps_its_logs_and_checkpoints(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + RECORDER + ["+continual_mechanism.fail_at_task_end=1"])
    with pytest.raises(RuntimeError, match="injected"):
        Runner(cfg, tmp_path).run()
    episodes = pd.read_csv(tmp_path / "episodes.csv")
    assert set(episodes["task_index"]) == {0, 1}
    state, path = checkpoint.load_latest(tmp_path)  # the last task boundary before the failure
    assert state["global_step"] == 200 and path.name == "step_000000000200.pt"


def test_same_seed_same_run(compose_cfg, tmp_path):
    overrides = ["num_envs=2", "task_sequence.tasks=[nominal,back]", "env.max_episode_steps=50"]
    _, first = run_sequence(compose_cfg, tmp_path / "a", overrides)
    _, second = run_sequence(compose_cfg, tmp_path / "b", overrides)
    _, other = run_sequence(compose_cfg, tmp_path / "c", overrides + ["seed=1"])
    pd.testing.assert_frame_equal(first, second)
    assert not first["return"].equals(other["return"])


def test_bad_task_name_fails_before_training(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + ["task_sequence.tasks=[nominal,left]"])
    with pytest.raises(ConfigError, match="task_sequence.tasks.*valid: nominal, back, front"):
        Runner(cfg, tmp_path)
    assert not (tmp_path / "episodes.csv").exists()


def cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "safecrl", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def test_cli_runs_the_ant_sequence_and_writes_the_run_files(tmp_path):
    out = tmp_path / "run"
    proc = cli("algo=ppo", "env=ant", "task_sequence.steps_per_task=200", "algo.steps_per_epoch=100",
               "algo.update_iters=2", "num_envs=2", "env.max_episode_steps=60", f"hydra.run.dir={out}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    said = (proc.stdout + proc.stderr).splitlines()
    first = next(i for i, line in enumerate(said) if "run directory:" in line)
    assert f"run directory: {out} (ppo on ant, conventions=safecrl); watch it with: tensorboard --logdir {out}" in said[first]
    assert first < next(i for i, line in enumerate(said) if "step " in line and "/1,600" in line)  # before training
    episodes = pd.read_csv(out / "episodes.csv")
    assert list(episodes.columns[:8]) == ["global_step", "task_index", "task", "visit", "return",
                                          "cost", "length", "success"]
    assert episodes["task_index"].max() == 7
    assert episodes.groupby("task_index")["length"].sum().tolist() == [200] * 8
    updates = pd.read_csv(out / "updates.csv")
    assert len(updates) == 16 and updates["global_step"].iloc[-1] == 1600
    assert {"loss_pi", "loss_v", "loss_c", "kl", "entropy", "steps_per_s", "task"} <= set(updates.columns)
    assert (out / ".hydra" / "config.yaml").exists()
    assert list((out / "tb").glob("events.out.tfevents*"))
    saved = sorted(p.name for p in (out / "checkpoints").glob("step_*.pt"))  # every task end kept
    assert saved == [f"step_{200 * k:012d}.pt" for k in range(1, 9)]
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["per_task"]) == {"nominal", "back", "front"}
    assert metrics["per_task"]["nominal"]["visits"] == 4
    assert metrics["overall"]["total_cost"] == pytest.approx(
        episodes.groupby("task")["cost"].sum().div(pd.Series({"nominal": 4, "back": 2, "front": 2})).mean())


# every option of the algo group (a new preset joins by itself), and a few pairs no preset names
PRESET_RUNS = [f"algo={p}" for p in options("algo")] + [
    "algo=ppo_lag continual_mechanism=ewc", "algo=cppo_pid continual_mechanism=cf_ewc",
    "algo=cpo continual_mechanism=online_ewc"]


@pytest.mark.parametrize("algo", PRESET_RUNS)
def test_every_preset_and_combination_runs_a_short_sequence(compose_cfg, tmp_path, algo):
    parts = preset_parts(algo.split()[0].removeprefix("algo="))
    continual = algo.split("continual_mechanism=")[1] if "continual_mechanism=" in algo else parts["continual_mechanism"]
    tiny = {"replay": "continual_mechanism.capacity=10000", "packnet": "continual_mechanism.retrain_steps=5"}
    cfg = compose_cfg(TINY + algo.split() + ["task_sequence.tasks=[nominal,back,nominal]", tiny.get(continual, "seed=0")])
    # the parts read from the files are the composed ones (else the checks below would test nothing)
    assert (parts["safety_mechanism"] == "none") == cfg.safety_mechanism._target_.endswith(".NoSafety")
    assert (continual == "none") == cfg.continual_mechanism._target_.endswith(".NoContinual")
    Runner(cfg, tmp_path).run()
    updates = pd.read_csv(tmp_path / "updates.csv")
    assert len(updates) == 6 and updates["global_step"].iloc[-1] == 600
    assert np.isfinite(updates.select_dtypes("number").to_numpy()).all()
    columns = set(updates.columns)
    safety = parts["safety_mechanism"]
    if safety in ("lagrangian", "pid_lagrangian"):
        assert "safety/lambda" in columns
    if "ewc" in continual:  # one Fisher per finished visit, and a live penalty after the first
        assert updates["continual/visits"].tolist() == [0, 0, 1, 1, 2, 2]
        assert (updates["continual/penalty_grad_norm"].iloc[2:] > 0).all()
    if safety == "cpo":
        assert {"safety/case", "safety/step_fraction"} <= columns


SAFETY = {"none": ["algo=ppo", "safety_mechanism=none"], "lagrangian": ["algo=ppo", "safety_mechanism=lagrangian"],
          "pid_lagrangian": ["algo=ppo", "safety_mechanism=pid_lagrangian"],
          "reward_shaping": ["algo=ppo", "safety_mechanism=reward_shaping"], "cpo": ["algo=cpo"],
          "focops": ["algo=focops"], "cup": ["algo=cup"], "saute": ["algo=ppo_saute"]}
# every option of the continual_mechanism group (a new mechanism's file joins the grid by itself),
# with a tiny budget where an option's default is sized for a whole run; and CLEAR, replay's options
TINY_BUDGETS = {"packnet": ["continual_mechanism.retrain_steps=5"], "replay": ["continual_mechanism.capacity=10000"]}
CONTINUAL = {name: [f"continual_mechanism={name}", *TINY_BUDGETS.get(name, [])]
             for name in sorted(p.stem for p in (ROOT / "conf" / "continual_mechanism").glob("*.yaml"))}
CONTINUAL["clear"] = CONTINUAL["replay"] + ["continual_mechanism.policy_cloning=0.01",
                                            "continual_mechanism.value_cloning=true"]


@pytest.mark.parametrize("continual", sorted(CONTINUAL))
@pytest.mark.parametrize("safety", sorted(SAFETY))
def test_every_safety_mechanism_composes_with_every_continual_mechanism(compose_cfg, tmp_path, safety, continual):
    cfg = compose_cfg(TINY + SAFETY[safety] + CONTINUAL[continual] + ["task_sequence.tasks=[nominal,back,nominal]"])
    Runner(cfg, tmp_path).run()
    updates = pd.read_csv(tmp_path / "updates.csv")
    assert len(updates) == 6 and np.isfinite(updates.select_dtypes("number").to_numpy()).all()
    if "continual/penalty_grad_norm" in updates:  # a penalty (EWC's family, SI): live after the first task
        assert (updates["continual/penalty_grad_norm"].iloc[2:] > 0).all()
    if continual == "packnet":  # pruned at the first visit's last update: the second trains 2/3 of
        fraction = updates["continual/trainable_fraction"]  # each matrix (the first keeps 1/3), no bias
        assert fraction.iloc[0] == 1.0 and 0.5 < fraction.iloc[1] == fraction.iloc[2] < 2 / 3
    if continual == "clear":  # the policy KL on replayed states, once anything is stored
        assert (updates["continual/policy_kl"].iloc[2:] >= 0).all() and updates["continual/buffer_size"].iloc[-1] == 600


@pytest.mark.parametrize("override,key", [
    ("num_envs=0", "num_envs"),
    ("algo.batch_size=-3", "algo.batch_size"),
    ("algo.hidden_sizes=[64,0]", "algo.hidden_sizes"),
    ("task_sequence.tasks=[nominal,sideways]", "task_sequence.tasks"),
    ("task_sequence.steps_per_task=0", "task_sequence.steps_per_task"),
    ("algo.lr_schedule=cosine", "algo.lr_schedule"),
    ("algo.lr_schedule_steps=0", "algo.lr_schedule_steps"),
    ("+algo.update_iter=5", "algo"),  # a misspelt key reaches no argument: refused, not ignored
    ("algo._target_=os.system", "algo"),  # only trusted packages may be instantiated
    ("safety_mechanism=cpo", "trust_region_step"),
    ("env.cost_limit=-5", "cost_limit"),  # CPO on the PPO base: an impossible pair
    ("algo=safe_ewc safety_mechanism.location=both", "safety_mechanism.location"),
    ("continual_mechanism=packnet continual_mechanism.retrain_steps=-1", "continual_mechanism.retrain_steps"),
    ("algo.steps_per_epoch=-100", "algo.steps_per_epoch"),
    ("checkpoint.every_steps=0", "checkpoint.every_steps"),
    ("fault.on_nan=ignore", "fault.on_nan"),
    ("eval.episodes=0", "eval.episodes"),
    ("seed=-1", "seed"),
    ("resume=/nonexistent/run", "resume"),
    ("+env.velocty_threshold=3", "env.velocty_threshold: not an option of"),  # not task_sequence
    ("env.velocity_threshold=-1", "env.velocity_threshold=-1: must be > 0"),
    ("env.damage_mode=cut", "env.damage_mode='cut': allowed: remove, shrink"),
    ("algo.compile=fast", "algo.compile"),
    ("algo.cost_normalize=maybe", "algo.cost_normalize='maybe': allowed: true, false"),
])
def test_cli_bad_input_is_one_line_naming_the_key(tmp_path, override, key):
    out = tmp_path / "run"
    proc = cli(*override.split(), f"hydra.run.dir={out}")
    assert proc.returncode != 0
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and key in lines[0], proc.stderr
    assert not out.exists()  # refused before training: no run directory left behind


def test_periodic_evaluation_covers_every_task_at_intervals_and_task_ends(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + ["eval.enabled=true", "eval.every_steps=250", "eval.episodes=3",
                              "env.max_episode_steps=20", "task_sequence.tasks=[nominal,back,nominal]"])
    Runner(cfg, tmp_path).run()
    evals = pd.read_csv(tmp_path / "eval.csv")
    assert list(evals.columns) == ["global_step", "current_task", "eval_task", "return", "cost",
                                   "success"]
    # due at 300 (first epoch end past 250) and 500, plus every task end: 200, 400, 600
    assert sorted(evals["global_step"].unique()) == [200, 300, 400, 500, 600]
    per_point = evals.groupby("global_step")["eval_task"].value_counts()
    assert (per_point == 3).all() and set(evals["eval_task"]) == {"nominal", "back"}
    assert evals.set_index("global_step").loc[400, "current_task"].eq("back").all()
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert set(metrics["eval"]["final"]) == {"nominal", "back"}
    episodes = pd.read_csv(tmp_path / "episodes.csv")
    assert episodes["global_step"].max() == 600  # evaluation steps are not training steps


def test_raw_observations_are_stored_as_the_env_gave_them(compose_cfg, tmp_path):
    from safecrl.runner import Runner as _Runner

    cfg = compose_cfg(TINY + ["num_envs=2", "task_sequence.tasks=[nominal]"])
    runner = _Runner(cfg, tmp_path)
    runner.vec_env.set_task("nominal")
    first_obs = runner.vec_env.obs.copy()
    buf, _ = runner.learner.collect(runner.vec_env, 10)
    np.testing.assert_allclose(buf.raw_obs[0], first_obs.astype(np.float32))
    assert not np.allclose(buf.raw_obs[1], buf.raw_obs[0])  # the next row holds the next states


def test_wandb_offline_run_gets_the_same_scalars(compose_cfg, tmp_path, monkeypatch):
    from safecrl.run_log import _wandb_mode

    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.delenv("WANDB_MODE", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.netrc: no account configured
    assert _wandb_mode(None) == "offline"
    cfg = compose_cfg(TINY + ["logger=wandb", "task_sequence.tasks=[nominal,back]", "num_envs=2",
                              "env.max_episode_steps=50"])
    Runner(cfg, tmp_path).run()
    [log_file] = (tmp_path / "wandb").glob("offline-run-*/run-*.wandb")
    data = log_file.read_bytes()
    updates = pd.read_csv(tmp_path / "updates.csv")
    for column in ("loss_pi", "kl", "entropy", "steps_per_s"):  # the columns of updates.csv
        prefix = "time" if column == "steps_per_s" else "update"
        assert f"{prefix}/{column}".encode() in data, column
    assert b"episode/return" in data and b"task/index" in data  # episodes and boundary markers
    assert len(updates) == 4


def test_budget_warnings_fire_before_training(compose_cfg, tmp_path, caplog):
    cfg = compose_cfg(TINY + ["task_sequence.tasks=[nominal,back]", "task_sequence.steps_per_task=[800,4000]",
                              "num_envs=2", "env.max_episode_steps=500"])
    with caplog.at_level("WARNING", logger="safecrl"):
        Runner(cfg, tmp_path)
    lines = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any(m.startswith("task 0 (nominal): 800 steps over 2 env copies is 400 per copy, shorter than an "
                            "episode") for m in lines), lines
    assert any(m.startswith("task 1 (back): about 8 finished episodes, fewer than metrics.window=20")
               for m in lines), lines
    assert len(lines) == 2


def test_the_default_command_lands_in_outputs_and_starts_without_third_party_noise(tmp_path):
    proc = cli("task_sequence.steps_per_task=200", "algo.steps_per_epoch=100", "algo.update_iters=1",
               "eval.enabled=false", "tensorboard=false", "progress=false", "env.max_episode_steps=50",
               cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    [run] = (tmp_path / "outputs" / "halfcheetah" / "ppo").iterdir()
    assert run.name.endswith("_seed0") and (run / "metrics.json").exists()
    log = proc.stdout + proc.stderr
    assert "OpenGL" not in log and "Warning" not in log
    assert f"finished: {run.relative_to(tmp_path)}" in log or f"finished: {run}" in log


def test_help_shows_the_groups_a_user_picks_and_the_other_commands():
    out = cli("--help").stdout
    for group in ("env ", "algo ", "safety_mechanism", "continual_mechanism", "conventions", "experiment"):
        assert f"\n  {group}" in out
    for command in ("safecrl.report", "safecrl.metrics", "safecrl.evaluate", "safecrl.bench", "safecrl.sweeps"):
        assert command in out
    assert "tuned/" not in out and "sweep/base" not in out
    for group in ("algo", "safety_mechanism", "continual_mechanism"):  # listed from the groups' files
        missing = [f.stem for f in (ROOT / "conf" / group).glob("*.yaml") if f.stem not in out]
        assert not missing, f"--help does not list {group} options {missing} (conf/config.yaml's help)"


def test_report_says_when_a_path_does_not_exist(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "safecrl.report", str(tmp_path / "nope"), "--out",
                           str(tmp_path / "r")], capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines()[-1] == f"safecrl.report: no such directory: {tmp_path / 'nope'}"


def test_resume_of_a_folder_that_holds_no_run_is_refused_and_leaves_it_as_it_was(tmp_path):
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "mine.txt").write_text("keep me")
    proc = cli(f"resume={folder}")
    assert proc.returncode != 0
    assert proc.stderr.strip().splitlines()[-1].startswith(f"safecrl: invalid config: resume={folder}: not a safecrl run")
    assert sorted(p.name for p in folder.iterdir()) == ["mine.txt"]  # no stray __main__.log or .hydra/
