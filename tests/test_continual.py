"""Continual mechanisms: EWC's penalty and Fisher, its variants, L2, MAS, PackNet and the replay reservoir."""

import functools
import numpy as np
import pytest
import torch

from safecrl.algos.ppo import PPO
from safecrl.continual.cf_ewc import CostFisherEWC
from safecrl.continual.ewc import EWC, flat_params, log_std_mask, per_sample_fisher
from safecrl.continual.l2 import L2
from safecrl.continual.mas import MAS, output_sensitivity
from safecrl.continual.none import NoContinual
from safecrl.continual.online_ewc import OnlineEWC
from safecrl.continual.packnet import PackNet
from safecrl.continual.replay import ExperienceReplay, ReservoirBuffer
from safecrl.envs.task_sequence import TaskInfo
from safecrl.envs.vector import TaskVectorEnv

from toy import Target


class FakeLearner:
    """Just what the EWC mechanisms read: the actor (in a learner's flat buffer) and the last
    epoch's samples."""

    def __init__(self, n=64, costs=None, seed=0):
        torch.manual_seed(seed)
        learner = PPO.from_config(3, 2, -np.ones(2), np.ones(2), hidden_sizes=[8, 8], seed=seed)
        self.nets, self.actor = learner.nets, learner.actor
        self.last_batch = {"obs": torch.randn(n, 3), "act": torch.randn(n, 2),
                           "cost": torch.zeros(n) if costs is None else costs}


def task(i, name="a"):
    return TaskInfo(name, i, 0, 100, 100 * i)


def looped_fisher(actor, obs, act, weights):
    """The Fisher by one autograd call per sample (the slow, obvious way)."""
    total = None
    for o, a, w in zip(obs, act, weights):
        actor.zero_grad()
        actor.log_prob(o[None], a[None]).sum().backward()
        sq = torch.cat([p.grad.reshape(-1) for p in actor.parameters()]).pow(2) * w
        total = sq if total is None else total + sq
    return total / len(obs)


def test_vectorised_fisher_equals_a_plain_loop():
    learner = FakeLearner(n=40)
    b = learner.last_batch
    weights = torch.rand(40)
    fast = per_sample_fisher(learner.actor, b["obs"], b["act"], weights, chunk=16)
    torch.testing.assert_close(fast, looped_fisher(learner.actor, b["obs"], b["act"], weights))


def test_cf_ewc_fisher_is_ewc_at_zero_cost_and_shrinks_by_one_over_one_plus_cost():
    ewc, cf = EWC(lam=1.0), CostFisherEWC(lam=1.0)
    zero = FakeLearner(costs=torch.zeros(64))
    ewc.bind(zero)
    cf.bind(zero)
    ewc.on_task_end(task(0))
    cf.on_task_end(task(0))
    torch.testing.assert_close(ewc.memory[0][2], cf.memory[0][2])

    costs = torch.tensor([0.0, 1.0, 3.0, 9.0]).repeat(16)
    costly = FakeLearner(costs=costs)
    cf2 = CostFisherEWC(lam=1.0)
    cf2.bind(costly)
    cf2.on_task_end(task(0))
    b = costly.last_batch
    expected = looped_fisher(costly.actor, b["obs"], b["act"], 1.0 / (1.0 + costs))
    torch.testing.assert_close(cf2.memory[0][2], expected)
    # a fixed scale: a 9-degree tilt weighs the same whatever else the batch holds
    scaled = CostFisherEWC(lam=1.0, cost_scale=90.0)
    assert torch.allclose(scaled.sample_weights(costs), 1.0 / (1.0 + costs / 90.0))
    assert torch.allclose(scaled.sample_weights(torch.tensor([9.0, 0.0]))[0],
                          scaled.sample_weights(torch.tensor([9.0, 90.0]))[0])


