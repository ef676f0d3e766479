"""Small compiled calls (numba, cached on disk) for the haptic loop's glue and its passivity observers.

Imported by `haptics.HapticLoop` and `haptics.PassivityObserver` on construction, so importing
`haptics` does not load numba. The arithmetic is the float math it replaces, operation for operation.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kernel_math import all_finite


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


@njit(cache=True)
def dot(f, v):
    """f . v for vectors of one length, summed in order."""
    acc = 0.0
    for i in range(f.shape[0]):
        acc += f[i] * v[i]
    return acc


def warm() -> None:
    """Compile (or load numba's disk cache) for the loop's argument types."""
    six, three = np.zeros(6), np.zeros(3)
    rotation_into(np.array([1.0, 0.0, 0.0, 0.0]), np.empty((3, 3)))
    all_finite(six)
    dot(three, three)
