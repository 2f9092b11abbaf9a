"""Safety mechanisms: they hold a cost limit that plain PPO breaks, and their multipliers
follow their update rules."""

import numpy as np
import pytest
import torch

from safecrl.algos.ppo import PPO
from safecrl.algos.trpo import TRPO
from safecrl.envs.vector import TaskVectorEnv
from safecrl.safety.cpo import CPO
from safecrl.safety.lagrangian import Lagrangian, LagrangeMultiplier
from safecrl.safety.none import NoSafety
from safecrl.safety.pid_lagrangian import PIDLagrangian, PIDMultiplier
from safecrl.safety.reward_shaping import RewardShaping

from toy import ConstrainedLine

LIMIT = 8.0  # per 10-step episode (toy.ConstrainedLine: a = 0.4 is the best safe policy)


def train(base, mechanism, epochs=30, steps=500, seed=0, **kwargs):
    vec = TaskVectorEnv(lambda task: ConstrainedLine(), num_envs=4, seed=seed)
    vec.set_task("line")
    space = vec.envs[0].action_space
    learner = base.from_config(2, 1, space.low, space.high, mechanisms=[mechanism], steps_per_epoch=steps,
                   update_iters=10, batch_size=64, hidden_sizes=[16, 16], log_std_init=-0.5, total_steps=epochs * steps,
                   seed=seed, **kwargs)
    returns, costs = [], []
    for epoch in range(epochs):
        buf, episodes = learner.collect(vec, steps)
        if epoch >= epochs - 5:  # judge the last 5 epochs (~250 episodes)
            returns += [rec.ret for _, rec in episodes]
            costs += [rec.cost for _, rec in episodes]
        learner.update(buf)
    return float(np.mean(returns)), float(np.mean(costs))


def test_plain_ppo_breaks_the_limit():
    ret, cost = train(PPO, NoSafety(cost_limit=LIMIT))
    assert cost > 2 * LIMIT and ret > 17


@pytest.mark.parametrize("name,base,mechanism", [
    ("ppo_lag", PPO, lambda: Lagrangian(cost_limit=LIMIT)),
    ("cppo_pid", PPO, lambda: PIDLagrangian(cost_limit=LIMIT)),
    ("reward_shaping", PPO, lambda: RewardShaping(beta=5.0, cost_limit=LIMIT)),
    ("reward_shaping_in_loss", PPO, lambda: RewardShaping(beta=5.0, location="loss", cost_limit=LIMIT)),
    ("cpo", TRPO, lambda: CPO(cost_limit=LIMIT)),
])
def test_safe_mechanisms_hold_the_limit_and_still_earn(name, base, mechanism):
    ret, cost = train(base, mechanism())
    assert cost <= LIMIT + 1.0, (name, cost)
    # not by giving up: a = -1 would earn 0 (a = 0 earns 10, the constrained optimum 14)
    assert ret > 3.0, (name, ret)


def test_lagrange_multiplier_rises_over_the_limit_and_falls_to_zero_under_it():
    lam = LagrangeMultiplier(cost_limit=25.0, init=0.001, lr=0.035)
    values = [lam.update(40.0) for _ in range(10)]
    assert all(b > a for a, b in zip(values, values[1:]))
    assert values[-1] == pytest.approx(0.001 + 10 * 0.035, rel=0.05)  # Adam: ~lr per step
    falling = [lam.update(5.0) for _ in range(30)]
    # Adam's momentum carries it up for a step or two, then it falls and stops at 0
    assert falling[8] < values[-1] and falling[-1] == 0.0 and min(falling) >= 0.0
    assert all(b <= a for a, b in zip(falling[3:], falling[4:]))


def torch_adam_multiplier(costs, limit, init, lr, upper):
    """The multiplier as written before ScalarAdam: autograd and torch.optim.Adam."""
    value = torch.nn.Parameter(torch.tensor(float(init)))
    opt = torch.optim.Adam([value], lr=lr)
    out = []
    for c in costs:
        opt.zero_grad()
        (-value * (c - limit)).backward()
        opt.step()
        with torch.no_grad():
            value.clamp_(min=0.0, max=upper)
        out.append(value.detach().clone())
    return out, opt