def test_penalty_gradient_is_nonzero_and_points_back_to_the_anchor():
    learner = FakeLearner()
    ewc = EWC(lam=5.0)
    ewc.bind(learner)
    ewc.on_task_end(task(0))
    anchor, fisher = ewc.memory[0][1], ewc.memory[0][2]
    assert not anchor.requires_grad and not fisher.requires_grad  # detached copies
    with torch.no_grad():
        for p in learner.actor.parameters():
            p.add_(0.1 * torch.randn_like(p))
    assert not torch.equal(anchor, flat_params(learner.actor))  # the anchor did not move along
    value, grad = ewc.actor_penalty(flat_params(learner.actor).detach())
    displacement = flat_params(learner.actor).detach() - anchor
    assert grad.norm() > 0
    torch.testing.assert_close(grad, 5.0 * fisher * displacement)  # descent moves back to theta*
    assert grad @ displacement > 0


def test_log_std_fisher_is_two_whatever_the_data_and_can_be_left_out_of_the_penalty():
    """The log-std's Fisher is E[(z^2 - 1)^2] = 2 for actions drawn from the policy, so on it EWC
    is a data-blind L2 pull; penalize_log_std=False removes exactly those entries."""
    learner = FakeLearner(n=20000)
    with torch.no_grad():  # actions drawn from the policy itself, as at a task's end
        learner.last_batch["act"] = learner.actor.distribution(learner.last_batch["obs"]).sample()
    full, without = EWC(lam=1.0), EWC(lam=1.0, penalize_log_std=False)
    for mechanism in (full, without):
        mechanism.bind(learner)
        mechanism.on_task_end(task(0))
    is_log_std = log_std_mask(learner.actor) == 0
    fisher_full, fisher_without = full.memory[0][2], without.memory[0][2]
    assert int(is_log_std.sum()) == 2
    assert fisher_full[is_log_std].tolist() == pytest.approx([2.0, 2.0], rel=0.05)
    assert fisher_without[is_log_std].abs().sum() == 0
    torch.testing.assert_close(fisher_without[~is_log_std], fisher_full[~is_log_std])
    with torch.no_grad():
        learner.actor.log_std.add_(0.5)  # only the width moved: no pull back without the log-std
    theta = flat_params(learner.actor).detach()
    assert full.actor_penalty(theta)[1][is_log_std].tolist() == pytest.approx([1.0, 1.0], rel=0.05)
    pull = without.actor_penalty(theta)[1]
    assert pull[is_log_std].abs().sum() == 0 and pull.abs().max() < 1e-9  # the rest sits at its anchor


def test_closed_form_penalty_equals_the_sum_over_visits():
    learner = FakeLearner()
    ewc = EWC(lam=3.0)
    ewc.bind(learner)
    for i in range(3):  # three visits with different anchors and samples
        with torch.no_grad():
            for p in learner.actor.parameters():
                p.add_(0.2 * torch.randn_like(p))
        learner.last_batch = FakeLearner(seed=i + 1).last_batch
        ewc.on_task_end(task(i))
    with torch.no_grad():
        for p in learner.actor.parameters():
            p.add_(0.3 * torch.randn_like(p))
    theta = flat_params(learner.actor)
    naive = sum(0.5 * 3.0 * (f * (theta - a).pow(2)).sum() for _, a, f in ewc.memory)
    g_naive = torch.autograd.grad(naive, list(learner.actor.parameters()))
    value, g_fast = ewc.actor_penalty(theta.detach())
    torch.testing.assert_close(torch.cat([g.reshape(-1) for g in g_naive]), g_fast, rtol=1e-4, atol=1e-6)
    # the value differs from the visit-by-visit sum by a constant only: compare at two points
    value2, _ = ewc.actor_penalty(theta.detach() + 0.01)
    naive2 = sum(0.5 * 3.0 * (f * (theta.detach() + 0.01 - a).pow(2)).sum() for _, a, f in ewc.memory)
    assert float(value2 - value) == pytest.approx(float(naive2 - naive.detach()), rel=1e-4)
    assert ewc.penalty() == pytest.approx(float(naive.detach()), rel=1e-5)
    assert len(ewc.memory) == 3


