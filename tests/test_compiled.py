"""The compiled minibatch step (safecrl/algos/fused_step.cpp) against the eager one, which
tests/test_fused.py holds against autograd: the same losses and, step after step, the same
parameters and Adam state (float tolerance); the same rollout outputs; eager with one warning
line where it cannot be built."""

import copy
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from safecrl.algos.compiled import compiled_step_kernel
from safecrl.algos.fused import unpack_policy_step
from safecrl.algos.ppo import PPO

OBS, ACT = 11, 3
pytestmark = pytest.mark.skipif(compiled_step_kernel("auto") is None,
                                reason="the compiled step cannot be built here (no C++ compiler?)")


def pair(**kw):
    compiled = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True, **kw)
    eager = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=False, **kw)
    assert compiled.nets.compiled and not eager.nets.compiled
    return compiled, eager


def batch(seed, n, learner, targets=True):
    g = torch.Generator().manual_seed(seed)
    mb = {"obs": torch.randn(n, OBS, generator=g), "act": torch.randn(n, ACT, generator=g),
          "adv": torch.randn(n, generator=g)}
    if targets:
        mb.update(ret_r=torch.randn(n, generator=g), ret_c=torch.randn(n, generator=g))
    with torch.no_grad():  # ratios on both sides of the clip range
        mb["logp"] = learner.actor.log_prob(mb["obs"], mb["act"]) + 0.3 * torch.randn(n, generator=g)
    return mb


def assert_same_state(a, b):
    for name in ("params", "exp_avg", "exp_avg_sq"):
        torch.testing.assert_close(getattr(a.nets, name), getattr(b.nets, name), rtol=1e-4, atol=2e-6)
    assert a.nets.steps == b.nets.steps


@pytest.mark.parametrize("kw,case", [
    ({"hidden_sizes": [64, 64]}, "plain"),
    ({"hidden_sizes": [32], "activation": "relu"}, "plain"),
    ({"hidden_sizes": [16, 8, 8], "entropy_coef": 0.01}, "plain"),
    ({"hidden_sizes": [32, 32], "grad_clip": "joint", "max_grad_norm": 0.3}, "plain"),
    ({"hidden_sizes": [32, 32], "grad_clip": "joint", "max_grad_norm": 0.3,
      "critic_l2_placement": "in_loss"}, "plain"),                    # the L2 term clipped too
    ({"hidden_sizes": [32, 32], "max_grad_norm": 0.3}, "partial"),   # a last, partial minibatch
    ({"hidden_sizes": [32, 32]}, "replay"),                          # extra actor samples
    ({"hidden_sizes": [32, 32]}, "replay_targets"),                  # ... the critics fit them too
    ({"hidden_sizes": [32, 32]}, "penalty"),                         # EWC's closed-form term
    ({"hidden_sizes": [32, 32], "max_grad_norm": 0.3}, "frozen"),    # PackNet's frozen entries
])
def test_compiled_steps_equal_eager_steps(kw, case):
    entropy = kw.pop("entropy_coef", 0.0)
    compiled, eager = pair(critic_lr=1e-3, critic_l2=1e-2, **kw)
    for i in range(12):
        n = 37 if case == "partial" and i % 3 == 2 else 64
        mb = batch(i, n, eager)
        extra = None
        if case.startswith("replay"):
            extra = batch(100 + i, 48, eager, targets=case == "replay_targets")
        penalty = 0.1 * torch.randn(eager.nets.segment) if case == "penalty" else None
        if case == "frozen":  # half the actor's entries masked; the clip sees only the others
            mask = (torch.arange(eager.nets.segment) % 2).float()
            compiled.nets.actor_grad_mask = eager.nets.actor_grad_mask = mask
            frozen = compiled.nets.actor_params[mask == 0].clone()
            compiled.nets.clear_actor_moments(mask == 0)
            eager.nets.clear_actor_moments(mask == 0)
        out_c, ok_c = compiled.nets.train_step(mb, 0.2, entropy, extra, penalty)
        out_e, ok_e = eager.nets.train_step(mb, 0.2, entropy, extra, penalty)
        assert ok_c and ok_e
        torch.testing.assert_close(out_c, out_e, rtol=1e-4, atol=1e-5)
        assert_same_state(compiled, eager)
        if case == "frozen":
            assert torch.equal(compiled.nets.actor_params[mask == 0], frozen)


