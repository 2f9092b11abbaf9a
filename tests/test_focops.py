"""FOCOPS: its actor loss against a hand computation, its multiplier, its base, its resume."""

import numpy as np
import pytest
import torch

from safecrl.algos.hooks import IncompatibleMechanism, Mechanism, UpdateStats
from safecrl.algos.ppo import PPO
from safecrl.algos.trpo import TRPO
from safecrl.envs.vector import TaskVectorEnv
from safecrl.safety.focops import FOCOPS

from toy import Target


def learner_with(mechanism, **kwargs):
    vec = TaskVectorEnv(lambda t: Target(0.5), num_envs=2, seed=0)
    vec.set_task("A")
    learner = PPO.from_config(2, 1, np.array([-1.0]), np.array([1.0]), mechanisms=[mechanism], steps_per_epoch=200,
                  update_iters=2, batch_size=50, hidden_sizes=[8, 8], seed=0, **kwargs)
    return learner, vec


def stats(cost):
    return UpdateStats(0, 0, 0.0, cost, 100.0, 10)


def test_the_focops_loss_is_kl_minus_ratio_times_advantage_over_lam_inside_the_kl_bound():
    focops = FOCOPS(lam=2.0, eta=0.05)
    learner, vec = learner_with(focops)
    buf, _ = learner.collect(vec, 200)
    learner.update(buf)  # fills learner.batch; then the policy moves away from the old one
    batch = learner.batch
    with torch.no_grad():
        learner.actor.log_std.add_(0.2)
    mb = {k: v[:50] for k, v in batch.items() if k != "log_std"}
    loss = focops.surrogate_loss(mb, None)
    with torch.no_grad():  # by hand, one state at a time (univariate Gaussians)
        expected = by_hand(learner, batch, mb)
    assert float(loss.detach()) == pytest.approx(expected / 50, rel=1e-4, abs=1e-6)
    assert 0 < focops.kept_fraction <= 1


def by_hand(learner, batch, mb):
    total = 0.0
    for n in range(50):
        m0, s0 = float(mb["act_mean"][n]), float(batch["log_std"].exp())
        m1 = float(learner.actor.mean(mb["obs"][n:n + 1]))
        s1 = float(learner.actor.log_std.exp())
        kl = np.log(s0 / s1) + (s1 ** 2 + (m1 - m0) ** 2) / (2 * s0 ** 2) - 0.5  # KL(new || old)
        logp = float(learner.actor.log_prob(mb["obs"][n:n + 1], mb["act"][n:n + 1]))
        ratio = np.exp(logp - float(mb["logp"][n]))
        if kl <= 0.05:
            total += kl - ratio * float(mb["adv"][n]) / 2.0
    return total