def test_online_ewc_keeps_one_decayed_running_fisher():
    learner = FakeLearner()
    online = OnlineEWC(lam=1.0, gamma=0.5)
    ewc = EWC(lam=1.0)
    online.bind(learner)
    ewc.bind(learner)
    for i in range(2):
        learner.last_batch = FakeLearner(seed=i + 5).last_batch
        online.on_task_end(task(i))
        ewc.on_task_end(task(i))
    f1, f2 = ewc.memory[0][2], ewc.memory[1][2]
    assert len(online.memory) == 1
    torch.testing.assert_close(online.importance, 0.5 * f1 + f2)
    torch.testing.assert_close(online.center, ewc.memory[1][1])


def fit(learner, vec, epochs):
    for _ in range(epochs):
        buf, _ = learner.collect(vec, 500)
        learner.update(buf)


@torch.no_grad()
def policy_mean(learner):
    obs = torch.zeros(64, 2) + torch.linspace(-1, 1, 64)[:, None]
    return learner.actor.mean(torch.from_numpy(learner.normalize(obs.numpy()))).mean().item()


def drift_after_a_second_task(mechanism):
    """How far the policy's mean on task A moves while it learns task B (A: +0.7, B: -0.7)."""
    vec = TaskVectorEnv(lambda t: Target(0.7 if t == "A" else -0.7), num_envs=4, seed=0)
    learner = PPO.from_config(2, 1, np.array([-1.0]), np.array([1.0]), mechanisms=[mechanism],
                  steps_per_epoch=500, update_iters=10, batch_size=64, hidden_sizes=[16, 16],
                  log_std_init=-0.5, total_steps=20_000, seed=0)
    vec.set_task("A")
    fit(learner, vec, 15)
    mean_a = policy_mean(learner)
    assert mean_a > 0.4  # task A was learned
    learner.on_task_end(task(0, "A"))
    vec.set_task("B")
    fit(learner, vec, 15)
    return abs(policy_mean(learner) - mean_a)


@functools.cache
def fine_tuning_drift():  # the same run for every regulariser: computed once per process
    return drift_after_a_second_task(NoContinual())


@pytest.mark.parametrize("name,mechanism", [("ewc", EWC(lam=50.0)), ("l2", L2(lam=20.0)), ("mas", MAS(lam=20.0))])
def test_a_regulariser_keeps_the_first_tasks_policy_closer_than_fine_tuning(name, mechanism):
    none = fine_tuning_drift()
    assert none > 0.8  # fine-tuning forgets: the mean moves most of the way to -0.7
    drift = drift_after_a_second_task(mechanism)
    assert drift < 0.5 * none, (name, drift, none)


def looped_sensitivity(actor, obs):
    """MAS's importance by one autograd call per state (the slow, obvious way)."""
    total = None
    for o in obs:
        actor.zero_grad()
        (actor.mean(o[None]).pow(2).sum() + actor.log_std.pow(2).sum()).backward()
        g = torch.cat([p.grad.reshape(-1) for p in actor.parameters()]).abs()
        total = g if total is None else total + g
    return total / len(obs)


def test_mas_importance_equals_a_plain_loop_and_is_two_log_std_on_the_log_std():
    learner = FakeLearner(n=40)
    with torch.no_grad():
        learner.actor.log_std.copy_(torch.tensor([-0.5, 0.25]))
    obs = learner.last_batch["obs"]
    fast = output_sensitivity(learner.actor, obs, chunk=16)
    torch.testing.assert_close(fast, looped_sensitivity(learner.actor, obs))
    torch.testing.assert_close(fast[:2], torch.tensor([1.0, 0.5]))  # |d log_std^2 / d log_std| = 2|log_std|
    mas = MAS(lam=1.0)
    mas.bind(learner)
    mas.on_task_end(task(0))
    mas.on_task_end(task(1))  # importances add up; the anchor is the latest
    torch.testing.assert_close(mas.importance, 2 * fast)