@pytest.mark.parametrize("kw", [{}, {"critic_l2_placement": "in_loss", "critic_l2": 1e-2,
                                   "grad_clip": "joint", "max_grad_norm": 0.3}])
def test_compiled_critic_steps_equal_eager_and_leave_the_actor_alone(kw):
    compiled, eager = pair(hidden_sizes=[32, 32], critic_lr=1e-3, **kw)
    actor = compiled.nets.actor_params.clone()
    compiled.nets.actor_grads.fill_(0.5)  # a gradient left there: neither computed nor overwritten
    for i in range(10):
        mb = {k: v for k, v in batch(i, 128, eager).items() if k in ("obs", "ret_r", "ret_c")}
        out_c, _ = compiled.nets.critic_step(mb)
        out_e, _ = eager.nets.critic_step(mb)
        torch.testing.assert_close(out_c, out_e, rtol=1e-4, atol=1e-5)
    assert_same_state(compiled, eager)
    assert torch.equal(compiled.nets.actor_params, actor) and compiled.nets.steps[0] == 0
    assert bool((compiled.nets.actor_grads == 0.5).all())


def test_a_non_finite_compiled_step_touches_nothing():
    compiled, _ = pair(hidden_sizes=[16])
    before = [compiled.nets.params.clone(), compiled.nets.exp_avg.clone(), list(compiled.nets.steps)]
    penalty = torch.zeros(compiled.nets.segment)
    penalty[3] = float("nan")
    _, ok = compiled.nets.train_step(batch(0, 64, compiled), 0.2, 0.0, None, penalty)
    assert not ok
    assert torch.equal(compiled.nets.params, before[0]) and torch.equal(compiled.nets.exp_avg, before[1])
    assert compiled.nets.steps == before[2]


def test_compiled_rollout_outputs_equal_the_modules():
    compiled, eager = pair(hidden_sizes=[32, 32])
    obs = np.random.default_rng(0).normal(size=(8, OBS)).astype(np.float32)
    torch.manual_seed(5)
    fast = compiled._policy_step(obs)
    torch.manual_seed(5)
    slow = eager._policy_step(obs)  # the modules: actor.mean, randn_like, log_prob, both critics
    for a, b in zip(fast, slow):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
    for a, b in zip(compiled._values(obs), eager._values(obs)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)


