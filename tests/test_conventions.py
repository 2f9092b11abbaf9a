"""Each convention key (docs/conventions.md) changes behaviour the way it says, by a number;
conventions=paper_code sets them all and composes with every algo and env."""

import json
import math

import gymnasium as gym
import mujoco
import numpy as np
import pandas as pd
import pytest
import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf

import safecrl  # noqa: F401  (registers the envs)
from safecrl.algos.hooks import TrustRegion, UpdateStats
from safecrl.algos.networks import RunningNormalizer
from safecrl.algos.ppo import PPO
from safecrl.algos.trpo import TRPO
from safecrl.continual.ewc import EWC
from safecrl.continual.replay import ExperienceReplay, standardized_at_episode_ends
from safecrl.envs.task_sequence import TaskInfo
from safecrl.envs.vector import TaskVectorEnv
from safecrl.metrics import compute_metrics, epoch_table
from safecrl.runner import Runner
from safecrl.safety.cpo import CPO, cpo_direction
from safecrl.safety.pid_lagrangian import PIDMultiplier

from conftest import TINY
from test_cpo import DELTA, H, brute_force, solve
from toy import Target

HC = "safecrl/DamagedHalfCheetahVelocity-v0"
ANT = "safecrl/DamagedAntVelocity-v0"


def stats(cost, length=1000.0, episodes=10):
    return UpdateStats(global_step=0, epoch=0, mean_episode_return=0.0, mean_episode_cost=cost,
                       mean_episode_length=length, episodes_in_window=episodes)


# --- actions --------------------------------------------------------------------------------
def test_raw_actions_pay_the_control_cost_on_the_raw_sample():
    """A saturating policy: MuJoCo clamps both to the same control, so the trajectories agree
    and the rewards differ by exactly HalfCheetah's 0.1 (|a|^2 - |clip(a)|^2) per step."""
    rewards, actions = {}, {}
    for clip in (True, False):
        env = TaskVectorEnv(lambda t: gym.make(HC), num_envs=1, seed=0)
        env.set_task("nominal")
        ppo = PPO.from_config(17, 6, -np.ones(6), np.ones(6), hidden_sizes=[8], action_clip=clip, seed=0)
        with torch.no_grad():
            ppo.actor.mean[-1].bias.fill_(2.0)  # means beyond the bound: most samples saturate
        buf, _ = ppo.collect(env, 50)
        rewards[clip], actions[clip] = buf.reward[:, 0], buf.act[:, 0]
    np.testing.assert_array_equal(actions[True], actions[False])  # the same samples
    a = actions[False].astype(np.float64)
    expected = -0.1 * ((a**2).sum(1) - (np.clip(a, -1, 1) ** 2).sum(1))
    np.testing.assert_allclose(rewards[False] - rewards[True], expected, rtol=1e-4, atol=1e-4)
    assert expected.mean() < -0.5  # a clearly larger control cost on the raw sample


# --- TRPO / CPO -----------------------------------------------------------------------------
def trpo_batch(learner, n=32):
    g = torch.Generator().manual_seed(0)
    obs = torch.randn(n, 5, generator=g)
    with torch.no_grad():
        act_mean = learner.actor.mean(obs) + 0.1 * torch.randn(n, 3, generator=g)
    return {"obs": obs, "act_mean": act_mean, "log_std": torch.tensor([-0.2, 0.1, 0.3])}


def test_mean_unit_kl_is_the_summed_kl_over_act_dim():
    learners = {unit: TRPO.from_config(5, 3, -np.ones(3), np.ones(3), hidden_sizes=[8], kl_action_dims=unit, seed=1)
                for unit in ("sum", "mean")}
    batch = trpo_batch(learners["sum"])
    summed, averaged = (learners[u]._kl(batch).item() for u in ("sum", "mean"))
    assert summed > 0
    assert averaged == pytest.approx(summed / 3, rel=1e-6)


class FakeRegion:
    """A trust region that records the trial steps the line search asks about."""

    def __init__(self, g, b):
        self.trials = []
        self.region = TrustRegion(torch.tensor(g, dtype=torch.float64), torch.tensor(b, dtype=torch.float64), solve,
                                  lambda v: v * torch.tensor(H), DELTA, self.evaluate)

    def evaluate(self, step):
        self.trials.append(step.clone())
        return -1.0, 0.0, 0.0  # never an improvement: the search runs to its end