def test_l2_is_a_unit_importance_per_parameter_summed_over_visits_and_needs_no_samples():
    learner = FakeLearner()
    learner.last_batch = None  # no samples at all: L2 must not ask for any
    l2 = L2(lam=0.3)
    l2.bind(learner)
    theta = flat_params(learner.actor).detach().clone()
    l2.on_task_end(task(0))
    with torch.no_grad():
        for p in learner.actor.parameters():
            p.add_(0.1)
    anchor = flat_params(learner.actor).detach().clone()
    l2.on_task_end(task(1))
    torch.testing.assert_close(l2.importance, torch.full_like(theta, 2.0))
    torch.testing.assert_close(l2.center, anchor)
    moved = anchor + 0.05
    value, gradient = l2.actor_penalty(moved)  # (lam / 2) * 2 * |theta - latest anchor|^2
    assert float(value) == pytest.approx(0.5 * 0.3 * 2 * 0.05 ** 2 * len(theta), rel=1e-4)
    torch.testing.assert_close(gradient, torch.full_like(theta, 0.3 * 2 * 0.05))
    assert torch.equal(l2.actor_penalty_gradient(moved), gradient)  # PPO's steps read it alone


def test_reservoir_keeps_a_uniform_sample_of_the_stream():
    stream, capacity, trials = 10_000, 500, 200
    counts = np.zeros(stream)
    for seed in range(trials):
        buf = ReservoirBuffer(capacity, obs_dim=1, act_dim=1, seed=seed)
        for chunk in np.array_split(np.arange(stream), 17):  # uneven batches, fill then replace
            buf.add(obs=chunk[:, None].astype(np.float32), act=np.zeros((len(chunk), 1), np.float32),
                    logp=np.zeros(len(chunk), np.float32), adv=np.zeros(len(chunk), np.float32))
        assert buf.size == capacity and buf.seen == stream
        counts[buf.data["obs"][:, 0].astype(int)] += 1
    per_decile = counts.reshape(10, -1).sum(1)
    expected = trials * capacity / 10  # 10,000 per tenth of the stream
    assert np.all(np.abs(per_decile - expected) < 0.04 * expected), per_decile


def toy_learner(mechanism, steps_per_epoch, update_iters):
    """A small PPO with one mechanism on the 1-D Target task, and its two envs."""
    vec = TaskVectorEnv(lambda t: Target(0.5), num_envs=2, seed=0)
    vec.set_task("A")
    learner = PPO.from_config(2, 1, np.array([-1.0]), np.array([1.0]), mechanisms=[mechanism],
                  steps_per_epoch=steps_per_epoch, update_iters=update_iters, batch_size=50,
                  hidden_sizes=[8, 8], seed=0)
    return learner, vec


def test_replay_memory_per_transition_and_the_50_50_mix():
    mech = ExperienceReplay(capacity=1000, replay_fraction=0.5)
    learner, vec = toy_learner(mech, steps_per_epoch=200, update_iters=2)
    assert mech.buffer.bytes_per_transition == 4 * (2 + 1 + 2)  # float32 obs, action, logp, adv
    assert sum(a.nbytes for a in mech.buffer.data.values()) == 1000 * 4 * 5
    buf, _ = learner.collect(vec, 200)
    first = learner.update(buf)
    assert first["continual/replay_fraction"] == 0.0  # nothing stored before the first update
    assert first["continual/buffer_size"] == 200
    buf, _ = learner.collect(vec, 200)
    second = learner.update(buf)
    assert second["continual/replay_fraction"] == pytest.approx(0.5)
    assert second["continual/buffer_size"] == 400


