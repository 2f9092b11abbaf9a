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
    return PPO.from_config(env.observation_space.shape[0], space.shape[0], space.low, space.high, **defaults)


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


def test_per_step_normalization_matches_a_running_standardisation_by_brute_force():
    from safecrl.algos.networks import RunningNormalizer, normalize_per_step
    rng = np.random.default_rng(0)
    values = rng.exponential(2.0, (60, 3)).astype(np.float32)
    values[:40] = 0.0  # a cost-free start: zero variance, then a first cost that clips at +5
    values[40] = [1.0, 0.0, 0.0]
    valid = np.ones((60, 3), dtype=bool)
    valid[-1, 1:] = False  # the epoch's last, partial row
    normalizer = RunningNormalizer(1, 5.0)
    first = normalize_per_step(normalizer, values, valid)
    second = normalize_per_step(normalizer, values, valid)  # the statistics carry over epochs
    seen = []
    for out in (first, second):
        for t in range(60):
            row = values[t, valid[t]].astype(np.float64)
            seen.extend(row)
            expected = np.clip((row - np.mean(seen)) / np.sqrt(np.var(seen) + 1e-8), -5, 5)
            np.testing.assert_allclose(out[t, valid[t]], expected, rtol=1e-5, atol=1e-6)
        assert (out[~valid] == values[~valid]).all()  # padding untouched
    assert first[40, 0] == 5.0 and (first[:40] == 0.0).all()
    assert normalize_per_step(None, values, valid) is values


def test_cost_normalize_changes_what_the_cost_critic_learns_not_the_episode_costs():
    from toy import ConstrainedLine
    vec = TaskVectorEnv(lambda task: ConstrainedLine(), num_envs=2, seed=0)
    vec.set_task("line")
    plain = make_learner(vec.envs[0], steps_per_epoch=200)
    normalized = make_learner(vec.envs[0], steps_per_epoch=200, cost_normalize=True, reward_normalize=True)
    buf, episodes = plain.collect(vec, 200)
    plain.update(buf)
    normalized.update(buf)  # the same rollout (same seed: the same networks)
    raw_returns = plain.batch["ret_c"]
    assert float(raw_returns.max()) > 5.0  # the env's costs of up to 2 per step, discounted
    scaled = normalized.batch["ret_c"]
    assert abs(float(scaled.mean())) < 1.0 < float(raw_returns.mean())  # standardised costs: mean 0
    assert np.array_equal(plain.batch["cost"].numpy(), normalized.batch["cost"].numpy())  # the env's own
    state = normalized.state_dict()
    assert state["cost_normalizer"]["count"] == 200 and state["reward_normalizer"]["count"] == 200
    resumed = make_learner(vec.envs[0], steps_per_epoch=200, cost_normalize=True, reward_normalize=True)
    resumed.load_state_dict(state)
    from safecrl.algos.networks import normalize_per_step
    next_buf, _ = plain.collect(vec, 200)  # the next epoch: the resumed statistics carry on exactly
    for key in ("cost_normalizer", "reward_normalizer"):
        values = next_buf.cost if key == "cost_normalizer" else next_buf.reward
        assert np.array_equal(normalize_per_step(getattr(resumed, key), values, next_buf.valid),
                              normalize_per_step(getattr(normalized, key), values, next_buf.valid))


def test_the_linear_schedule_decays_over_the_run_or_over_lr_schedule_steps():
    make = lambda task: gym.make("InvertedPendulum-v5")  # noqa: E731
    vec = TaskVectorEnv(make, num_envs=1, seed=0)
    vec.set_task("balance")
    whole = make_learner(vec.envs[0], lr_schedule="linear", total_steps=1024, steps_per_epoch=256)
    # an ablation over the first half of a 2,048-step protocol: the protocol's rate at each step
    half = make_learner(vec.envs[0], lr_schedule="linear", total_steps=1024, steps_per_epoch=256,
                        lr_schedule_steps=2048)
    for learner in (whole, half):
        for _ in range(4):
            buf, _ = learner.collect(vec, 256)
            info = learner.update(buf)  # its rate is set after the collection: at step 256 * k
    # the fourth update stepped at global step 1024
    assert info["actor_lr"] == 3e-4 * (1 - 1024 / 2048)
    assert whole.nets.lr[0] == 0.0