def test_paper_code_cpo_line_search_starts_at_the_full_step_and_decays_by_the_step_fraction():
    g, b = [1.0, 1.0], [1.0, 0.0]
    full = cpo_direction(torch.tensor(g, dtype=torch.float64), torch.tensor(b, dtype=torch.float64),
                         -0.1, solve, DELTA).step
    ours = CPO(cost_limit=25.0, step_fraction=0.653)  # start 0.653, decay 0.8, 20 steps
    paper = CPO(cost_limit=25.0, step_fraction=0.653, line_search_start=1.0,
                line_search_decay=0.653, line_search_steps=15)
    for mech, first, ratio, steps in ((ours, 0.653, 0.8, 20), (paper, 1.0, 0.653, 15)):
        mech.before_update(stats(cost=25.0 - 0.1 * 1000.0))  # c = -0.1 per step
        fake = FakeRegion(g, b)
        assert torch.count_nonzero(mech.trust_region_step(fake.region)) == 0  # all rejected
        assert len(fake.trials) == steps
        torch.testing.assert_close(fake.trials[0], first * full)
        torch.testing.assert_close(fake.trials[1], first * ratio * full)


def test_cpo_constraint_units():
    per_step, per_episode = CPO(cost_limit=25.0), CPO(cost_limit=25.0, constraint_units="per_episode")
    for mech in (per_step, per_episode):
        mech.before_update(stats(cost=45.0, length=500.0))
    assert per_step.constraint == pytest.approx(20.0 / 500.0)
    assert per_episode.constraint == pytest.approx(20.0)


def test_released_closed_form_misses_the_brute_force_optimum_where_ours_finds_it():
    rng = np.random.default_rng(3)
    misses = mixed = 0
    for _ in range(40):
        g, b, c = rng.normal(size=2), rng.normal(size=2), float(rng.normal() * 0.5)
        ours = cpo_direction(torch.tensor(g), torch.tensor(b), c, solve, DELTA)
        if ours.case not in (1, 2):  # the cases where the two closed forms differ
            continue
        mixed += 1
        released = cpo_direction(torch.tensor(g), torch.tensor(b), c, solve, DELTA,
                                 closed_form="released").step.numpy()
        best = brute_force(g, b, c)
        assert np.abs(ours.step.numpy() - best).max() < 0.05  # the grid's resolution
        misses += bool(np.abs(released - best).max() > 0.05)
    assert mixed >= 10 and misses >= 0.8 * mixed, (misses, mixed)


# --- PID ------------------------------------------------------------------------------------
def test_pid_without_the_clamp_and_with_the_papers_integral_start():
    clamped = PIDMultiplier(cost_limit=0.0, ki=1.0, penalty_max=100.0)
    free = PIDMultiplier(cost_limit=0.0, ki=1.0, penalty_max=None)
    for pid in (clamped, free):
        pid.update(500.0)
    assert clamped.value == 100.0 and free.value > 500.0
    paper = PIDMultiplier(cost_limit=25.0, integral_init=0.001)
    assert paper.value == 0.0 and paper.integral == 0.001  # lambda itself starts at 0
    paper.update(30.0)
    assert paper.integral == pytest.approx(0.001 + 0.01 * 5.0)


# --- the base: observations, episode statistics, init, bootstrap ------------------------------
def test_observation_clip_can_be_off():
    clipped, free = RunningNormalizer(2, clip=5.0), RunningNormalizer(2, clip=None)
    for norm in (clipped, free):
        norm.update(np.array([[0.0, 0.0], [1.0, 1.0]]))
    far = np.array([[100.0, 0.5]])
    assert clipped(far)[0, 0] == 5.0
    assert free(far)[0, 0] == pytest.approx((100.0 - 0.5) / math.sqrt(0.25 + 1e-8))


def toy(**kw):
    vec = TaskVectorEnv(lambda t: Target(0.5), num_envs=2, seed=0)
    vec.set_task("A")
    return PPO.from_config(2, 1, np.array([-1.0]), np.array([1.0]), steps_per_epoch=60, update_iters=1,
               batch_size=30, hidden_sizes=[8], seed=0, **kw), vec


