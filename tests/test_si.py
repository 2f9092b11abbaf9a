"""Synaptic Intelligence (safecrl/continual/si.py), its hook and its preset: the path integral
and the importances equal a hand computation from the steps the base reports; the bases report
each actor step's loss gradient and change; algo=ppo_si runs HalfCheetah's short sequence with a
live penalty after the first task (its exact resume: tests/test_resume.py)."""

import numpy as np
import pandas as pd
import pytest
import torch

from safecrl.algos.hooks import Mechanism
from safecrl.algos.ppo import PPO
from safecrl.algos.trpo import TRPO
from safecrl.continual.ewc import flat_params
from safecrl.continual.si import SI
from safecrl.envs.task_sequence import TaskInfo
from safecrl.runner import Runner

from conftest import TINY

OBS, ACT = 5, 2


class StepRecorder(Mechanism):
    def __init__(self):
        self.steps = []

    def after_actor_step(self, gradient, change):
        self.steps.append((gradient.clone(), change.clone()))


def batch(learner, n=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    obs, act = torch.randn(n, OBS, generator=g), torch.randn(n, ACT, generator=g)
    with torch.no_grad():
        logp = learner.actor.log_prob(obs, act)
        mean = learner.actor.mean(obs)
    return {"obs": obs, "act": act, "logp": logp, "adv": torch.randn(n, generator=g),
            "adv_c": torch.randn(n, generator=g), "ret_r": torch.randn(n, generator=g),
            "ret_c": torch.randn(n, generator=g), "act_mean": mean,
            "log_std": learner.actor.log_std.detach().expand(n, ACT).clone(), "cost": torch.zeros(n)}


@pytest.mark.parametrize("compile", [True, False])
def test_ppo_reports_every_minibatch_steps_gradient_and_change(compile):
    recorder = StepRecorder()
    learner = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=1, mechanisms=[recorder], hidden_sizes=[8],
                  update_iters=2, batch_size=16, target_kl=1e9, compile=compile)
    start = learner.nets.actor_params.clone()
    learner._optimize(batch(learner))
    assert len(recorder.steps) == 2 * 4  # two passes of four minibatches
    changes = torch.stack([c for _, c in recorder.steps])
    torch.testing.assert_close(changes.sum(0), learner.nets.actor_params - start, rtol=0, atol=1e-6)
    assert all(float(g.norm()) > 0 for g, _ in recorder.steps)
    # the gradient is the loss's before clipping: with a tiny clip norm the step shrinks, it does not
    tight = StepRecorder()
    clipped = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=1, mechanisms=[tight], hidden_sizes=[8],
                  update_iters=2, batch_size=16, target_kl=1e9, max_grad_norm=1e-3, compile=compile)
    clipped._optimize(batch(clipped))
    torch.testing.assert_close(tight.steps[0][0], recorder.steps[0][0])  # same start, same minibatch
    assert float(tight.steps[0][1].norm()) < float(recorder.steps[0][1].norm())


def test_trpo_reports_its_epochs_step_and_the_surrogates_gradient():
    recorder = StepRecorder()
    learner = TRPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=1, mechanisms=[recorder], hidden_sizes=[8],
                   update_iters=1, batch_size=32)
    data = batch(learner)
    start = learner.nets.actor_params.clone()
    objective, _ = learner._surrogates(data)
    expected = -torch.cat([g.reshape(-1) for g in torch.autograd.grad(objective, list(learner.actor.parameters()))])
    learner._optimize(data)
    [(gradient, change)] = recorder.steps
    torch.testing.assert_close(gradient, expected)
    torch.testing.assert_close(change, learner.nets.actor_params - start, rtol=0, atol=0)