def test_the_packed_policy_step_is_the_same_draw_compiled_and_eager():
    compiled, eager = pair(hidden_sizes=[32, 32])
    obs = torch.from_numpy(np.random.default_rng(1).normal(size=(5, OBS)).astype(np.float32))
    torch.manual_seed(7)
    fast = compiled.nets.policy_step(obs)
    torch.manual_seed(7)
    slow = eager.nets.policy_step(obs)  # FlatNetworks' eager batched pass
    assert fast.shape == slow.shape == (5, 2 * ACT + 3)
    torch.testing.assert_close(fast, slow, rtol=1e-5, atol=1e-5)
    act, mean, logp, v_r, v_c = unpack_policy_step(fast, ACT)
    torch.testing.assert_close(logp, compiled.actor.log_prob(obs, act), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(v_c, compiled.cost_critic(obs), rtol=1e-5, atol=1e-6)
    assert not torch.equal(act, mean)  # sampled, not the mean


def _activate(values: torch.Tensor, code: int) -> torch.Tensor:
    """The compiled forward's hidden activation of ``values`` (identity layers around it)."""
    eye = [torch.ones(3, 1, 1), torch.ones(3, 1, 1)]
    return compiled_step_kernel("auto").forward(eye, [torch.zeros(3, 1, 1)] * 2, values[:, None], code)[0, :, 0]


def test_the_rational_tanh_is_tanh_to_a_few_float_ulps():
    x = torch.linspace(-12.0, 12.0, 400_001)
    got = _activate(x, 2).double()
    want = torch.tanh(x.double())
    ulp = torch.from_numpy(np.spacing(np.abs(want.float().numpy())).astype(np.float64))
    assert ((got - want).abs() / ulp).max() <= 8  # 6.1 measured; MKL's own tanh (code 1): 0.5
    assert ((got - want).abs() / ulp).mean() < 1.0
    assert got.abs().max() <= 1.0 and bool((got[x >= 9] == 1.0).all())
    special = _activate(torch.tensor([float("nan"), float("inf"), -float("inf"), 0.0]), 2)
    assert torch.isnan(special[0]) and special[1:].tolist() == [1.0, -1.0, 0.0]


def test_the_rational_tanh_gives_the_same_bits_in_each_of_its_loops():
    # the activation runs over the three networks' rows at once (3 x rows values) and _activate
    # returns the first network's: 4003 rows (12,009 values) go through the widest loop the CPU
    # has (16 lanes with AVX-512, 8 with AVX2) but for the last few; three rows (9 values: the
    # first network's 3 among the first 8) through the 8-lane loop on either CPU; two rows (6
    # values: the first 4) through the 4-lane SSE loop; one row (3 values) through the scalar tail
    x = torch.randn(4003, generator=torch.Generator().manual_seed(0)) * 4
    x[:6] = torch.tensor([0.0, -0.0, 9.5, -12.0, 1e-30, 8.999])  # clamps, signed zero, a tiny value
    whole = _activate(x, 2)
    eight_lanes = torch.cat([_activate(x[i:i + 3].clone(), 2) for i in range(0, 63, 3)])
    four_lanes = torch.cat([_activate(x[i:i + 2].clone(), 2) for i in range(0, 64, 2)])
    scalar = torch.cat([_activate(x[i:i + 1].clone(), 2) for i in range(64)])
    assert torch.equal(whole[:63], eight_lanes) and torch.equal(whole[:64], four_lanes)
    assert torch.equal(whole[:64], scalar)
    assert torch.equal(whole[3999:], _activate(x[3999:].clone(), 2))


def test_the_rational_tanh_trains_like_atens_to_float_tolerance():
    rational = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True, hidden_sizes=[32, 32])
    aten = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True, hidden_sizes=[32, 32],
                           compiled_tanh="aten")
    assert (rational.nets._activation_code, aten.nets._activation_code) == (2, 1)
    for i in range(10):
        mb = batch(i, 64, aten)
        out_r, _ = rational.nets.train_step(mb, 0.2, 0.0, None, None)
        out_a, _ = aten.nets.train_step(mb, 0.2, 0.0, None, None)
        torch.testing.assert_close(out_r, out_a, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(rational.nets.params, aten.nets.params, rtol=1e-4, atol=1e-5)
    assert not torch.equal(rational.nets.params, aten.nets.params)  # another rounding, not the same bits
    with pytest.raises(ValueError, match="algo.compiled_tanh='mkl': allowed: rational, aten"):
        PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), compiled_tanh="mkl")


@pytest.mark.parametrize("path", [0, 1, 2], ids=["loops", "avx2-8x8", "avx512-16x16"])
def test_every_transpose_path_gives_torchs_bytes(path):
    kernel = compiled_step_kernel("auto")
    g = torch.Generator().manual_seed(path)
    try:
        kernel.transpose_by(torch.ones(1, 1), path)
    except RuntimeError as err:
        pytest.skip(str(err).splitlines()[0])
    # the minibatch step's shapes (256-row gradients, 128-wide weights), every edge past the 16-
    # and 8-blocks, one row or column, and rows strided past their width (a view's columns)
    for rows, cols in [(256, 128), (128, 27), (8, 256), (64, 64), (37, 53), (15, 17), (33, 8), (1, 5), (5, 1)]:
        wide = torch.randn(rows, cols + 7, generator=g)
        for src in (wide[:, :cols].contiguous(), wide[:, 3:3 + cols]):
            out = kernel.transpose_by(src, path)
            assert out.shape == (cols, rows) and torch.equal(out, src.T.contiguous()), (rows, cols)