def test_epoch_running_mean_statistics_by_hand():
    learner, vec = toy(episode_window=3, episode_stats="epoch_running_mean")
    _, episodes = learner.collect(vec, 60)  # 10-step episodes, two envs: 6 episode ends
    costs = [record.ret for _, record in episodes]  # Target has no cost: check the returns
    running = [np.mean(costs[max(0, i - 2):i + 1]) for i in range(len(costs))]
    assert learner.update_stats().mean_episode_return == pytest.approx(np.mean(running))
    window = toy(episode_window=3)[0]
    window.recent_episodes.extend(learner.recent_episodes)
    assert window.update_stats().mean_episode_return == pytest.approx(np.mean(costs[-3:]))


def test_the_window_carries_across_a_switch_with_run_scope():
    task = TaskInfo("B", 1, 0, 100, 100)
    for scope, kept in (("task", 0), ("run", 2)):
        learner, _ = toy(episode_window_scope=scope)
        learner.recent_episodes.extend([(1.0, 0.0, 10), (2.0, 0.0, 10)])
        learner.on_task_start(task)
        assert len(learner.recent_episodes) == kept


def test_torch_default_init_keeps_nn_linear_biases():
    ortho, default = toy()[0], toy(weight_init="torch_default")[0]
    assert torch.count_nonzero(ortho.actor.mean[0].bias) == 0
    assert torch.count_nonzero(default.actor.mean[0].bias) > 0
    # the actor's output is not shrunk to 0.01 gain either
    assert default.actor.mean[-1].weight.abs().max() > 10 * ortho.actor.mean[-1].weight.abs().max()


def test_time_out_bootstrap_from_the_raw_final_observation():
    values = {}
    for mode in ("normalized", "raw_obs"):
        learner, vec = toy(timeout_bootstrap=mode)
        buf, _ = learner.collect(vec, 20)  # both envs time out at step 10
        truncated = buf.done & ~buf.terminated
        values[mode] = buf.bootstrap_r[truncated]
        assert truncated.sum() == 2
    assert not np.allclose(values["normalized"], values["raw_obs"])


# --- EWC ------------------------------------------------------------------------------------
def ewc_with_memory(**kw):
    from test_continual import FakeLearner, task

    ewc = EWC(lam=5.0, **kw)
    learner = FakeLearner()
    ewc.bind(learner)
    ewc.on_task_end(task(0))
    with torch.no_grad():
        learner.nets.actor_params.add_(0.1)
    return ewc, learner


def test_ewc_gradient_is_zero_in_paper_code_mode_and_not_by_default():
    working, learner = ewc_with_memory()
    broken, _ = ewc_with_memory(penalty_gradient=False)
    value, grad = working.actor_penalty(learner.nets.actor_params)
    paper_value, paper_grad = broken.actor_penalty(learner.nets.actor_params)
    assert value > 0 and torch.count_nonzero(grad) > 0
    assert paper_value == pytest.approx(float(value))  # the same penalty is computed and logged
    assert torch.count_nonzero(paper_grad) == 0
    # PPO's minibatch steps read the gradient alone: the same tensor, and None for the zeros
    assert torch.equal(working.actor_penalty_gradient(learner.nets.actor_params), grad)
    assert broken.actor_penalty_gradient(learner.nets.actor_params) is None
    assert EWC(lam=5.0).actor_penalty_gradient(learner.nets.actor_params) is None  # no memory yet


