"""Small compiled calls (numba, cached on disk) for the haptic loop's glue and its passivity observers.

Imported by `haptics.HapticLoop` and `haptics.PassivityObserver` on construction, so importing
`haptics` does not load numba. The arithmetic is the float math it replaces, operation for operation.
"""
from __future__ import annotations


import numpy as np
from numba import njit

from ._kernel_math import all_finite, rotation_into  # noqa: F401 (the loop's, from here)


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