@pytest.mark.parametrize("path", [1, 2])
def test_the_step_loops_give_the_plain_loops_bits_at_every_vector_width(path):
    kernel = compiled_step_kernel("auto")
    g = torch.Generator().manual_seed(path)
    constants = [3e-4, 1e-8, 0.37, 1e-3, 0.1, 0.001]  # step size, eps, clip scale, L2, 1 - betas
    try:
        kernel.elementwise_by(path, *(torch.zeros(1) for _ in range(5)), constants)
    except RuntimeError as err:
        pytest.skip(str(err).splitlines()[0])
    # Ant's and Continual World's rows of the flat buffer, a hidden layer's output, the edges past
    # the 16- and 8-lane blocks, one element; the moments' second one positive, as Adam's is
    for n in (6480, 24576, 16, 37, 1):
        inputs = [torch.randn(n, generator=g), torch.rand(n, generator=g) * 2 - 1, torch.randn(n, generator=g),
                  torch.randn(n, generator=g) * 0.1, torch.rand(n, generator=g) * 0.01]
        plain, wide = [t.clone() for t in inputs], [t.clone() for t in inputs]
        kernel.elementwise_by(0, *plain, constants)
        kernel.elementwise_by(path, *wide, constants)
        assert all(torch.equal(a, b) for a, b in zip(plain, wide)), n
        assert not torch.equal(plain[2], inputs[2]) and not torch.equal(plain[0], inputs[0])  # both loops ran


@pytest.mark.parametrize("obs,hidden,rows", [
    (53, [128, 128], 64),  # Continual World CF-EWC's networks
    (53, [32, 32], 128),   # Continual World PPO's
    (17, [64, 64], 37),    # a partial minibatch; sizes no multiple of the transposes' 16-blocks
    (5, [8], 1),           # one row
])
def test_the_brgemm_products_train_like_atens_to_float_tolerance(obs, hidden, rows):
    def learner(matmul):
        return PPO.from_config(obs, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True,
                               hidden_sizes=hidden, critic_lr=1e-3, compiled_matmul=matmul)

    brgemm, aten = learner("brgemm"), learner("aten")
    assert (brgemm.nets._matmul_code, aten.nets._matmul_code) == (1, 0)
    g = torch.Generator().manual_seed(0)
    for i in range(10):
        mb = {"obs": torch.randn(rows, obs, generator=g), "act": torch.randn(rows, ACT, generator=g),
              "adv": torch.randn(rows, generator=g), "ret_r": torch.randn(rows, generator=g),
              "ret_c": torch.randn(rows, generator=g)}
        with torch.no_grad():
            mb["logp"] = aten.actor.log_prob(mb["obs"], mb["act"]) + 0.3 * torch.randn(rows, generator=g)
        extra = {k: v[: rows // 2 + 1] + 0.5 for k, v in mb.items()}  # a mechanism's extra rows
        if i % 3 == 2:  # a trust-region base's critics-only step
            out_b, ok_b = brgemm.nets.critic_step(mb)
            out_a, ok_a = aten.nets.critic_step(mb)
        else:
            out_b, ok_b = brgemm.nets.train_step(mb, 0.2, 0.0, extra if i % 3 else None, None)
            out_a, ok_a = aten.nets.train_step(mb, 0.2, 0.0, extra if i % 3 else None, None)
        assert ok_b and ok_a
        torch.testing.assert_close(out_b, out_a, rtol=1e-4, atol=1e-5)
    for name in ("params", "exp_avg", "exp_avg_sq"):
        torch.testing.assert_close(getattr(brgemm.nets, name), getattr(aten.nets, name), rtol=1e-4, atol=2e-6)
    assert brgemm.nets.steps == aten.nets.steps
    if hidden == [128, 128]:
        assert not torch.equal(brgemm.nets.params, aten.nets.params)  # another rounding, not the same bits


@pytest.mark.parametrize("kw,rows", [({"hidden_sizes": [128, 128]}, 20000),
                                     ({"hidden_sizes": [32, 32], "compiled_tanh": "aten"}, 300),
                                     ({"hidden_sizes": [16, 8, 8], "activation": "relu"}, 77)])
def test_the_kl_checks_compiled_actor_means_are_the_modules_to_float_tolerance(kw, rows):
    compiled, eager = pair(**kw)
    with torch.no_grad():  # an actor that has moved: outputs of order one, not the init's near-zero
        for p in compiled.actor.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())))
    obs = torch.randn(rows, OBS, generator=torch.Generator().manual_seed(1))
    means = compiled.nets.actor_means(obs)
    with torch.no_grad():
        reference = compiled.actor.mean(obs)
    assert means.shape == (rows, ACT) and reference.abs().mean() > 0.1
    torch.testing.assert_close(means, reference, rtol=1e-5, atol=1e-5)
    assert eager.nets.actor_means(obs) is None  # the eager learner's KL check reads the module
    aten = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), compile=True, compiled_matmul="aten")
    assert aten.nets.actor_means(obs) is None  # ... and so does the previous rounding's