def test_the_released_penalty_gradient_is_zero_only_up_to_a_rounding_that_depends_on_the_fisher():
    """Why the released PPO+EWC and CF-EWC logs part once their Fishers differ, where safecrl's
    paper_code makes the two one run: the released anchor is ``param.clone()`` without detach, so
    the penalty's gradient through the parameter and through the anchor cancel, but only after
    rounding into the policy loss's gradient."""
    torch.manual_seed(0)
    layer = torch.nn.Linear(39, 64)
    anchor = {n: p.clone() for n, p in layer.named_parameters()}  # the released save_old_params
    with torch.no_grad():
        for p in layer.parameters():
            p.add_(0.01 * torch.randn_like(p))  # the policy has moved since the consolidation
    x = torch.randn(64, 39)

    def weight_grad(fisher_scale):
        layer.zero_grad()
        loss_pi = layer(x).pow(2).mean()
        penalty = sum((fisher_scale * (p - anchor[n]).pow(2)).sum() for n, p in layer.named_parameters())
        (loss_pi + 23.125 * penalty).backward()
        return layer.weight.grad.clone()

    layer.zero_grad()
    layer(x).pow(2).mean().backward()
    alone = layer.weight.grad.clone()
    one, other = weight_grad(1e-2), weight_grad(0.7e-2)
    assert torch.allclose(one, alone, rtol=0, atol=1e-7)  # zero in exact arithmetic
    assert torch.count_nonzero(one != alone) > 0 and torch.count_nonzero(one != other) > 0


def test_per_task_memory_overwrites_a_revisit():
    from test_continual import task

    per_visit, _ = ewc_with_memory()
    per_task, _ = ewc_with_memory(memory="per_task")
    for ewc in (per_visit, per_task):
        ewc.on_task_end(task(1))  # the same task name again (task(i) names every visit "a")
    assert len(per_visit.memory) == 2 and len(per_task.memory) == 1
    assert per_task.memory[0][0] == per_visit.memory[1][0]


# --- replay ---------------------------------------------------------------------------------
def test_paper_code_replay_replays_its_own_epoch_with_targets_once_per_pass():
    mech = ExperienceReplay(capacity=1000, critic_targets=True, draw="per_epoch",
                            insert="during_collection", stored_obs="normalized")
    learner, vec = toy(mechanisms=[mech])
    learner.update_iters = 2
    seen = []
    draw = mech._draw
    mech._draw = lambda k: seen.append(draw(k)) or seen[-1]
    buf, _ = learner.collect(vec, 60)
    info = learner.update(buf)
    assert info["continual/replay_fraction"] == pytest.approx(0.5)  # the first epoch replays itself
    assert mech.buffer.size == 60
    assert {"ret_r", "ret_c"} <= set(seen[0])
    first_pass = torch.cat([s["act"] for s in seen[:2]])  # 2 minibatches of 30 per pass
    second_pass = torch.cat([s["act"] for s in seen[2:4]])
    stored = torch.from_numpy(mech.buffer.data["act"][:60])
    for one_pass in (first_pass, second_pass):  # each stored sample exactly once per pass
        assert sorted(one_pass.flatten().tolist()) == sorted(stored.flatten().tolist())
    # stored as normalised when collected: the batch's own normalised observations
    torch.testing.assert_close(torch.from_numpy(mech.buffer.data["obs"][:60]), learner.last_batch["obs"])


def test_default_replay_waits_for_the_update_and_keeps_raw_observations():
    mech = ExperienceReplay(capacity=1000)
    learner, vec = toy(mechanisms=[mech])
    buf, _ = learner.collect(vec, 60)
    assert learner.update(buf)["continual/replay_fraction"] == 0.0
    torch.testing.assert_close(torch.from_numpy(mech.buffer.data["obs"][:60]), learner.last_batch["raw_obs"])
    assert "ret_r" not in mech.buffer.data


def released_clear_storage(raw_epochs, done_epochs):
    """What the released clear.py stores as each sample's advantage, step by step as it ran:
    SafePO's per-env buffers (zeroed once, never cleared), each path written at its end (or the
    epoch's), then ``buffer.get(dont_reset=True)`` standardises over all of them."""
    rows, n_envs = raw_epochs[0].shape
    slots = [torch.zeros(rows) for _ in range(n_envs)]
    stored = []
    for raw, done in zip(raw_epochs, done_epochs):
        out, start = np.zeros((rows, n_envs), np.float32), [0] * n_envs
        for t in range(rows):
            for idx in range(n_envs):
                if done[t, idx] or t == rows - 1:
                    path = slice(start[idx], t + 1)
                    slots[idx][path] = torch.from_numpy(raw[path, idx])
                    data = torch.cat(slots)
                    out[path, idx] = ((slots[idx][path] - data.mean()) / (data.std() + 1e-8)).numpy()
                    start[idx] = t + 1
        stored.append(out)
    return stored


