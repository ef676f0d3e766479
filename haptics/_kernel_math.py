"""Small scalar helpers shared by the compiled kernels (numba, cached on disk).

Python's `min`/`max` are spelled out so a NaN argument behaves in a kernel as it does in the
Python the kernels replaced: `py_max(a, b)` is a unless b > a, so a NaN first stays and a NaN
second is passed over (numba's own min/max follow C, not Python)."""
from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def py_max(a, b):
    """Python's max(a, b): a unless b > a."""
    return b if b > a else a


@njit(cache=True)
def py_min(a, b):
    """Python's min(a, b): a unless b < a."""
    return b if b < a else a


@njit(cache=True)
def all_finite(a):
    """Whether every entry of the vector a is finite."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True


@njit(cache=True)
def norm3(x, y, z):
    """The length of the 3-vector (x, y, z)."""
    return math.sqrt(x * x + y * y + z * z)
