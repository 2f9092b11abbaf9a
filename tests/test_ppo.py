"""The PPO base learns, and its update respects the KL early stop."""

import gymnasium as gym
import numpy as np

from safecrl.algos.ppo import PPO
from safecrl.envs.vector import TaskVectorEnv


def make_learner(env, **kwargs):
    space = env.action_space
    defaults = dict(steps_per_epoch=2048, update_iters=10, batch_size=64, hidden_sizes=[32, 32],
                    total_steps=40_000, seed=0)
    defaults.update(kwargs)
    return PPO(env.observation_space.shape[0], space.shape[0], space.low, space.high, **defaults)


def test_ppo_learns_inverted_pendulum():
    make = lambda task: gym.make("InvertedPendulum-v5")  # noqa: E731
    vec = TaskVectorEnv(make, num_envs=4, seed=0)
    vec.set_task("balance")
    learner = make_learner(vec.envs[0])
    first, last = [], []
    for epoch in range(16):
        buf, episodes = learner.collect(vec, learner.steps_per_epoch)
        returns = [rec.ret for _, rec in episodes]
        if epoch == 0:
            first = returns
        last = returns
        learner.update(buf)
    # a random policy balances for ~5-10 steps; PPO should hold it far longer within 33k steps
    assert np.mean(first) < 30
    assert np.mean(last) > 150, np.mean(last)


def test_kl_early_stop_cuts_the_update_short():
    make = lambda task: gym.make("InvertedPendulum-v5")  # noqa: E731
    vec = TaskVectorEnv(make, num_envs=2, seed=1)
    vec.set_task("balance")
    learner = make_learner(vec.envs[0], target_kl=1e-6, update_iters=20, steps_per_epoch=512)
    buf, _ = learner.collect(vec, 512)
    info = learner.update(buf)
    assert info["update_iters_done"] == 1 and info["kl"] > 1e-6