@pytest.mark.parametrize("upper", [None, 0.5])
def test_the_multiplier_steps_as_torch_adam_bit_for_bit_and_resumes_from_its_checkpoints(upper):
    rng = np.random.default_rng(3)
    costs = list(rng.uniform(0, 60, 300)) + [25.0] * 5 + list(rng.uniform(0, 20, 100))
    expected, opt = torch_adam_multiplier(costs, 25.0, 0.001, 0.035, upper)
    lam = LagrangeMultiplier(cost_limit=25.0, init=0.001, lr=0.035, upper_bound=upper)
    got = [lam.update(c) for c in costs]
    assert all(torch.equal(lam_t, torch.tensor(g)) for lam_t, g in zip(expected, got))
    assert 0.0 in got and max(got) > 0.3  # both the floor and the climb were exercised
    # a checkpoint written by torch's Adam (every run before ScalarAdam) resumes exactly
    resumed = LagrangeMultiplier(cost_limit=25.0, init=0.001, lr=0.035, upper_bound=upper)
    resumed.value.copy_(expected[199])
    resumed.optimizer.load_state_dict(torch_adam_multiplier(costs[:200], 25.0, 0.001, 0.035, upper)[1].state_dict())
    assert [resumed.update(c) for c in costs[200:]] == got[200:]
    # and its own state dict is torch's: keys, values, and loadable by torch.optim.Adam
    mine, theirs = lam.optimizer.state_dict(), opt.state_dict()
    assert mine["param_groups"] == theirs["param_groups"] and mine["state"].keys() == theirs["state"].keys()
    assert all(torch.equal(mine["state"][0][k], theirs["state"][0][k]) for k in theirs["state"][0])
    torch.optim.Adam([torch.nn.Parameter(torch.tensor(0.0))], lr=0.035).load_state_dict(mine)


def test_pid_multiplier_matches_a_hand_computation():
    pid = PIDMultiplier(cost_limit=10.0, kp=0.1, ki=0.01, kd=0.01, d_delay=2, p_ema=0.5, d_ema=0.5)
    costs = [30.0, 20.0, 0.0, 50.0]
    got = [pid.update(c) for c in costs]
    # by hand: e = 20, 10, -10, 40
    # I: 0.2, 0.3, 0.2, 0.6          P (EMA 0.5 of e): 10, 10, 0, 20
    # cost EMA: 15, 17.5, 8.75, 29.375; delay 2 keeps the EMA of 2 updates back (0 before any)
    # D: max(0, 15-0)=15, max(0, 17.5-0)=17.5, max(0, 8.75-15)=0, max(0, 29.375-17.5)=11.875
    expected = [0.1 * 10 + 0.2 + 0.01 * 15, 0.1 * 10 + 0.3 + 0.01 * 17.5,
                0.1 * 0 + 0.2 + 0.0, 0.1 * 20 + 0.6 + 0.01 * 11.875]
    assert got == pytest.approx(expected)
    under = PIDMultiplier(cost_limit=10.0)
    assert [under.update(0.0) for _ in range(5)] == [0.0] * 5  # clamped at 0


def test_multiplier_mixes_advantages_as_the_reference_does():
    mech = Lagrangian(cost_limit=1.0, multiplier_init=0.5)
    adv = mech.surrogate_advantage(torch.tensor([1.0, 2.0]), torch.tensor([2.0, -2.0]))
    assert adv.tolist() == pytest.approx([(1 - 1.0) / 1.5, (2 + 1.0) / 1.5])


def test_reward_shaping_subtracts_beta_cost():
    mech = RewardShaping(beta=5.0)
    shaped = mech.shape_rewards(torch.tensor([1.0, 1.0]), torch.tensor([0.0, 1.0]))
    assert shaped.tolist() == [1.0, -4.0]
    with pytest.raises(ValueError, match="safety_mechanism.location"):
        RewardShaping(location="elsewhere")


def test_cpo_constraint_is_per_step_and_waits_for_finished_episodes():
    from safecrl.algos.hooks import UpdateStats

    cpo = CPO(cost_limit=25.0)
    cpo.before_update(UpdateStats(0, 0, 0.0, 45.0, 1000.0, episodes_in_window=20))
    assert cpo.constraint == pytest.approx((45.0 - 25.0) / 1000.0)
    cpo.before_update(UpdateStats(0, 0, 0.0, 0.0, 0.0, episodes_in_window=0))
    assert cpo.constraint is None and cpo.trust_region_step(None) is None  # base takes a TRPO step


def test_episode_window_restarts_with_each_task():
    from safecrl.envs.task_sequence import TaskInfo

    vec = TaskVectorEnv(lambda task: ConstrainedLine(), num_envs=2, seed=0)
    vec.set_task("line")
    space = vec.envs[0].action_space
    learner = PPO.from_config(2, 1, space.low, space.high, steps_per_epoch=100, hidden_sizes=[8], seed=0)
    learner.collect(vec, 100)
    assert learner.update_stats().episodes_in_window == 10
    learner.on_task_start(TaskInfo("line", 1, 1, 100, 100))
    assert learner.update_stats().episodes_in_window == 0
