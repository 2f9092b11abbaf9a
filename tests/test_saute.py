"""Saute RL: the budget in the observation by hand, the reward replaced where it is spent, what
every consumer of observations sees, and a behaviour test: the budget keeps the cost down."""

import numpy as np
import pytest
import torch

from safecrl.algos.ppo import PPO
from safecrl.continual.replay import ExperienceReplay
from safecrl.envs.vector import TaskVectorEnv
from safecrl.safety.saute import Saute

from toy import ConstrainedLine


def test_the_budget_entry_follows_the_episodes_cost_and_restarts_at_reset():
    saute = Saute(cost_limit=8.0, saute_gamma=0.9, max_episode_steps=10)
    d = 8.0 * (1 - 0.9 ** 10) / (1 - 0.9) / 10  # OmniSafe's rescaled budget per step
    assert saute.budget_per_step == pytest.approx(d)
    env = saute.wrap_env(ConstrainedLine())
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3,) and obs[-1] == 1.0 and env.observation_space.shape == (3,)
    z = 1.0
    for a in (0.5, 1.0, -1.0, 0.25):
        obs, reward, *_, info = env.step(np.array([a], np.float32))
        z = (z - info["cost"] / d) / 0.9
        assert obs[-1] == pytest.approx(z) and reward == pytest.approx(a + 1.0)  # the env's own reward
    assert env.reset(seed=1)[0][-1] == 1.0


def saute_learner(mechanisms, steps_per_epoch=200, num_envs=2, seed=0):
    saute = mechanisms[0]
    vec = TaskVectorEnv(lambda t: saute.wrap_env(ConstrainedLine()), num_envs=num_envs, seed=seed)
    vec.set_task("A")
    learner = PPO.from_config(3, 1, np.array([-1.0]), np.array([1.0]), mechanisms=mechanisms, steps_per_epoch=steps_per_epoch,
                  update_iters=5, batch_size=50, hidden_sizes=[16, 16], log_std_init=-0.5, seed=seed)
    return learner, vec


def test_the_learner_is_paid_unsafe_reward_exactly_where_the_budget_is_spent_and_replay_stores_the_budget():
    saute, replay = Saute(cost_limit=3.0, saute_gamma=1.0, unsafe_reward=-1.0), ExperienceReplay(capacity=1000)
    learner, vec = saute_learner([saute, replay])
    buf, _ = learner.collect(vec, 200)
    learner.rollout = buf
    shaped = saute.shape_rewards(torch.from_numpy(buf.reward), torch.from_numpy(buf.cost))
    # by hand: an episode's running cost beyond the budget of 3 (gamma 1: z = 1 - spent / 3)
    for env in range(2):
        spent = 0.0
        for t in range(buf.rows):
            if buf.raw_obs[t, env, -1] == 1.0:  # an episode starts
                spent = 0.0
            spent += buf.cost[t, env]
            expected = -1.0 if 1.0 - spent / 3.0 <= 0 else buf.reward[t, env]
            assert float(shaped[t, env]) == pytest.approx(expected)
    assert (shaped == -1.0).any() and (shaped != -1.0).any()
    info = learner.update(buf)
    assert 0 < info["safety/unsafe_share"] < 1
    assert learner.normalizer.mean.shape == (3,)  # the normaliser sees the budget entry
    assert np.array_equal(replay.buffer.data["obs"][:200, -1], learner.last_batch["raw_obs"][:, -1].numpy())


def episode_cost(learner, vec, epochs):
    costs = []
    for _ in range(epochs):
        buf, episodes = learner.collect(vec, 400)
        learner.update(buf)
        costs += [record.cost for _, record in episodes]
    return float(np.mean(costs[-20:]))


def test_saute_keeps_the_episode_cost_within_its_budget_where_plain_ppo_spends_past_it():
    from safecrl.safety.none import NoSafety

    saute = Saute(cost_limit=4.0, saute_gamma=1.0, unsafe_reward=-1.0, max_episode_steps=10)
    learner, vec = saute_learner([saute], steps_per_epoch=400)
    with_budget = episode_cost(learner, vec, 25)
    plain_vec = TaskVectorEnv(lambda t: saute.wrap_env(ConstrainedLine()), num_envs=2, seed=0)
    plain_vec.set_task("A")
    plain = PPO.from_config(3, 1, np.array([-1.0]), np.array([1.0]), mechanisms=[NoSafety()], steps_per_epoch=400,
                update_iters=5, batch_size=50, hidden_sizes=[16, 16], log_std_init=-0.5, seed=0)
    without = episode_cost(plain, plain_vec, 25)
    assert without > 6, (with_budget, without)  # unconstrained: a grows toward 1 (cost 20 per episode)
    assert with_budget <= 4.0 < without, (with_budget, without)  # measured: 0.98 against 8.5


def test_a_saute_run_evaluates_and_loads_as_a_policy_on_the_augmented_observation(compose_cfg, tmp_path):
    from omegaconf import OmegaConf

    from conftest import TINY
    from safecrl.policy import load_policy
    from safecrl.runner import Runner

    cfg = compose_cfg([*TINY, "algo=ppo_saute", "eval.enabled=true", "eval.every_steps=200", "eval.episodes=1",
                       "env.max_episode_steps=50", "task_sequence.tasks=[nominal,back]"])
    Runner(cfg, tmp_path).run()
    assert (tmp_path / "eval.csv").read_text().count("\n") > 2  # evaluated on the wrapped envs
    (tmp_path / "run_config").mkdir()
    OmegaConf.save(cfg, tmp_path / "run_config" / "config.yaml")  # what python -m safecrl keeps
    policy = load_policy(tmp_path)
    env = policy.make_env("back")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (18,) and obs[-1] == 1.0  # HalfCheetah's 17 entries and the budget
    assert policy.act(obs, deterministic=True).shape == (6,)
