"""Small helpers shared by the compiled kernels (numba, cached on disk): Python's min/max, the
finiteness test, norm3, and a quaternion's rotation as `rotation_rows` computes it.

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


@njit(cache=True)
def rotation_into(quat, out):
    """out (3, 3) = the rotation of the quaternion wxyz (normalised first), as
    `haptics.robot.rotations.rotation_rows` computes it (unchecked: a NaN goes through). False (out
    untouched) for a zero quaternion, whose normalisation divides by zero."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if norm == 0.0:
        return False
    scale = 1.0 / norm
    w, x, y, z = w * scale, x * scale, y * scale, z * scale
    out[0, 0], out[0, 1], out[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    out[1, 0], out[1, 1], out[1, 2] = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    out[2, 0], out[2, 1], out[2, 2] = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return True