def test_the_path_integral_and_the_importance_are_the_hand_computation():
    si = SI(lam=2.0, xi=0.5)
    learner = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=1, mechanisms=[si], hidden_sizes=[4])
    task = TaskInfo(name="nominal", index=0, visit=0, steps=100, start_step=0)
    si.on_task_start(task)
    theta0 = flat_params(learner.actor).detach().clone()
    g1, d1 = torch.randn(theta0.numel()), 0.01 * torch.randn(theta0.numel())
    g2, d2 = torch.randn(theta0.numel()), 0.01 * torch.randn(theta0.numel())
    for g, d in ((g1, d1), (g2, d2)):  # the steps as the base reports them, the actor moved by them
        with torch.no_grad():
            learner.nets.actor_params.add_(d)
        si.after_actor_step(g, d)
    omega = -(g1 * d1 + g2 * d2)
    torch.testing.assert_close(si.omega, omega)
    si.on_task_end(task)
    expected = (omega / ((d1 + d2) ** 2 + 0.5)).clamp_min(0)
    torch.testing.assert_close(si.importance, expected)
    assert (si.importance >= 0).all() and (si.importance > 0).any()
    torch.testing.assert_close(si.center, theta0 + d1 + d2)  # anchored at the visit's end
    # the penalty's gradient: lam * Omega * (theta - theta*)
    theta = si.center + 0.1
    value, gradient = si.actor_penalty(theta)
    torch.testing.assert_close(gradient, 2.0 * expected * 0.1)
    torch.testing.assert_close(value, 0.5 * 2.0 * (expected * 0.01).sum())
    # a second visit's importances add to the first's
    si.on_task_start(TaskInfo(name="back", index=1, visit=0, steps=100, start_step=100))
    assert float(si.omega.abs().sum()) == 0.0
    with torch.no_grad():
        learner.nets.actor_params.add_(d1)
    si.after_actor_step(g1, d1)
    si.on_task_end(TaskInfo(name="back", index=1, visit=0, steps=100, start_step=100))
    torch.testing.assert_close(si.importance, expected + (-(g1 * d1) / (d1 ** 2 + 0.5)).clamp_min(0))


def test_a_non_positive_xi_is_refused():
    with pytest.raises(ValueError, match="continual_mechanism.xi=0"):
        SI(xi=0)


def test_ppo_si_runs_halfcheetahs_short_sequence_with_a_live_penalty_after_the_first_task(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + ["algo=ppo_si", "task_sequence.tasks=[nominal,back,nominal]", "seed=0"])
    assert cfg.continual_mechanism._target_ == "safecrl.continual.si.SI"
    Runner(cfg, tmp_path).run()
    updates = pd.read_csv(tmp_path / "updates.csv")
    assert updates["continual/visits"].tolist() == [0, 0, 1, 1, 2, 2]
    assert (updates["continual/path_integral"] != 0).all()  # every epoch's steps add to it
    assert (updates["continual/penalty_grad_norm"].iloc[:2] == 0).all()
    assert (updates["continual/penalty_grad_norm"].iloc[2:] > 0).all()  # live after the first task


def test_a_mechanisms_own_actor_steps_are_reported_too():
    """CUP's projection and PackNet's retraining step the actor through the base
    (closed_form_actor_step, gradient_step): SI's path integral must see those steps as well."""
    recorder = StepRecorder()
    learner = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=1, mechanisms=[recorder], hidden_sizes=[8])
    obs = torch.randn(32, OBS, generator=torch.Generator().manual_seed(0))
    start = learner.nets.actor_params.clone()

    def rule(mean, log_std):  # the loss mean(|mu|^2) in closed form of the actor's outputs
        return (mean.pow(2).sum(-1).mean(), 2 * mean / len(mean), torch.zeros_like(log_std))

    learner.closed_form_actor_step(obs, rule)
    middle = learner.nets.actor_params.clone()
    learner.gradient_step(learner.actor.mean(obs).pow(2).mean(), networks=slice(0, 1))
    learner.gradient_step(learner.reward_critic(obs).pow(2).mean(), networks=slice(1, 2))  # no actor step
    assert len(recorder.steps) == 2
    torch.testing.assert_close(recorder.steps[0][1], middle - start, rtol=0, atol=0)
    torch.testing.assert_close(recorder.steps[1][1], learner.nets.actor_params - middle, rtol=0, atol=0)
    assert all(float(g.norm()) > 0 for g, _ in recorder.steps)
