"""CUP: the projection's loss by hand, the projection lowering the cost surrogate, the reward step."""

import numpy as np
import pytest
import torch

from safecrl.algos.hooks import UpdateStats
from safecrl.algos.ppo import PPO
from safecrl.envs.vector import TaskVectorEnv
from safecrl.safety.cup import CUP

from toy import Target


def trained_learner(cup):
    vec = TaskVectorEnv(lambda t: Target(0.5), num_envs=2, seed=0)
    vec.set_task("A")
    learner = PPO.from_config(2, 1, np.array([-1.0]), np.array([1.0]), mechanisms=[cup], steps_per_epoch=400,
                  update_iters=3, batch_size=100, hidden_sizes=[8, 8], seed=0)
    buf, _ = learner.collect(vec, 400)
    return learner, buf


def cost_surrogate(learner, batch):
    with torch.no_grad():
        ratio = torch.exp(learner.actor.log_prob(batch["obs"], batch["act"]) - batch["logp"])
        return float((ratio * batch["adv_c"]).mean())


def test_cup_improves_on_the_reward_alone_then_projects_the_cost_surrogate_down():
    cup = CUP(multiplier_init=1.0, multiplier_lr=0.0, target_kl=1.0)
    assert float(cup.surrogate_advantage(torch.tensor([2.0]), torch.tensor([5.0]))) == 2.0
    learner, buf = trained_learner(cup)
    # the projection's loss by hand, at the improved policy itself (no KL yet)
    batch_before = {}
    original = cup.after_update

    def spy(stats):
        batch = learner.last_batch
        batch_before["surrogate"] = cost_surrogate(learner, batch)
        with torch.no_grad():
            half = learner.actor.distribution(batch["obs"])
        mb = {"obs": batch["obs"], "act": batch["act"], "logp": batch["logp"], "adv_c": batch["adv_c"],
              "half_mean": half.mean, "half_log_std": learner.actor.log_std.detach().clone()}
        coef = (1 - learner.gamma * learner.gae_lambda) / (1 - learner.gamma)
        loss = cup.projection_loss_of(mb, 1.0, coef)
        assert float(loss.detach()) == pytest.approx(coef * batch_before["surrogate"], rel=1e-4, abs=1e-7)
        original(stats)

    cup.after_update = spy
    info = learner.update(buf)
    after = cost_surrogate(learner, learner.last_batch)
    assert after < batch_before["surrogate"]  # the projection moved the policy against the cost
    assert info["safety/projection_passes"] == 3 and np.isfinite(info["safety/projection_loss"])


def test_cup_projection_stops_at_its_kl_bound():
    cup = CUP(multiplier_init=50.0, multiplier_lr=0.0, multiplier_max=None, target_kl=1e-6)
    learner, buf = trained_learner(cup)
    info = learner.update(buf)
    assert info["safety/projection_passes"] == 1  # the first pass already leaves the KL bound


def test_the_projection_step_by_hand_equals_autograd_of_its_loss():
    cup = CUP(multiplier_init=0.7, multiplier_lr=0.0)
    learner, buf = trained_learner(cup)
    learner.update(buf)  # a trained batch, then a policy away from the half-step one
    batch = learner.last_batch
    with torch.no_grad():
        half = learner.actor.distribution(batch["obs"])
        mb = {"obs": batch["obs"][:100], "act": batch["act"][:100], "logp": batch["logp"][:100],
              "adv_c": batch["adv_c"][:100], "half_mean": half.mean[:100] + 0.1,
              "half_log_std": learner.actor.log_std.detach() - 0.2}
    params = list(learner.actor.parameters())
    loss = cup.projection_loss_of(mb, 0.7, 3.0)
    expected = torch.autograd.grad(loss, params)
    learner.nets.zero_grad()
    got = learner.nets.rule_gradients(mb["obs"], cup.projection_rule(mb, 0.7, 3.0))
    assert float(got[0]) == pytest.approx(float(loss), rel=1e-5)
    for p, g in zip(params, expected):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)
