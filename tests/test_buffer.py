import numpy as np
import pytest
import torch

from safecrl.algos.buffer import RolloutBuffer, shuffled_minibatches


def reference_gae(rewards, values, next_values, terminated, done, gamma, lam):
    """Textbook GAE for one env's trajectory, written independently of the buffer."""
    adv = np.zeros(len(rewards))
    last = 0.0
    for t in reversed(range(len(rewards))):
        if done[t]:
            last = 0.0
        delta = rewards[t] + gamma * next_values[t] * (0.0 if terminated[t] else 1.0) - values[t]
        last = delta + gamma * lam * last
        adv[t] = last
    return adv


def test_gae_matches_hand_computation_on_one_short_episode():
    buf = RolloutBuffer(rows=3, num_envs=1, obs_dim=1, act_dim=1)
    buf.valid[:] = True
    buf.value_r[:, 0] = [1.0, 2.0, 3.0, 4.0]
    rewards = np.array([[1.0], [0.0], [2.0]], dtype=np.float32)
    gamma, lam = 0.9, 0.5
    adv, ret = buf.advantages(rewards, buf.value_r, buf.bootstrap_r, gamma, lam)
    d2 = 2.0 + 0.9 * 4.0 - 3.0
    d1 = 0.0 + 0.9 * 3.0 - 2.0
    d0 = 1.0 + 0.9 * 2.0 - 1.0
    a2 = d2
    a1 = d1 + 0.45 * a2
    a0 = d0 + 0.45 * a1
    np.testing.assert_allclose(adv[:, 0], [a0, a1, a2], rtol=1e-6)
    np.testing.assert_allclose(ret[:, 0], [a0 + 1, a1 + 2, a2 + 3], rtol=1e-6)


def test_gae_handles_termination_truncation_and_a_partial_last_row():
    rng = np.random.default_rng(0)
    rows, n_envs = 7, 3
    buf = RolloutBuffer(rows, n_envs, obs_dim=1, act_dim=1)
    buf.valid[:] = True
    buf.valid[-1, 1:] = False  # envs 1 and 2 did not step in the last row
    buf.value_r[:] = rng.normal(size=(rows + 1, n_envs))
    rewards = rng.normal(size=(rows, n_envs)).astype(np.float32)
    buf.terminated[2, 0] = buf.done[2, 0] = True  # env 0: true end at t=2
    buf.done[4, 1] = True  # env 1: time limit at t=4, bootstrapped from its final obs
    buf.bootstrap_r[4, 1] = 7.5
    gamma, lam = 0.99, 0.95
    adv, _ = buf.advantages(rewards, buf.value_r, buf.bootstrap_r, gamma, lam)

    for i in range(n_envs):
        steps = int(buf.valid[:, i].sum())
        values = buf.value_r[:, i]
        next_values = values[1 : steps + 1].copy()  # for the idle envs, row T-1's value bootstraps
        next_values[buf.done[:steps, i] & ~buf.terminated[:steps, i]] = buf.bootstrap_r[:steps, i][
            buf.done[:steps, i] & ~buf.terminated[:steps, i]
        ]
        expected = reference_gae(rewards[:steps, i], values[:steps], next_values,
                                 buf.terminated[:steps, i], buf.done[:steps, i], gamma, lam)
        np.testing.assert_allclose(adv[:steps, i], expected, rtol=1e-5, atol=1e-6)
        assert np.all(adv[steps:, i] == 0)
    # the truncated step uses the final observation's value, not the next episode's first state
    delta = rewards[4, 1] + gamma * 7.5 - buf.value_r[4, 1]
    assert adv[4, 1] == pytest.approx(delta, rel=1e-5)
    # the terminated step does not bootstrap at all
    assert adv[2, 0] == pytest.approx(rewards[2, 0] - buf.value_r[2, 0], rel=1e-5)


def test_flat_keeps_only_valid_entries_in_time_major_order():
    buf = RolloutBuffer(rows=2, num_envs=3, obs_dim=1, act_dim=1)
    buf.valid[0, :] = True
    buf.valid[1, 0] = True
    buf.cost[:] = np.arange(6).reshape(2, 3)
    out = buf.flat(cost=buf.cost)
    assert out["cost"].tolist() == [0, 1, 2, 3]


def test_shuffled_minibatches_are_the_permuted_rows_in_order():
    """Every minibatch holds exactly the rows ``perm`` names, in its order, for each tensor's
    shape and dtype (a non-contiguous one included), the last one short."""
    gen = torch.Generator().manual_seed(0)
    data = {"obs": torch.randn(103, 53, generator=gen), "logp": torch.randn(103, generator=gen),
            "valid": torch.rand(103, generator=gen) > 0.5,
            "act": torch.randn(4, 103, generator=gen).T}  # a transposed view
    perm = torch.randperm(103, generator=gen)
    batches = list(shuffled_minibatches(data, perm, 25))
    assert [len(b["obs"]) for b in batches] == [25, 25, 25, 25, 3]
    for key, tensor in data.items():
        joined = torch.cat([b[key] for b in batches])
        assert joined.dtype == tensor.dtype
        assert torch.equal(joined, torch.stack([tensor[int(i)] for i in perm]))


def test_a_minibatch_reads_like_a_dict_and_gathers_only_the_keys_read():
    """Keys are gathered for the whole pass at their first read, from any minibatch: a key read
    first in a later minibatch, and one never read, cost no gather of their own beforehand; the
    mapping has the data's keys and unpacks into a dict."""
    gen = torch.Generator().manual_seed(1)
    data = {"obs": torch.randn(10, 3, generator=gen), "adv": torch.randn(10, generator=gen),
            "unread": torch.randn(10, generator=gen)}
    perm = torch.randperm(10, generator=gen)
    gathers = []
    original = torch.index_select

    def counting(tensor, dim, index):
        gathers.append(tensor.shape)
        return original(tensor, dim, index)

    torch.index_select = counting
    try:
        batches = list(shuffled_minibatches(data, perm, 4))
        assert gathers == []  # nothing read yet
        assert torch.equal(batches[2]["adv"], data["adv"][perm[8:]])  # first read: the last minibatch
        assert torch.equal(batches[0]["obs"], data["obs"][perm[:4]])
        assert torch.equal(batches[1]["adv"], data["adv"][perm[4:8]])  # gathered once per pass
        assert gathers == [data["adv"].shape, data["obs"].shape]
    finally:
        torch.index_select = original
    assert list(batches[1]) == list(data) and len(batches[1]) == 3 and "unread" in batches[1]
    as_dict = {**batches[1], "extra": 1}
    assert torch.equal(as_dict["unread"], data["unread"][perm[4:8]]) and as_dict["extra"] == 1
    with pytest.raises(KeyError):
        batches[0]["missing"]
