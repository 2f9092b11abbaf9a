"""all_finite: np.isfinite(x).all()'s verdict on every array the rollout checks, cheaper."""

import numpy as np
import pytest

from safecrl.finite import all_finite


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.float16])
def test_all_finite_is_numpys_verdict(dtype):
    rng = np.random.default_rng(0)
    for trial in range(400):
        shape = [(1,), (27,), (8, 39), (0,), (3, 1, 5), ()][trial % 6]
        scale = float(np.finfo(dtype).max) ** rng.uniform(-0.8, 0.8)  # huge to tiny, in range
        x = np.asarray(rng.normal(size=shape) * scale, dtype=dtype)
        if x.size and trial % 3:
            x.reshape(-1)[rng.integers(x.size)] = rng.choice([np.inf, -np.inf, np.nan])
        if trial % 5 == 0 and x.ndim == 2:
            x = x[:, ::2]  # not contiguous
        assert all_finite(x) is bool(np.isfinite(x).all()), (x, trial)


def test_all_finite_sees_one_bad_entry_among_huge_and_tiny_ones():
    x = np.array([1e308, -1e308, 1e-320, 0.0, -0.0])
    assert all_finite(x)  # finite extremes: the products are zeros, no overflow
    for bad in (np.inf, -np.inf, np.nan):
        y = x.copy()
        y[2] = bad
        assert not all_finite(y)


def test_integer_and_boolean_arrays_are_finite():
    assert all_finite(np.arange(5)) and all_finite(np.zeros(3, dtype=bool))
    assert not all_finite(np.array([1 + 1j, complex(np.nan, 0)]))


def test_a_non_finite_entry_raises_no_floating_point_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not all_finite(np.array([1.0, np.inf, 2.0]))
        assert not all_finite(np.full((2, 3), np.nan, dtype=np.float32))
