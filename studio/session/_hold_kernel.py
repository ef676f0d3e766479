"""`OrientationHold.step`'s angular command in one compiled call (numba, cached on disk).

Imported by `studio.session.runtime.OrientationHold` on construction, so importing `studio` does not
load numba. Parameters `h` (9): target quaternion wxyz (4), gain 1/time constant, free-axis mode
(0: every rotation held, 1: none held, 2: no hold about the flange axis that follows), that axis in
the flange frame (3).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, types

MODE_HELD, MODE_FREE, MODE_FREE_AXIS = 0, 1, 2
HELD, NO_ROTATION, NOT_FOUR = 0, -1, -2  # what hold_step returns
_IN = types.Array(types.float64, 1, "A", readonly=True)  # the quaternion: any 1-D float64 array, else a TypeError


@njit(types.int64(types.float64[::1], _IN, types.float64[::1]), cache=True)
def hold_step(out, quat, h):
    """Write the angular command into out[3:6] for the flange quaternion `quat`: HELD, or (out
    untouched) NOT_FOUR for a quaternion of another length, NO_ROTATION if the free-axis mode needs
    a rotation and the quaternion has none (NaN/inf or zero norm)."""
    if quat.shape[0] != 4:
        return NOT_FOUR
    mode = h[5]
    if mode == MODE_FREE:
        out[3], out[4], out[5] = 0.0, 0.0, 0.0
        return HELD
    tw, tx, ty, tz = h[0], h[1], h[2], h[3]
    cw, cx, cy, cz = quat[0], quat[1], quat[2], quat[3]
    # q_err = q_target * conj(q_current): the rotation still to go, base axes
    ew = tw * cw + tx * cx + ty * cy + tz * cz
    ex = -tw * cx + tx * cw - ty * cz + tz * cy
    ey = -tw * cy + tx * cz + ty * cw - tz * cx
    ez = -tw * cz - tx * cy + ty * cx + tz * cw
    k = 2.0 * h[4] * (1.0 if ew >= 0 else -1.0)
    w0, w1, w2 = k * ex, k * ey, k * ez
    if mode == MODE_HELD:
        out[3], out[4], out[5] = w0, w1, w2
        return HELD
    norm = math.sqrt(cw * cw + cx * cx + cy * cy + cz * cz)
    if not (math.isfinite(norm) and norm >= 1e-9):
        return NO_ROTATION
    # the free axis in base axes: rotation(normalised quaternion) @ free, as rotation_rows computes it
    w, x, y, z = cw / norm, cx / norm, cy / norm, cz / norm
    scale = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * scale, x * scale, y * scale, z * scale
    f0, f1, f2 = h[6], h[7], h[8]
    a0 = (1 - 2 * (y * y + z * z)) * f0 + (2 * (x * y - w * z)) * f1 + (2 * (x * z + w * y)) * f2
    a1 = (2 * (x * y + w * z)) * f0 + (1 - 2 * (x * x + z * z)) * f1 + (2 * (y * z - w * x)) * f2
    a2 = (2 * (x * z - w * y)) * f0 + (2 * (y * z + w * x)) * f1 + (1 - 2 * (x * x + y * y)) * f2
    along = w0 * a0 + w1 * a1 + w2 * a2
    out[3], out[4], out[5] = w0 - along * a0, w1 - along * a1, w2 - along * a2
    return HELD


def warm(h: np.ndarray) -> None:
    """Compile (or load numba's disk cache) for the loop's argument types."""
    hold_step(np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0]), h)
