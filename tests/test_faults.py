"""Numerical faults stop the update before it touches the parameters; unstable simulations
end the episode instead of the run."""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import torch

import safecrl  # noqa: F401  (registers the envs)
from safecrl.algos.hooks import NumericalFault
from safecrl.envs.guard import SimulationGuard
from safecrl.envs.vector import TaskVectorEnv
from safecrl.runner import Runner

from conftest import TINY

ROOT = Path(__file__).resolve().parent.parent
NAN = ["continual_mechanism._target_=helpers.NaNLoss", "trusted_targets=[safecrl.*,helpers.*]"]


@pytest.mark.parametrize("algo", ["ppo", "trpo"])
def test_a_nan_loss_stops_the_update_with_the_parameters_untouched(compose_cfg, tmp_path, algo):
    cfg = compose_cfg(TINY + NAN + [f"algo={algo}", "task_sequence.tasks=[nominal]", "num_envs=2"])
    runner = Runner(cfg, tmp_path)
    learner, vec = runner.learner, runner.vec_env
    vec.set_task("nominal")
    learner.update(learner.collect(vec, 100)[0])  # epoch 0: a clean update
    before = learner.nets.params.clone()
    adam_before = learner.nets.exp_avg.clone()
    with pytest.raises(NumericalFault, match="non-finite (loss or gradient|actor gradient)"):
        learner.update(learner.collect(vec, 100)[0])
    assert torch.equal(learner.nets.params, before)
    assert torch.equal(learner.nets.exp_avg, adam_before)


def test_the_cli_writes_the_reason_and_exits_non_zero(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "safecrl", *TINY, *NAN, "+continual_mechanism.at_epoch=3",
                           "task_sequence.tasks=[nominal,back]", f"hydra.run.dir={out}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT / "tests")})
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("safecrl: stopped by a numerical fault: non-finite loss or gradient")
    fault = json.loads((out / "fault.json").read_text())
    assert "non-finite" in fault["reason"] and fault["last_checkpoint"].endswith("step_000000000200.pt")
    assert "Traceback" not in proc.stderr


def test_skip_mode_drops_the_faulty_steps_counts_them_and_goes_on(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + NAN + ["task_sequence.tasks=[nominal]", "fault.on_nan=skip"])
    Runner(cfg, tmp_path).run()
    updates = pd.read_csv(tmp_path / "updates.csv")
    assert updates["skipped"].tolist() == [0, 2]  # epoch 1: both passes (one minibatch each) dropped
    assert np.isfinite(updates["loss_pi"]).all()


def test_a_nan_advantage_is_caught_before_the_optimiser(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + ["algo=ppo_lag", "task_sequence.tasks=[nominal]", "num_envs=2"])
    runner = Runner(cfg, tmp_path)
    learner, vec = runner.learner, runner.vec_env
    vec.set_task("nominal")
    with torch.no_grad():
        learner.mechanisms[0].multiplier.value.fill_(float("nan"))  # a broken multiplier
    before = learner.nets.params.clone()
    with pytest.raises(NumericalFault, match="non-finite advantages"):
        learner.update(learner.collect(vec, 100)[0])
    assert torch.equal(learner.nets.params, before)


def test_an_unstable_simulation_ends_the_episode_as_truncated_and_is_counted():
    env = SimulationGuard(gym.make("safecrl/DamagedHalfCheetahVelocity-v0", max_episode_steps=100))
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(6))
    env.unwrapped.data.qacc_warmstart[:] = 0
    env.unwrapped.data.qvel[:] = 1e20  # diverges at the next step
    obs, reward, terminated, truncated, info = env.step(np.zeros(6))
    assert truncated and info["unstable"] and np.isfinite(obs).all() and np.isfinite(reward)

    vec = TaskVectorEnv(lambda t: SimulationGuard(gym.make("safecrl/DamagedHalfCheetahVelocity-v0",
                                                           max_episode_steps=100)), 2, seed=0)
    vec.set_task("nominal")
    vec.envs[1].unwrapped.data.qvel[:] = 1e20
    *_, finished = vec.step(np.zeros((2, 6)))
    assert [r.env_index for r in finished] == [1] and vec.unstable_episodes == 1
    assert np.isfinite(vec.obs).all()