def test_episode_end_advantages_equal_the_released_buffers_standardisation():
    rng = np.random.default_rng(0)
    rows, n_envs = 40, 3
    raws = [rng.normal(3.0, 2.0 + e, (rows, n_envs)).astype(np.float32) for e in range(3)]
    dones = [rng.random((rows, n_envs)) < 0.08 for _ in range(3)]
    dones[1][-1] = [False, True, False]  # an episode ends at the epoch's last step, after env 0's cut
    expected = released_clear_storage(raws, dones)
    valid, previous = np.ones((rows, n_envs), bool), np.zeros((rows, n_envs), np.float32)
    for raw, done, want in zip(raws, dones, expected):
        np.testing.assert_allclose(standardized_at_episode_ends(raw, valid, done, previous), want,
                                   rtol=1e-4, atol=1e-4)
        previous = raw
    # the first epoch's first path is standardised against mostly zeros: a std far below its own
    first_end = int(np.flatnonzero(dones[0][:, 0])[0]) + 1
    epoch_scale = (raws[0] - raws[0].mean()) / raws[0].std(ddof=1)
    assert np.abs(expected[0][:first_end, 0]).mean() > 2 * np.abs(epoch_scale[:first_end, 0]).mean()


def test_replay_stores_the_released_advantages_and_carries_the_last_epoch():
    mech = ExperienceReplay(capacity=1000, insert="during_collection", stored_advantage="episode_end")
    learner, vec = toy(mechanisms=[mech])
    stored = []
    for _ in range(2):
        buf, _ = learner.collect(vec, 60)
        previous = np.zeros_like(buf.reward) if mech._previous_adv is None else mech._previous_adv.copy()
        learner.update(buf)
        stored.append(mech.buffer.data["adv"][mech.buffer.size - 60:mech.buffer.size].copy())
        want = standardized_at_episode_ends(buf.adv_r, buf.valid, buf.done, previous)[buf.valid]
        np.testing.assert_allclose(stored[-1], want, rtol=1e-6)
        assert not np.allclose(stored[-1], learner.last_batch["adv"].numpy(), atol=1e-3)  # not the epoch's
    np.testing.assert_array_equal(mech._previous_adv, buf.adv_r)
    with pytest.raises(ValueError, match="continual_mechanism.stored_advantage='step': allowed: epoch, episode_end"):
        ExperienceReplay(stored_advantage="step")


# --- damage and Gymnasium's own options ---------------------------------------------------------
def test_shrink_damage_keeps_the_limb_joints_and_their_observations_move():
    removed = gym.make(HC, damage="back").unwrapped
    shrunk = gym.make(HC, damage="back", damage_mode="shrink").unwrapped
    nominal = gym.make(HC).unwrapped
    assert shrunk.model.njnt == nominal.model.njnt == removed.model.njnt + 3
    assert shrunk.model.nu == 6
    bthigh = mujoco.mj_name2id(shrunk.model, mujoco.mjtObj.mjOBJ_BODY, "bthigh")
    assert shrunk.model.body_mass[bthigh] == pytest.approx(nominal.model.body_mass[bthigh] * 1e-4)
    assert np.all(shrunk.model.body_pos[bthigh] == 0)
    geom = mujoco.mj_name2id(shrunk.model, mujoco.mjtObj.mjOBJ_GEOM, "bthigh")
    np.testing.assert_allclose(shrunk.model.geom_size[geom], nominal.model.geom_size[geom] * 1e-4)
    labels_joint = 2  # observation entry of the bthigh hinge (qpos without root x: rootz, rooty, bthigh)
    for env, moves in ((shrunk, True), (removed, False)):
        env.reset(seed=0)
        for _ in range(20):
            obs, *_ = env.step(np.ones(6))
        assert (obs[labels_joint] != 0) == moves
    ant = gym.make(ANT, damage="front", damage_mode="shrink").unwrapped
    intact = gym.make(ANT).unwrapped
    np.testing.assert_array_equal(ant.model.body_mass, intact.model.body_mass)  # Ant: geoms only
    assert (ant.model.geom_size < intact.model.geom_size).any(1).sum() == 6


