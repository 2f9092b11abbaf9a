"""``all_finite(x)``: ``bool(np.isfinite(x).all())`` at under half its cost on the small arrays
checked every env step (an observation, a step's rewards and costs): ~0.6 against ~1.5-2 µs per
call, where the finite checks of each env step were ~3% of a one-copy Ant run. The dot product of x with
zeros is 0 when every entry is finite and NaN as soon as one is not (inf * 0 and NaN * 0 are
NaN), in any summation order. ``np.vdot`` flattens its operands and, unlike ``dot``, raises no
floating-point warning on the NaN. Imports nothing of safecrl: the envs and the learners use it."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

_ZEROS: dict[tuple[int, np.dtype], np.ndarray] = {}


def all_finite(x: ArrayLike) -> bool:
    """True when every entry of ``x`` (an array, or anything np.asarray takes) is finite;
    integers and booleans always are."""
    x = np.asarray(x)
    kind = x.dtype.kind
    if kind != "f":
        return True if kind in "biu" else bool(np.isfinite(x).all())
    key = (x.size, x.dtype)
    zeros = _ZEROS.get(key)
    if zeros is None:
        zeros = _ZEROS[key] = np.zeros(x.size, dtype=x.dtype)
        zeros.flags.writeable = False  # shared by every caller
    return bool(np.vdot(x, zeros) == 0)
