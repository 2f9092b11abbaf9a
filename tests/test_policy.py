"""A trained policy loaded, evaluated and filmed as a researcher does it."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import safecrl
from safecrl.evaluate import evaluate
from safecrl.runner import Runner

from conftest import TINY

pytestmark = pytest.mark.xdist_group("test_policy")  # the module's one trained run: keep it on one xdist worker

ROOT = Path(__file__).resolve().parent.parent
RUN = TINY + ["task_sequence.tasks=[nominal,back]", "task_sequence.steps_per_task=1000",
              "env.max_episode_steps=50", "num_envs=2", "eval.enabled=true", "eval.episodes=3",
              "eval.every_steps=100000", "checkpoint.every_steps=300", "checkpoint.keep=1"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from hydra import compose, initialize_config_dir

    from conftest import CONF_DIR

    path = tmp_path_factory.mktemp("trained")
    with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
        cfg = compose(config_name="config", overrides=RUN)
    Runner(cfg, path).run()
    (path / "run_config").mkdir()
    from omegaconf import OmegaConf

    OmegaConf.save(cfg, path / "run_config" / "config.yaml")
    return path


def test_task_end_checkpoints_survive_rotation(run_dir):
    kept = sorted(p.name for p in (run_dir / "checkpoints").glob("step_*.pt"))
    # keep=1 rotating one (the newest, the run's end) beside the task ends: 1000 and 2000
    assert kept == ["step_000000001000.pt", "step_000000002000.pt"]


def test_a_loaded_policy_reproduces_the_runs_first_evaluation_exactly(run_dir):
    # the first evaluation ran at the end of task 0, with fresh env copies: the policy of that
    # task end on the same copies gives the same episodes
    policy = safecrl.load_policy(run_dir, task_end=0)
    assert policy.global_step == 1000 and policy.tasks == ["nominal", "back"]
    records = evaluate(policy, policy.tasks, episodes=3, seed=0)
    logged = pd.read_csv(run_dir / "eval.csv")
    first = logged[logged["global_step"] == 1000]
    for task in policy.tasks:
        ours = [float(f"{r.ret:.6g}") for r in records[task]]
        assert ours == first[first["eval_task"] == task]["return"].tolist()
    last = safecrl.load_policy(run_dir)
    assert last.global_step == 2000 and last.checkpoint.name == "step_000000002000.pt"
    env = last.make_env("back")
    obs, _ = env.reset(seed=0)
    action = last.act(obs)
    assert action.shape == env.action_space.shape and np.all(np.abs(action) <= 1)
    assert np.array_equal(last.act(obs), action)  # deterministic: the mean
    assert not np.array_equal(last.act(obs, deterministic=False), action)


def test_evaluate_prints_per_task_results_and_films_a_playable_video(run_dir, tmp_path):
    import imageio.v2 as imageio

    video = tmp_path / "policy.mp4"
    out = subprocess.run([sys.executable, "-m", "safecrl.evaluate", str(run_dir), "--task", "back",
                          "--episodes", "2", "--video", str(video)], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    if "libOSMesa" in out.stderr or "OSMesa" in out.stderr and out.returncode:
        pytest.skip("offscreen rendering needs libOSMesa (apt-get install libosmesa6)")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "policy at step 2,000" in out.stdout and "\nback " in out.stdout and "nominal" not in out.stdout
    reader = imageio.get_reader(video)
    assert reader.count_frames() == 25  # one 50-step episode of the one task, every 2nd step
    frames = [reader.get_data(i) for i in range(25)]
    assert frames[0].shape == (480, 480, 3)
    assert all(robot_pixels(f) > 500 for f in frames)  # the tracking camera keeps the cheetah in view
    assert "frames/s)" in out.stdout


def robot_pixels(frame: np.ndarray) -> int:
    """Pixels of the robots' orange-brown body: red well above blue (the floor is grey-green, the sky dark)."""
    f = frame.astype(int)
    return int(((f[..., 0] - f[..., 2]) > 40).sum())


@pytest.mark.parametrize("env_id,damage", [("safecrl/DamagedHalfCheetahVelocity-v0", "nominal"),
                                           ("safecrl/DamagedHalfCheetahVelocity-v0", "back"),
                                           ("safecrl/DamagedAntVelocity-v0", "front")])