def test_fresh_fisher_rollout_learns_nothing_and_counts_no_steps():
    ewc = EWC(lam=1.0, fisher_samples=120)
    learner, vec = toy_learner(ewc, steps_per_epoch=100, update_iters=1)
    buf, _ = learner.collect(vec, 100)
    learner.update(buf)
    before = (learner.global_step, learner.normalizer.count, len(learner.recent_episodes))
    ewc.on_task_end(task(0))
    assert (learner.global_step, learner.normalizer.count, len(learner.recent_episodes)) == before
    assert ewc.memory and ewc.memory[0][2].shape == flat_params(learner.actor).shape
    assert ewc.memory[0][2].sum() > 0


def test_clear_policy_cloning_is_the_behaviour_kl_and_value_cloning_replays_the_stored_values():
    mech = ExperienceReplay(capacity=1000, replay_fraction=0.5, policy_cloning=0.5, value_cloning=True)
    learner, vec = toy_learner(mech, steps_per_epoch=200, update_iters=1)
    assert mech.buffer.bytes_per_transition == 4 * (2 + 1 + 2 + 2 + 2 * 1)  # + targets, mean, log-std
    buf, _ = learner.collect(vec, 200)
    learner.update(buf)
    stored = mech.buffer.data
    torch.testing.assert_close(torch.from_numpy(stored["ret_r"][:200]), learner.last_batch["value_r"])
    torch.testing.assert_close(torch.from_numpy(stored["act_mean"][:200]), learner.last_batch["act_mean"])
    with torch.no_grad():  # the current policy moves away from the stored behaviour
        learner.actor.log_std.add_(0.3)
    drawn = mech.surrogate_samples({"obs": torch.zeros(50, 2)})
    assert "act_mean" not in drawn and {"ret_r", "ret_c"} <= set(drawn)  # value cloning: critics' targets
    loss = mech.actor_loss({})
    b = mech._behaviour
    behaviour = torch.distributions.Normal(b["act_mean"], b["log_std"].exp())
    current = learner.actor.distribution(b["obs"])
    expected = torch.distributions.kl_divergence(behaviour, current).sum(-1).mean()
    torch.testing.assert_close(loss, 0.5 * expected)
    loss.backward()  # it pulls the log-std back toward the behaviour's
    assert float(learner.actor.log_std.grad) > 0


def test_clear_refuses_two_kinds_of_replayed_critic_targets():
    with pytest.raises(ValueError, match="continual_mechanism.value_cloning=true"):
        ExperienceReplay(critic_targets=True, value_cloning=True)


def packnet_learner(base, mechanism, compile=False, safety=None):
    from safecrl.algos.trpo import TRPO
    kwargs = {} if base == "trpo" else {"update_iters": 10, "batch_size": 64, "compile": compile}
    cls = TRPO if base == "trpo" else PPO
    mechanisms = [mechanism] if safety is None else [safety, mechanism]
    return cls.from_config(2, 1, np.array([-1.0]), np.array([1.0]), mechanisms=mechanisms, steps_per_epoch=500,
               hidden_sizes=[16, 16], log_std_init=-0.5, total_steps=20_000, seed=0, **kwargs)


def three_visits(name):
    index = {"A": 0, "B": 1}[name]
    return TaskInfo(name, index, 0, 7500, 7500 * index, sequence_length=3)


def safety_mechanism(name):
    """A safety mechanism that takes the actor's step another way (None: plain PPO or TRPO)."""
    from safecrl.safety.cup import CUP
    from safecrl.safety.focops import FOCOPS
    from safecrl.safety.reward_shaping import RewardShaping
    return {"none": None, "focops": FOCOPS(cost_limit=1.0),  # its own surrogate, in closed form
            "cup": CUP(cost_limit=1.0),  # a second, actor-only phase (closed_form_actor_step)
            "loss_shaping": RewardShaping(beta=1.0, location="loss")}[name]  # an autograd actor term