def _moved(learner):
    with torch.no_grad():  # a learner that has moved: outputs of order one, not the init's near-zero
        for p in learner.nets.params.split(learner.nets.segment):
            p.add_(0.3 * torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())))
    return learner


@pytest.mark.parametrize("obs,hidden,rows,activation", [
    (27, [32, 32], 1, "tanh"),     # Damaged Ant's networks, one copy
    (17, [64, 64], 1, "tanh"),     # HalfCheetah's
    (53, [32, 32], 8, "tanh"),     # Continual World PPO's, 8 copies
    (53, [128, 128], 7, "tanh"),   # CF-EWC's; rows no multiple of the loops' four
    (9, [28, 5], 3, "relu"),       # widths no multiple of 8 or 16 (the 16-, 8-, 4- and 1-lane loops)
])
def test_rollout_inferences_plain_loops_are_atens_products_to_float_tolerance(obs, hidden, rows, activation):
    def learner(matmul):
        return _moved(PPO.from_config(obs, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True,
                                      hidden_sizes=hidden, activation=activation, compiled_matmul=matmul))

    loops, aten = learner("brgemm"), learner("aten")
    x = torch.randn(rows, obs, generator=torch.Generator().manual_seed(2))
    torch.manual_seed(9)
    fast = loops.nets.policy_step(x)
    torch.manual_seed(9)
    reference = aten.nets.policy_step(x)  # ATen's batched products (MKL's rounding)
    assert reference[:, ACT:2 * ACT].abs().mean() > 0.1
    torch.testing.assert_close(fast, reference, rtol=1e-5, atol=1e-5)
    # the same draws, the same log-probabilities: only the products' rounding differs
    torch.testing.assert_close(fast[:, 2 * ACT], reference[:, 2 * ACT], rtol=0, atol=0)