def test_the_robots_camera_follows_it_where_gymnasiums_free_camera_loses_it(env_id, damage):
    import ctypes.util

    import gymnasium as gym
    import mujoco

    if ctypes.util.find_library("OSMesa") is None:
        pytest.skip("offscreen rendering needs libOSMesa (apt-get install libosmesa6)")
    seen = {}
    for camera, kwargs in (("track", {}), ("free", {"camera_id": -1})):
        env = gym.make(env_id, damage=damage, render_mode="rgb_array", width=160, height=160, **kwargs)
        env.reset(seed=0)
        before = robot_pixels(env.render())
        sim = env.unwrapped
        sim.data.qpos[0] += 20.0  # the robot 20 m down the track
        mujoco.mj_forward(sim.model, sim.data)
        seen[camera] = (before, robot_pixels(env.render()))
        env.close()
    assert seen["free"][0] > 100 and seen["free"][1] == 0  # Gymnasium's default camera: gone
    assert seen["track"][1] > 100 and seen["track"][1] > 0.5 * seen["track"][0]


def test_filming_without_the_offscreen_library_fails_in_one_line_naming_the_package(monkeypatch):
    import ctypes.util

    from safecrl.evaluate import check_offscreen_rendering

    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    with pytest.raises(SystemExit, match="needs the OSMesa library, which is not installed: apt-get install libosmesa6"):
        check_offscreen_rendering()


def test_evaluate_refuses_what_the_run_does_not_have(run_dir):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "safecrl.evaluate", str(run_dir), *args], cwd=ROOT,
                              capture_output=True, text=True, timeout=120)

    bad_task = run("--task", "left")
    assert bad_task.returncode != 0 and "--task left: not a task of the run" in bad_task.stderr
    bad_end = run("--task-end", "5")
    assert bad_end.returncode != 0 and "task_end=5: the run has tasks 0 to 1" in bad_end.stderr
    bad_checkpoint = run("--checkpoint", "step_000000000300")
    assert bad_checkpoint.returncode != 0 and "not found; kept: step_000000001000" in bad_checkpoint.stderr


def test_a_loaded_packnet_policy_acts_on_a_finished_task_with_the_weights_that_task_kept(tmp_path):
    import torch
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf
    from torch.nn.utils import parameters_to_vector, vector_to_parameters

    from safecrl import checkpoint as checkpoints
    from conftest import CONF_DIR

    with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
        cfg = compose(config_name="config", overrides=TINY + [
            "continual_mechanism=packnet", "continual_mechanism.retrain_steps=5",
            "task_sequence.tasks=[nominal,back,front]"])
    Runner(cfg, tmp_path).run()
    (tmp_path / "run_config").mkdir()
    OmegaConf.save(cfg, tmp_path / "run_config" / "config.yaml")
    policy = safecrl.load_policy(tmp_path)
    packnet = checkpoints.load(policy.checkpoint)["learner"]["mechanisms"]["continual"]
    owner = torch.as_tensor(packnet["owner"])
    obs = np.random.default_rng(0).normal(size=(5, policy.actor.mean[0].in_features))
    # by hand: nominal's slot is 0, so every weight handed to a later visit reads as 0, and its
    # observations are normalised with the statistics of its visit's end
    nominal_actor = type(policy.actor)(obs.shape[1], policy.actor.act_dim, [16, 16], "tanh")
    nominal_actor.load_state_dict(policy.actor.state_dict())
    vector_to_parameters(parameters_to_vector(nominal_actor.parameters()) * (owner <= 0).float(),
                         nominal_actor.parameters())
    then = {k: np.asarray(v, dtype=np.float64) for k, v in packnet["normalizers"]["nominal"].items()}
    assert not np.allclose(then["mean"], policy.normalizer.mean)  # the run's normaliser moved on since
    with torch.no_grad():
        scaled = np.clip((obs - then["mean"]) / np.sqrt(then["var"] + 1e-8), -5, 5)
        normalized = torch.as_tensor(scaled, dtype=torch.float32)
        by_hand = np.clip(nominal_actor.mean(normalized).numpy(), policy.act_low, policy.act_high)
    np.testing.assert_array_equal(policy.act(obs, task="nominal"), by_hand)
    assert not np.array_equal(policy.act(obs, task="nominal"), policy.act(obs))
    np.testing.assert_array_equal(policy.act(obs, task="front"), policy.act(obs))  # the last visit: all of it