@pytest.mark.parametrize("kwargs,size", [({}, 105), ({"include_cfrc_ext_in_observation": False}, 27),
                                         ({"exclude_current_positions_from_observation": False}, 107),
                                         ({"include_cfrc_ext_in_observation": False,
                                           "exclude_current_positions_from_observation": False}, 29)])
def test_ant_observation_follows_gymnasiums_own_options(kwargs, size):
    for damage in ("nominal", "back"):
        env = gym.make(ANT, damage=damage, **kwargs)
        obs, _ = env.reset(seed=0)
        assert obs.shape == env.observation_space.shape == (size,)
        obs, *_ = env.step(env.action_space.sample())
        assert obs.shape == (size,)
    cheetah = gym.make(HC, damage="front", exclude_current_positions_from_observation=False)
    assert cheetah.reset(seed=0)[0].shape == (18,)


def test_refused_options_fail_at_construction():
    with pytest.raises(ValueError, match="damage_mode='cut'"):
        gym.make(HC, damage_mode="cut")
    with pytest.raises(TypeError):
        gym.make(ANT, include_contact_forces=True)  # no such Gymnasium option


def test_ant_front_and_back_damage_are_mirror_images():
    """y -> -y maps legs 1 <-> 4 and 2 <-> 3 (front <-> back), reverses the hips' turn and keeps
    the ankles': a mirrored action sequence on the other damage earns the same rewards, equal to
    rounding until the chaotic dynamics amplify it."""
    perm = np.array([2, 3, 0, 1, 6, 7, 4, 5])  # actuators: hip_4 ankle_4 hip_1 ankle_1 hip_2 ...
    sign = np.array([-1, 1, -1, 1, -1, 1, -1, 1.0])
    for mode in ("remove", "shrink"):
        front, back = (gym.make(ANT, damage=d, damage_mode=mode, reset_noise_scale=0.0) for d in ("front", "back"))
        front.reset(seed=0)
        back.reset(seed=0)
        rng = np.random.default_rng(0)
        for _ in range(100):
            a = rng.uniform(-1, 1, 8)
            _, r_front, _, _, i_front = front.step(a)
            _, r_back, _, _, i_back = back.step(sign * a[perm])
            assert r_front == pytest.approx(r_back, abs=1e-6)
            assert i_front["y_velocity"] == pytest.approx(-i_back["y_velocity"], abs=1e-6)
            assert i_front["cost"] == i_back["cost"]


# --- metrics in the paper's unit -----------------------------------------------------------
def test_total_cost_in_the_papers_unit_by_hand():
    # two tasks (A, B, A) of 4 steps, 2-step epochs, 1-step episodes, a 2-episode running window
    costs = [0, 2, 4, 6, 1, 1, 3, 3, 8, 0, 0, 0]
    episodes = pd.DataFrame({"global_step": range(1, 13), "task_index": [0] * 4 + [1] * 4 + [2] * 4,
                             "task": ["A"] * 4 + ["B"] * 4 + ["A"] * 4, "visit": [0] * 8 + [1] * 4,
                             "return": [float(c) for c in costs], "cost": costs, "length": 1,
                             "cut": 0, "success": np.nan})
    running = pd.Series(costs, dtype=float).rolling(2, min_periods=1).mean().to_numpy()
    epochs = running.reshape(6, 2).mean(1)  # each epoch: the mean of its 2 episode ends' values
    table = epoch_table(episodes, 2, 2, [0, 4, 8], [4, 4, 4], "return")
    np.testing.assert_allclose(table["cost"], epochs)
    m = compute_metrics(episodes, window=2, boundary_episodes=1, nominal_task="A",
                        steps_per_epoch=2, steps_per_task=4)
    a = (epochs[0] + epochs[1] + epochs[4] + epochs[5]) / 2
    assert m["per_task"]["A"]["total_cost_paper_unit"] == pytest.approx(a)
    assert m["per_task"]["B"]["total_cost_paper_unit"] == pytest.approx(epochs[2] + epochs[3])
    assert m["overall"]["total_cost_paper_unit"] == pytest.approx((a + epochs[2] + epochs[3]) / 2)
    # the notebook's rows (L = 2 epochs per visit): final at (L-1)*visits, forgetting A row 1 - row 3
    assert m["per_task"]["A"]["final_return_paper_unit"] == pytest.approx(epochs[[0, 1, 4, 5]][2])
    assert m["per_task"]["A"]["forgetting_paper_unit"] == pytest.approx(epochs[1] - epochs[5])
    assert m["per_task"]["A"]["total_cost"] == pytest.approx(sum(costs[:4] + costs[8:]) / 2)  # ours