def test_rollout_inferences_plain_loops_sum_each_output_in_input_order():
    """The loops' rounding, bit for bit: each output starts at its bias and adds x[i] * W[o, i]
    in input order (float32 multiplies and adds, one rounding each), whatever the vector width
    that computes it; widths 28 and 5 exercise the 16-, 8-, 4- and 1-lane loops (on a CPU
    without AVX-512, the 8-lane loop three times)."""
    learner = _moved(PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True,
                                     hidden_sizes=[28, 5], activation="relu"))
    x = torch.randn(6, OBS, generator=torch.Generator().manual_seed(4))
    out = learner.nets.policy_step(x)
    expected = []
    for net in range(3):  # actor, reward critic, cost critic
        h = x.numpy()
        for layer, (W, b) in enumerate(learner.nets.layers):
            w, bias = W[net].numpy(), b[net, 0].numpy()
            y = np.repeat(bias[None], len(h), 0)
            for i in range(w.shape[1]):
                y = (y + h[:, i:i + 1] * w[:, i]).astype(np.float32)
            h = np.maximum(y, 0) if layer + 1 < len(learner.nets.layers) else y
        expected.append(h)
    np.testing.assert_array_equal(out[:, ACT:2 * ACT].numpy(), expected[0])
    np.testing.assert_array_equal(out[:, 2 * ACT + 1].numpy(), expected[1][:, 0])
    np.testing.assert_array_equal(out[:, 2 * ACT + 2].numpy(), expected[2][:, 0])


def test_rollout_inferences_loops_refuse_observations_of_the_wrong_shape():
    learner = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True)
    for bad in (torch.randn(2, OBS + 1), torch.randn(OBS), torch.randn(2, OBS, dtype=torch.float64)):
        with pytest.raises(RuntimeError, match="policy_step: observations must be a contiguous float"):
            learner.nets.policy_step(bad)


def _sum_of_squares_in_lanes(g: np.ndarray, lanes: int = 16) -> float:
    """The compiled step's gradient-norm sum: entry j into partial sum j mod 16 in index order
    (float64), then the partial sums added pairwise: 0 += 8, 1 += 9, ..., then 0 += 4, ..."""
    acc = [0.0] * lanes
    for j, x in enumerate(g.astype(np.float64)):
        acc[j % lanes] += x * x
    width = lanes // 2
    while width:
        for k in range(width):
            acc[k] += acc[k + width]
        width //= 2
    return acc[0]


@pytest.mark.parametrize("n", [1, 5, 16, 17, 100, 4099])
def test_the_gradient_norms_sum_of_squares_runs_in_sixteen_lanes_bit_for_bit(n):
    kernel = compiled_step_kernel("auto")
    g = (torch.randn(n, generator=torch.Generator().manual_seed(n)) * torch.logspace(-6, 3, n)).float()
    got = kernel.sum_of_squares(g)
    assert got == _sum_of_squares_in_lanes(g.numpy())  # whatever vector width computed it
    x = g.double().numpy()
    assert got == pytest.approx(math.fsum(x * x), rel=1e-14)
    if n > 16:  # a sequential sum (the order before 2026-12-25) rounds otherwise at these n
        sequential = 0.0
        for v in x:
            sequential += v * v
        assert sequential != got


def test_the_gradient_norms_sum_of_squares_sees_every_non_finite_entry():
    kernel = compiled_step_kernel("auto")
    for bad in (float("nan"), float("inf"), -float("inf")):
        for where in (0, 7, 16, 38):
            g = torch.ones(39)
            g[where] = bad
            assert not math.isfinite(kernel.sum_of_squares(g))
    with pytest.raises(RuntimeError, match="sum_of_squares: a contiguous float tensor"):
        kernel.sum_of_squares(torch.ones(8, dtype=torch.float64))


def test_bad_compiled_matmul_values_are_refused():
    with pytest.raises(ValueError, match="algo.compiled_matmul='mkl': allowed: brgemm, aten"):
        PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), compiled_matmul="mkl")


