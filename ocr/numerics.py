"""Numerical helpers shared across layers."""

from __future__ import annotations

from math import isfinite

import numpy as np

__all__ = ["all_finite"]

_SMALL = 300  # entries up to which pure-Python float sums beat numpy's dispatch


def all_finite(*arrays: np.ndarray) -> bool:
    """Whether every entry of every array is finite, exactly, and cheaply for arm-sized arrays.

    A sum of Python floats is finite only if every term is (inf and NaN propagate), so for small
    arrays a finite sum settles it without numpy's per-call overhead; a sum that is not finite
    (a non-finite entry, or an overflow of finite ones) falls back to ``numpy.isfinite``. Pure
    Python floats raise no floating-point warnings.

    Args:
        arrays: Float arrays of any shapes.
    """
    if sum(a.size for a in arrays) <= _SMALL:
        total = 0.0
        for a in arrays:
            total += sum(a.ravel().tolist())
        if isfinite(total):
            return True
    return all(bool(np.isfinite(a).all()) for a in arrays)