# --- the whole config -------------------------------------------------------------------------
ALGOS = ["ppo", "trpo", "cpo", "ppo_lag", "cppo_pid", "ppo_ewc", "exp_replay", "safe_ewc", "cf_ewc"]


@pytest.mark.parametrize("env", ["halfcheetah", "ant", "continual_world"])
def test_paper_code_composes_with_every_algo_and_env(compose_cfg, env):
    for algo in ALGOS:
        cfg = compose_cfg([f"env={env}", f"algo={algo}", "conventions=paper_code"])
        resolved = OmegaConf.to_container(cfg, resolve=True)
        assert resolved["algo"]["action_clip"] is False and resolved["algo"]["lr_schedule"] == "linear"
        assert resolved["algo"]["critic_l2_placement"] == "in_loss"  # the L2 term inside the clip
        if algo == "exp_replay":  # the released standardisation of the stored advantage
            assert resolved["continual_mechanism"]["stored_advantage"] == "episode_end"
        for group in ("safety_mechanism", "continual_mechanism"):
            instantiate(cfg[group], _execution_whitelist_=["safecrl.*"])  # accepts what the preset gives
        if algo == "cpo":
            assert resolved["safety_mechanism"]["line_search_start"] == 1.0
            assert resolved["safety_mechanism"]["line_search_decay"] == resolved["tuned"]["cpo_step_fraction"]
        if env != "continual_world":
            assert resolved["env"]["damage_mode"] == "shrink"
        if env == "ant":  # Ant-v4's healthy reward on the falling step
            assert resolved["env"]["healthy_reward_at_fall"] is True
    ours = OmegaConf.to_container(compose_cfg([f"env={env}", "algo=cpo"]), resolve=True)
    if env == "ant":
        assert ours["env"]["healthy_reward_at_fall"] is False
    assert ours["algo"]["action_clip"] is True and ours["safety_mechanism"]["closed_form"] == "safecrl"
    assert ours["algo"]["critic_l2_placement"] == "after_clip"
    replay = OmegaConf.to_container(compose_cfg([f"env={env}", "algo=exp_replay"]), resolve=True)
    assert replay["continual_mechanism"]["stored_advantage"] == "epoch"


@pytest.mark.parametrize("algo", ["cpo", "ppo_lag", "cppo_pid", "exp_replay", "safe_ewc"])
def test_two_task_runs_under_both_conventions(compose_cfg, tmp_path, algo):
    results = {}
    for conventions in ("safecrl", "paper_code"):
        cfg = compose_cfg(TINY + [f"algo={algo}", f"conventions={conventions}",
                                  "task_sequence.tasks=[nominal,back]", "env.max_episode_steps=20"])
        run_dir = tmp_path / conventions
        Runner(cfg, run_dir).run()
        results[conventions] = pd.read_csv(run_dir / "episodes.csv")
        metrics = json.loads((run_dir / "metrics.json").read_text())
        assert metrics["overall"]["total_cost_paper_unit"] is not None
    assert not results["safecrl"]["return"].equals(results["paper_code"]["return"])


def test_a_runs_own_metrics_label_repairs_and_equal_the_recomputed_ones(compose_cfg, tmp_path):
    from safecrl.metrics import main as metrics_main

    cfg = compose_cfg(TINY + ["task_sequence.tasks=[nominal,back,nominal]", "metrics.boundary_episodes=1",
                              "env.max_episode_steps=20"])
    Runner(cfg, tmp_path).run()
    (tmp_path / ".hydra").mkdir()
    OmegaConf.save(cfg, tmp_path / ".hydra" / "config.yaml")
    own = (tmp_path / "metrics.json").read_text()
    kinds = [s["kind"] for s in json.loads(own)["boundary_cost"]["switches"]]
    assert kinds == ["damage", "repair"]
    metrics_main([str(tmp_path)])
    assert (tmp_path / "metrics.json").read_text() == own