@pytest.mark.parametrize("with_extra", [False, True])
def test_the_step_by_hand_equals_autograd_of_the_focops_loss(with_extra):
    """The base steps on surrogate_gradient: it equals autograd of surrogate_loss (plus the
    critics' regression), on every parameter, with replayed rows (no KL term) or without."""
    focops = FOCOPS(lam=1.5, eta=0.02)
    learner, vec = learner_with(focops)
    buf, _ = learner.collect(vec, 200)
    learner.update(buf)
    batch = learner.batch
    with torch.no_grad():  # a state-dependent move: some states inside the KL bound, some outside
        last = [m for m in learner.actor.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.add_(torch.randn(last.weight.shape, generator=torch.Generator().manual_seed(1)))
    mb = {k: v[:50] for k, v in batch.items() if k != "log_std"}
    extra = {k: batch[k][50:80] for k in ("obs", "act", "logp", "adv", "ret_r", "ret_c")} if with_extra else None
    params = [p for net in (learner.actor, learner.reward_critic, learner.cost_critic) for p in net.parameters()]
    critics = mb if extra is None else {k: torch.cat([mb[k], extra[k]]) for k in ("obs", "ret_r", "ret_c")}
    loss_pi = focops.surrogate_loss(mb, extra)
    kept = focops.kept_fraction
    assert 0 < kept < 1  # the bound is exercised
    expected = torch.autograd.grad(loss_pi + sum(learner.critic_losses(critics)), params)
    obs = critics["obs"] if extra is not None else mb["obs"]
    rule = lambda mean, log_std: focops.surrogate_gradient(mb, extra, mean, log_std)  # noqa: E731
    losses = learner.nets.rule_gradients(obs, rule, torch.stack([critics["ret_r"], critics["ret_c"]]))
    assert focops.kept_fraction == kept
    assert float(losses[0]) == pytest.approx(float(loss_pi.detach()), rel=1e-5, abs=1e-7)
    for p, g in zip(params, expected):
        torch.testing.assert_close(p.grad, g, rtol=1e-4, atol=1e-6)


def test_the_multiplier_rises_above_the_limit_falls_below_it_and_stays_in_its_bounds():
    focops = FOCOPS(cost_limit=25.0, multiplier_init=0.5, multiplier_lr=0.1, multiplier_max=0.8)
    values = []
    for cost in (60.0, 60.0, 60.0, 60.0, 60.0):
        focops.before_update(stats(cost))
        values.append(float(focops.multiplier.value.detach()))
    assert values[0] > 0.5 and values[-1] == pytest.approx(0.8)  # clipped at nu_max
    for _ in range(20):
        focops.before_update(stats(0.0))
    assert float(focops.multiplier.value.detach()) == 0.0  # never negative
    adv = focops.surrogate_advantage(torch.tensor([1.0]), torch.tensor([1.0]))
    assert float(adv) == 1.0  # nu = 0: the reward advantage alone


def test_focops_trains_on_the_ppo_base_and_is_refused_by_the_trust_region_base():
    learner, vec = learner_with(FOCOPS())
    for _ in range(3):
        buf, _ = learner.collect(vec, 200)
        info = learner.update(buf)
    assert np.isfinite(info["loss_pi"]) and 0 < info["safety/kept_fraction"] <= 1
    with pytest.raises(IncompatibleMechanism, match="FOCOPS needs the surrogate_loss hook, which TRPO does not call"):
        TRPO.from_config(2, 1, np.array([-1.0]), np.array([1.0]), mechanisms=[FOCOPS()], hidden_sizes=[8, 8])


def test_a_closed_form_of_no_loss_or_of_a_parents_loss_is_refused_before_training():
    class Orphan(Mechanism):
        def surrogate_gradient(self, batch, extra, mean, log_std):
            raise AssertionError("never called")

    class OwnLoss(FOCOPS):  # FOCOPS's closed form would train on a loss this class replaced
        def surrogate_loss(self, batch, extra):
            return super().surrogate_loss(batch, extra) * 2

    class OwnClosedForm(FOCOPS):  # a closed form of the loss it inherits: allowed
        def surrogate_gradient(self, batch, extra, mean, log_std):
            return super().surrogate_gradient(batch, extra, mean, log_std)

    for mechanism, defined in ((Orphan(), "Orphan"), (OwnLoss(), "FOCOPS")):
        with pytest.raises(IncompatibleMechanism, match=rf"surrogate_gradient \({defined}\) is not the closed form"):
            learner_with(mechanism)
    learner_with(OwnClosedForm())


def test_the_closed_form_step_equals_the_autograd_step_with_an_extra_term_and_a_penalty():
    """PPO's _rule_step against _replaced_step: the same parameters after one step, with an
    autograd actor term and a closed-form penalty added, and replayed rows carrying targets."""
    after = {}
    for path in ("rule", "replaced"):
        focops = FOCOPS(lam=1.5, eta=0.02)
        learner, vec = learner_with(focops)
        buf, _ = learner.collect(vec, 200)
        learner.update(buf)
        batch = learner.batch
        mb = {k: v[:50] for k, v in batch.items() if k != "log_std"}
        extra = {k: batch[k][50:80] for k in ("obs", "act", "logp", "adv", "ret_r", "ret_c")}
        extra_loss = 0.3 * learner.actor.mean(mb["obs"]).pow(2).mean()
        theta = learner.nets.actor_params
        penalty = 0.7 * theta.detach().clone()  # a closed-form penalty's gradient (PPO reads it alone)
        if path == "rule":
            losses, ok = learner._rule_step(mb, extra, focops.surrogate_gradient, extra_loss, penalty)
        else:
            losses, ok = learner._replaced_step(mb, extra, focops.surrogate_loss(mb, extra), extra_loss, penalty)
        assert ok
        after[path] = (learner.nets.params.clone(), losses[:3])
    torch.testing.assert_close(after["rule"][1], after["replaced"][1], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(after["rule"][0], after["replaced"][0], rtol=1e-5, atol=1e-6)