class Shifted(Target):
    """Target with every observation 3 higher: a task for which the normaliser has to move."""

    def reset(self, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        return obs + 3.0, info

    def step(self, action):
        obs, *rest = super().step(action)
        return (obs + 3.0, *rest)


@pytest.mark.parametrize("base,compile,safety", [
    ("ppo", False, "none"), ("ppo", "auto", "none"), ("trpo", False, "none"),
    ("ppo", "auto", "focops"), ("ppo", "auto", "cup"), ("ppo", "auto", "loss_shaping")])
def test_packnet_freezes_a_finished_tasks_share_exactly_and_acts_on_it_as_at_its_end(base, compile, safety):
    packnet = PackNet(retrain_steps=50)
    learner = packnet_learner(base, packnet, compile, safety_mechanism(safety))
    vec = TaskVectorEnv(lambda t: Target(0.7) if t == "A" else Shifted(-0.7), num_envs=4, seed=0)
    raw_a = np.linspace(-1, 1, 64)[:, None].repeat(2, axis=1)  # task A's observations
    vec.set_task("A")
    learner.on_task_start(three_visits("A"))
    fit(learner, vec, 14)
    weights = packnet.owner >= 0
    assert int((packnet.owner == 0).sum()) == int(weights.sum())  # nothing pruned before the last update
    fit(learner, vec, 1)  # the visit's last update prunes (before its final evaluation would run)
    learner.on_task_end(three_visits("A"))
    # two visits to come: in each weight matrix, the first keeps a third, the rest go to the second
    for start, end in packnet.matrices:
        n = end - start
        assert int((packnet.owner[start:end] == 0).sum()) == n - int(n * 2 / 3)
    assert len(packnet.matrices) == 3 and int(weights.sum()) == sum(e - s for s, e in packnet.matrices)
    assert float(learner.nets.actor_params[packnet.owner == 1].abs().max()) == 0.0  # pruned to 0
    frozen = learner.nets.actor_params.clone()
    acting_on_a = learner.act(raw_a, deterministic=True, task="A")
    assert acting_on_a.mean() > 0.4  # task A was learned, and survives its prune and retrain
    vec.set_task("B")
    learner.on_task_start(three_visits("B"))
    fit(learner, vec, 15)
    theta = learner.nets.actor_params
    kept = packnet.owner != 1  # slot 0's weights, biases and the log-std
    assert torch.equal(theta[kept], frozen[kept])  # not one bit moved
    assert not torch.equal(theta[~kept], frozen[~kept])
    # B is being learned (toward -0.7) with the freed weights, on inputs that moved the normaliser
    assert learner.act(raw_a + 3.0, deterministic=True).mean() < acting_on_a.mean() - 0.25
    # with task identity, A acts exactly as at its end: its weights and its normaliser's state
    np.testing.assert_array_equal(learner.act(raw_a, deterministic=True, task="A"), acting_on_a)
    assert not np.array_equal(learner.act(raw_a, deterministic=True), acting_on_a)
    assert abs(learner.normalizer.mean.mean() - packnet.normalizers["A"]["mean"].mean()) > 1.0


def test_packnet_retraining_brings_the_pruned_policy_back_toward_the_unpruned_one():
    kl = {}
    for steps in (0, 200):
        packnet = PackNet(retrain_steps=steps)
        learner = packnet_learner("ppo", packnet)
        vec = TaskVectorEnv(lambda t: Target(0.7), num_envs=4, seed=0)
        vec.set_task("A")
        learner.on_task_start(TaskInfo("A", 0, 0, 5000, 0, sequence_length=3))
        fit(learner, vec, 10)
        kl[steps] = packnet.last_retrain_kl
    assert kl[0] > 0 and kl[200] < 0.5 * kl[0], kl


def test_packnet_leaves_the_last_visit_unpruned_and_keys_views_by_the_latest_visit():
    packnet = PackNet(retrain_steps=0)
    learner = packnet_learner("ppo", packnet)
    learner.last_batch = {"obs": torch.randn(100, 2)}
    sequence = [TaskInfo(name, i, 0, 100, 100 * i, 3) for i, name in enumerate(["A", "B", "A"])]
    for entry in sequence:
        packnet.on_task_start(entry)
        assert packnet.task_view(entry.name) is None  # the task training now: the whole actor
        packnet.on_task_end(entry)
    assert packnet.views == {"A": 2, "B": 1}
    assert packnet.task_view("A").keep.min() == 1.0  # A's latest visit is the last: every weight
    assert 0.0 < float(packnet.task_view("B").keep.mean()) < 1.0
    assert packnet.task_view("C") is None  # never seen
    with pytest.raises(ValueError, match="sequence_length"):  # a TaskInfo that does not count the sequence
        packnet.on_task_start(TaskInfo("D", 3, 0, 100, 300))


def _mechanism_classes():
    import importlib
    import pkgutil

    import safecrl.continual
    import safecrl.safety
    from safecrl.algos.hooks import Mechanism

    for package in (safecrl.continual, safecrl.safety):
        for module in pkgutil.iter_modules(package.__path__):
            importlib.import_module(f"{package.__name__}.{module.name}")
    found, todo = [], [Mechanism]
    while todo:
        for sub in todo.pop().__subclasses__():
            found.append(sub)
            todo.append(sub)
    return found


def test_every_mechanism_gives_its_penalty_gradient_from_the_class_that_defines_its_penalty():
    """PPO reads ``actor_penalty_gradient`` alone: a class that defines its own ``actor_penalty``
    must not inherit a parent's shortcut for the gradient (it would add the parent's term)."""
    from safecrl.algos.hooks import Mechanism

    def gradient_follows_penalty(cls) -> bool:
        penalty_from, gradient_from = (next(k for k in cls.__mro__ if hook in vars(k))
                                       for hook in ("actor_penalty", "actor_penalty_gradient"))
        return gradient_from is Mechanism or issubclass(gradient_from, penalty_from)

    class OwnPenalty(EWC):  # the mistake the check is for: a penalty of its own, EWC's shortcut
        def actor_penalty(self, theta):
            return super().actor_penalty(2 * theta)

    assert not gradient_follows_penalty(OwnPenalty)
    classes = [c for c in _mechanism_classes() if c.__module__.startswith("safecrl.")]
    assert EWC in classes and CostFisherEWC in classes
    for cls in classes:
        assert gradient_follows_penalty(cls), cls


@pytest.mark.parametrize("make", [lambda g: EWC(lam=2.0, penalty_gradient=g),
                                  lambda g: CostFisherEWC(lam=2.0, penalty_gradient=g),
                                  lambda g: OnlineEWC(lam=2.0, gamma=0.5, penalty_gradient=g),
                                  lambda g: L2(lam=0.3, penalty_gradient=g),
                                  lambda g: MAS(lam=1.0, penalty_gradient=g)])
@pytest.mark.parametrize("gradient", [True, False])
def test_the_penalty_gradient_alone_is_the_penalty_s_gradient(make, gradient):
    """Equal to ``actor_penalty(theta)[1]`` before and after a stored visit; None where that is
    all zeros (no memory yet, or penalty_gradient=false)."""
    learner = FakeLearner()
    mechanism = make(gradient)
    mechanism.bind(learner)
    theta = flat_params(learner.actor).detach() + 0.05
    assert mechanism.actor_penalty_gradient(theta) is None and mechanism.actor_penalty(theta) is None
    mechanism.on_task_end(task(0))
    mechanism.on_task_end(task(1, "b"))
    alone, (_, full) = mechanism.actor_penalty_gradient(theta), mechanism.actor_penalty(theta)
    if gradient:
        assert torch.equal(alone, full) and torch.count_nonzero(full) > 0
    else:
        assert alone is None and torch.count_nonzero(full) == 0