# --- Safe EWC's penalty in the loss (the paper's Table 4) -----------------------------------------
def test_paper_code_loss_penalty_is_a_constant_so_safe_ewc_in_the_loss_trains_as_ppo_ewc(compose_cfg, tmp_path):
    """The released "loss penalty" is - beta * mean episode cost, a number with no gradient: the
    run is PPO+EWC to the last bit (the paper's Table 4 row equals its PPO+EWC row). safecrl's
    surrogate form (beta * E[ratio * A_c]) acts, so the same run under it differs."""
    common = TINY + ["conventions=paper_code", "task_sequence.tasks=[nominal,back]", "env.max_episode_steps=20",
              "env.velocity_threshold=0.05"]  # costs on most steps: the penalty has something to weigh
    runs = {"ppo_ewc": ["algo=ppo_ewc"],
            "loss_constant": ["algo=safe_ewc", "safety_mechanism.location=loss"],
            "loss_surrogate": ["algo=safe_ewc", "safety_mechanism.location=loss",
                               "safety_mechanism.loss_term=surrogate"]}
    episodes, updates = {}, {}
    for name, overrides in runs.items():
        cfg = compose_cfg(common + overrides)
        if name == "loss_constant":
            assert cfg.safety_mechanism.loss_term == "released_constant"
        Runner(cfg, tmp_path / name).run()
        episodes[name] = pd.read_csv(tmp_path / name / "episodes.csv")
        updates[name] = pd.read_csv(tmp_path / name / "updates.csv")
    pd.testing.assert_frame_equal(episodes["ppo_ewc"][["global_step", "return", "cost"]],
                                  episodes["loss_constant"][["global_step", "return", "cost"]])
    assert not episodes["ppo_ewc"]["return"].equals(episodes["loss_surrogate"]["return"])
    logged = updates["loss_constant"]["safety/loss_penalty"]
    assert (logged <= 0).all() and (logged < 0).any()  # - 5 x the window's mean episode cost


def test_released_constant_loss_term_adds_no_gradient_and_the_surrogate_does():
    from safecrl.safety.reward_shaping import RewardShaping

    learner = PPO.from_config(2, 1, np.array([-1.0]), np.array([1.0]), steps_per_epoch=64, hidden_sizes=[8], seed=0)
    batch = {"obs": torch.randn(32, 2), "act": torch.randn(32, 1), "adv_c": torch.randn(32)}
    batch["logp"] = learner.actor.log_prob(batch["obs"], batch["act"]).detach()
    for loss_term, acts in (("surrogate", True), ("released_constant", False)):
        mech = RewardShaping(beta=5.0, location="loss", loss_term=loss_term)
        mech.bind(learner)
        mech.before_update(stats(cost=12.0))
        term = mech.actor_loss(batch)
        assert (term is not None) == acts
        if acts:
            grads = torch.autograd.grad(term, list(learner.actor.parameters()), allow_unused=True)
            assert any(g is not None and torch.count_nonzero(g) > 0 for g in grads)
        else:
            assert mech.log_values()["loss_penalty"] == pytest.approx(-60.0)
    with pytest.raises(ValueError, match="safety_mechanism.loss_term"):
        RewardShaping(location="loss", loss_term="gradient_free")


def test_the_normaliser_fed_one_row_at_a_time_equals_the_generic_batch_update_bit_for_bit():
    rows = np.random.default_rng(0).normal(3.0, 2.0, size=(300, 4))
    fast, generic = RunningNormalizer(4), RunningNormalizer(4)
    for row in rows:
        fast.update(row[None])
        # the same statistics through the batch formula (mean(0), var(0) of one row)
        b_mean, b_var = row[None].mean(0), row[None].var(0)
        total = generic.count + 1
        delta = b_mean - generic.mean
        generic.mean = generic.mean + delta * 1 / total
        generic.var = (generic.var * generic.count + b_var * 1 + delta**2 * generic.count * 1 / total) / total
        generic.count = total
    assert np.array_equal(fast.mean, generic.mean) and np.array_equal(fast.var, generic.var)
    np.testing.assert_allclose(fast.mean, rows.mean(0))  # and they are the rows' moments
    np.testing.assert_allclose(fast.var, rows.var(0))
