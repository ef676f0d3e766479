"""`Admittance.step` in one compiled call (numba, cached on disk).

Imported by `haptics.Admittance` on construction, so importing `haptics` does not load numba.
The step buffer xw is the state x (n) then the held masked wrench w (6); the step matrix is
[[Ad, Bd], [C, D]], (n + 6, n + 6).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, types

OK, NOT_FINITE, NOT_SIX = 0, -1, -2  # what the step returns (`Admittance.step` binds them)

_IN = types.Array(types.float64, 1, "A", readonly=True)  # the wrench: any 1-D float64 array, else a TypeError


@njit(types.int64(_IN, types.Array(types.float64, 1, "A"), types.Array(types.float64, 2, "A", readonly=True),
                  _IN, types.float64[::1]), cache=True)
def admittance_step(wrench, xw, step_matrix, mask, out):
    """[x'; out] = step_matrix @ [x; mask * wrench], x' written back into xw: OK, or (nothing
    touched) NOT_SIX for a wrench of another length, NOT_FINITE for a NaN/inf on any axis."""
    if wrench.shape[0] != 6:
        return NOT_SIX
    for i in range(6):
        if not math.isfinite(wrench[i]):
            return NOT_FINITE
    size = xw.shape[0]
    n = size - 6
    for i in range(6):
        xw[n + i] = mask[i] * wrench[i]
    for i in range(6):
        row = n + i
        acc = 0.0
        for j in range(size):
            acc += step_matrix[row, j] * xw[j]
        out[i] = acc
    if n:
        new = np.empty(n)
        for i in range(n):
            acc = 0.0
            for j in range(size):
                acc += step_matrix[i, j] * xw[j]
            new[i] = acc
        for i in range(n):
            xw[i] = new[i]
    return OK


def warm(xw: np.ndarray, step_matrix: np.ndarray, mask: np.ndarray) -> None:
    """Compile (or load numba's disk cache) for the loop's argument types, on a copy of the state."""
    admittance_step(np.zeros(6), xw.copy(), step_matrix, mask, np.empty(6))