def test_without_a_compiler_the_eager_step_runs_after_one_warning_line(tmp_path):
    code = ("import logging; logging.basicConfig(); import numpy as np; "
            "from safecrl.algos.ppo import PPO; "
            "a = PPO.from_config(3, 2, -np.ones(2), np.ones(2), compile='auto'); "
            "b = PPO.from_config(3, 2, -np.ones(2), np.ones(2), compile=True); "
            "print('compiled', a.nets.compiled, b.nets.compiled)")
    # no build yet (an empty extension folder) and no compiler to make one; a build already there
    # would load without a compiler, which is what a prebuilt image relies on
    env = {**os.environ, "CXX": str(tmp_path / "no-such-c++"), "SAFECRL_EXTENSION_DIR": str(tmp_path / "ext")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "compiled False False" in out.stdout
    warnings = [line for line in out.stderr.splitlines() if "compiled update step is unavailable" in line]
    assert len(warnings) == 1 and "no C++ compiler" in warnings[0]


def test_bad_compile_values_are_refused():
    with pytest.raises(ValueError, match="algo.compile='fast': allowed: auto, true, false"):
        PPO.from_config(3, 2, -np.ones(2), np.ones(2), compile="fast")


def test_a_compiled_learner_copies_and_round_trips_its_state():
    compiled, _ = pair(hidden_sizes=[16])
    compiled.nets.train_step(batch(0, 64, compiled), 0.2)
    clone = copy.deepcopy(compiled)  # nothing unpicklable hangs off the learner
    assert clone.nets.compiled
    torch.testing.assert_close(clone.nets.params, compiled.nets.params)
    # the copy's steps move its own buffers (its bound step is its own), never the original's
    before = compiled.nets.params.clone()
    clone.nets.train_step(batch(1, 64, clone), 0.2)
    assert torch.equal(compiled.nets.params, before) and not torch.equal(clone.nets.params, before)
    assert clone.nets._minibatch_step is not compiled.nets._minibatch_step


def test_the_build_is_keyed_by_what_makes_two_builds_differ_and_loads_without_writing(monkeypatch):
    import sys

    from safecrl.algos import compiled

    key = compiled.extension_key()
    assert key == compiled.extension_key()  # stable
    monkeypatch.setattr(sys, "prefix", sys.prefix + "-another-venv")
    assert compiled.extension_key() != key  # another environment: another folder, no mutual rebuilds
    monkeypatch.undo()
    folder = compiled.extension_dir()
    assert folder.name == f"safecrl_fused_step_{key}" and (folder / f"{folder.name}.so").exists()
    before = {p: p.stat().st_mtime_ns for p in folder.rglob("*")}
    assert compiled._load_built(folder) is not None
    assert {p: p.stat().st_mtime_ns for p in folder.rglob("*")} == before  # no lock file, nothing touched


@pytest.mark.parametrize("kw,learning,copies", [
    ({}, True, 1),                                   # the paper's protocol: the normaliser updated, clipped at 5
    ({"obs_clip": None}, True, 1),                   # not clipped
    ({"obs_clip": 0.5}, True, 1),                    # the clip binds often
    ({"obs_normalize": False}, True, 1),             # the observation only cast
    ({}, False, 1),                                  # a look without learning: statistics untouched
    ({}, True, 7),                                   # several copies, a last row of 6 stepping
    ({"obs_clip": 0.5}, True, 3),
    ({}, False, 7),
])
def test_the_compiled_rollout_step_writes_the_calls_values_bit_for_bit(kw, learning, copies, monkeypatch):
    """The compiled rollout step against the calls it replaces (normalise, policy step, buffer
    writes) on a real MuJoCo env across episode ends: every buffer array and the normaliser's
    statistics identical to the bit, as many torch draws."""
    import gymnasium as gym

    from safecrl.algos.fused import FlatNetworks
    from safecrl.envs.vector import TaskVectorEnv

    def learner():
        agent = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True,
                                hidden_sizes=[32, 32], **kw)
        vec = TaskVectorEnv(lambda task: gym.make("Hopper-v5", max_episode_steps=60), num_envs=copies, seed=4)
        vec.set_task("hop")
        agent.collect(vec, 150)  # statistics away from their start
        return agent, vec

    fast, fast_env = learner()
    slow, slow_env = learner()
    torch.manual_seed(11)
    buf_fast, episodes_fast = fast.collect(fast_env, 300, learning=learning)
    rng_fast = torch.get_rng_state()
    assert fast.nets.rollout_stepper(fast_env.obs, buf_fast, None, False) is not None  # it applied here
    monkeypatch.setattr(FlatNetworks, "rollout_stepper", lambda *args: None)
    torch.manual_seed(11)
    buf_slow, episodes_slow = slow.collect(slow_env, 300, learning=learning)
    assert torch.equal(rng_fast, torch.get_rng_state())
    assert len(episodes_fast) == len(episodes_slow) >= 4
    assert [e for _, e in episodes_fast] == [e for _, e in episodes_slow]
    for name in ("obs", "raw_obs", "act", "act_mean", "logp", "value_r", "value_c", "reward", "done", "valid"):
        assert np.array_equal(getattr(buf_fast, name), getattr(buf_slow, name)), name
    if fast.normalizer is not None:
        for name in ("mean", "var", "count"):
            assert np.array_equal(getattr(fast.normalizer, name), getattr(slow.normalizer, name)), name
        assert fast.normalizer.count == 150 + (300 if learning else 0)


