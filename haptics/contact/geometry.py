"""Small geometry for contact rendering: input checks that name the field, a 3-vector cross product,
and the layout size of the compiled kernels' tool buffer (the per-tick math is in `_kernels`)."""
from __future__ import annotations

import math

import numpy as np

EPS = 1e-12
TOOL_LEN = 13  # the kernels' tool buffer: position, velocity, roller axis, has a roller, lever (see `_kernels`)


def vec(value, n: int, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: must be {n} finite numbers")
    return arr


def unit(value, field: str) -> np.ndarray:
    v = vec(value, 3, field)
    norm = np.linalg.norm(v)
    if norm < 1e-9:
        raise ValueError(f"{field}: must be a non-zero vector")
    return v / norm


def positive(value: float, field: str, allow_zero: bool = False) -> float:
    x = float(value)
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise ValueError(f"{field}: must be {'>= 0' if allow_zero else '> 0'}")
    return x


def cross(a, b) -> np.ndarray:
    """3-vector cross product; numpy's general `np.cross` costs tens of microseconds per call."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