def test_the_compiled_rollout_step_applies_where_it_computes_the_same():
    from safecrl.algos.buffer import RolloutBuffer

    agent = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True)
    stepper = agent.nets.rollout_stepper
    one, two = RolloutBuffer(4, 1, OBS, ACT), RolloutBuffer(4, 2, OBS, ACT)
    assert stepper(np.zeros((1, OBS)), one, agent.normalizer, True) is not None
    assert stepper(np.zeros((2, OBS)), two, agent.normalizer, True) is not None
    assert stepper(np.zeros((2, OBS)), one, agent.normalizer, True) is None  # not the buffer's copies
    assert stepper(np.zeros((1, OBS + 1)), one, agent.normalizer, True) is None  # nor its observations' size
    assert stepper(np.zeros((1, OBS), np.float32), one, agent.normalizer, True) is None
    assert stepper(np.zeros((2, 1)), RolloutBuffer(4, 2, 1, ACT), agent.normalizer, True) is None  # NumPy's pairwise sum
    eager = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=False)
    assert eager.nets.rollout_stepper(np.zeros((1, OBS)), one, eager.normalizer, True) is None


def test_a_vector_env_that_replaces_its_observation_array_gets_the_calls_from_then_on(monkeypatch):
    """The stepper reads the env's observation array in place; an env that rebinds it mid-rollout
    gets the Python calls from that step on, with the normaliser's count carried over: the same
    buffer and statistics as the calls throughout."""
    import gymnasium as gym

    from safecrl.algos.fused import FlatNetworks
    from safecrl.envs.vector import TaskVectorEnv

    class Rebinding(TaskVectorEnv):
        def step(self, actions):
            out = super().step(actions)
            self.steps = getattr(self, "steps", 0) + 1
            if self.steps == 40:
                self.obs = self.obs.copy()
            return out

    def run():
        agent = PPO.from_config(OBS, ACT, -np.ones(ACT), np.ones(ACT), seed=3, compile=True, hidden_sizes=[16])
        vec = Rebinding(lambda task: gym.make("Hopper-v5", max_episode_steps=60), num_envs=1, seed=4)
        vec.set_task("hop")
        torch.manual_seed(2)
        return agent, agent.collect(vec, 100)[0]

    fast, buf_fast = run()
    monkeypatch.setattr(FlatNetworks, "rollout_stepper", lambda *args: None)
    slow, buf_slow = run()
    for name in ("obs", "act", "logp", "value_r"):
        assert np.array_equal(getattr(buf_fast, name), getattr(buf_slow, name)), name
    assert fast.normalizer.count == slow.normalizer.count == 100
    assert np.array_equal(fast.normalizer.var, slow.normalizer.var)
