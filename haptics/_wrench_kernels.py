"""The per-sample F/T processing of `haptics.forces` in compiled calls (numba, cached on disk).

Imported by `WrenchProcessor`, `FirstOrderLowPass` and `ButterworthLowPass` on construction, so
importing `haptics` does not load numba. The arithmetic is the float math it replaces, operation
for operation (no fastmath): the same results to the last bit.

Layouts (float64 vectors, built by `haptics.forces`):
- processor `p` (16): bias (6), tool weight in base axes m g (3), tool centre of gravity in the
  sensor frame (3), saturation norm limits force, torque (2; inf: off), deadband widths (2).
- filter `fs`: kind (0 none, 1 first order, 2 Butterworth), primed (0/1), channels C, then
  first order: alpha, y (C);
  Butterworth: sections S, then per section (b0, b1, b2, a1, a2) (5 S), the unit-input steady
  state (zi0, zi1) per section (2 S), then the state z0 (C), z1 (C) per section (2 S C).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kernel_math import rotation_into

P_BIAS, P_WEIGHT, P_COM, P_SAT, P_DEADBAND, P_SIZE = 0, 6, 9, 12, 14, 16
F_KIND, F_PRIMED, F_CHANNELS, F_DATA = 0, 1, 2, 3
KIND_NONE, KIND_FIRST_ORDER, KIND_BUTTERWORTH = 0, 1, 2


def first_order_state(alpha: float, channels: int) -> np.ndarray:
    fs = np.zeros(F_DATA + 1 + channels)
    fs[F_KIND], fs[F_CHANNELS], fs[F_DATA] = KIND_FIRST_ORDER, channels, alpha
    return fs


def butterworth_state(sos: np.ndarray, zi_unit: np.ndarray, channels: int) -> np.ndarray:
    sections = len(sos)
    coeffs = np.concatenate([sos[:, :3], sos[:, 4:]], axis=1).reshape(-1)
    fs = np.zeros(F_DATA + 1 + 7 * sections + 2 * sections * channels)
    fs[F_KIND], fs[F_CHANNELS], fs[F_DATA] = KIND_BUTTERWORTH, channels, sections
    start = F_DATA + 1
    fs[start:start + 5 * sections] = coeffs
    fs[start + 5 * sections:start + 7 * sections] = np.asarray(zi_unit, dtype=float).reshape(-1)
    return fs


def no_filter_state() -> np.ndarray:
    fs = np.zeros(F_DATA)
    fs[F_CHANNELS] = 6
    return fs


def butterworth_z(fs: np.ndarray) -> np.ndarray:
    """The Butterworth state as a (S, 2, C) view of `fs`."""
    sections, channels = int(fs[F_DATA]), int(fs[F_CHANNELS])
    start = F_DATA + 1 + 7 * sections
    return fs[start:].reshape(sections, 2, channels)


@njit(cache=True)
def filter_apply(fs, y, n):
    """Filter y[0:n] in place, one sample (n = the filter's channels)."""
    kind = fs[F_KIND]
    if kind == KIND_FIRST_ORDER:
        state = F_DATA + 1
        if fs[F_PRIMED] == 0.0:  # start at the first sample instead of ramping up from zero
            for i in range(n):
                fs[state + i] = y[i]
            fs[F_PRIMED] = 1.0
        else:
            alpha = fs[F_DATA]
            for i in range(n):
                s = fs[state + i]
                s = s + alpha * (y[i] - s)
                fs[state + i] = s
                y[i] = s
    elif kind == KIND_BUTTERWORTH:
        sections = int(fs[F_DATA])
        coeffs = F_DATA + 1
        zi = coeffs + 5 * sections
        z = zi + 2 * sections
        if fs[F_PRIMED] == 0.0:  # the steady state for this constant input: no start-up transient
            for s in range(sections):
                zi0, zi1 = fs[zi + 2 * s], fs[zi + 2 * s + 1]
                z0, z1 = z + 2 * s * n, z + 2 * s * n + n
                for i in range(n):
                    fs[z0 + i] = zi0 * y[i]
                    fs[z1 + i] = zi1 * y[i]
            fs[F_PRIMED] = 1.0
        for s in range(sections):  # transposed direct form II, as scipy.signal.sosfilt
            c = coeffs + 5 * s
            b0, b1, b2, a1, a2 = fs[c], fs[c + 1], fs[c + 2], fs[c + 3], fs[c + 4]
            z0, z1 = z + 2 * s * n, z + 2 * s * n + n
            for i in range(n):
                yi = y[i]
                out = b0 * yi + fs[z0 + i]
                fs[z0 + i] = b1 * yi - a1 * out + fs[z1 + i]
                fs[z1 + i] = b2 * yi - a2 * out
                y[i] = out


@njit(cache=True)
def filter_step(x, fs, out):
    """One filter sample: out = filter(x)."""
    n = x.shape[0]
    for i in range(n):
        out[i] = x[i]
    filter_apply(fs, out, n)


@njit(cache=True)
def _clip_norm(v, start, limit):
    """Scale v[start:start + 3] down to norm `limit`; True if it was longer."""
    if limit == math.inf:
        return False
    x, y, z = v[start], v[start + 1], v[start + 2]
    norm = math.sqrt(x * x + y * y + z * z)
    if norm > limit:
        scale = limit / norm
        v[start], v[start + 1], v[start + 2] = x * scale, y * scale, z * scale
        return True
    return False


@njit(cache=True)
def _deadband(v, start, width):
    """v[start:start + 3] with its norm reduced by `width` (zero inside the band)."""
    if width <= 0.0:
        return
    x, y, z = v[start], v[start + 1], v[start + 2]
    norm = math.sqrt(x * x + y * y + z * z)
    scale = 0.0 if norm <= width else (1.0 - width / norm)
    v[start], v[start + 1], v[start + 2] = x * scale, y * scale, z * scale


@njit(cache=True)
def wrench_step(raw, r, p, fs, out):
    """One sample of `WrenchProcessor.step` into out (6,): -1 if raw has a NaN/inf (nothing is
    touched then), else 1 if saturation clipped the force or the torque, 0 if not."""
    for i in range(6):
        if not math.isfinite(raw[i]):
            return -1
    r00, r01, r02 = r[0, 0], r[0, 1], r[0, 2]
    r10, r11, r12 = r[1, 0], r[1, 1], r[1, 2]
    r20, r21, r22 = r[2, 0], r[2, 1], r[2, 2]
    f0, f1, f2 = raw[0] - p[0], raw[1] - p[1], raw[2] - p[2]
    t0, t1, t2 = raw[3] - p[3], raw[4] - p[4], raw[5] - p[5]
    gx, gy, gz = p[P_WEIGHT], p[P_WEIGHT + 1], p[P_WEIGHT + 2]
    wx = r00 * gx + r10 * gy + r20 * gz  # the tool's weight in the sensor frame
    wy = r01 * gx + r11 * gy + r21 * gz
    wz = r02 * gx + r12 * gy + r22 * gz
    cx, cy, cz = p[P_COM], p[P_COM + 1], p[P_COM + 2]  # minus the weight and its moment about the sensor
    f0, f1, f2 = f0 - wx, f1 - wy, f2 - wz
    t0, t1, t2 = t0 - (cy * wz - cz * wy), t1 - (cz * wx - cx * wz), t2 - (cx * wy - cy * wx)
    out[0] = r00 * f0 + r01 * f1 + r02 * f2  # sensor to base axes
    out[1] = r10 * f0 + r11 * f1 + r12 * f2
    out[2] = r20 * f0 + r21 * f1 + r22 * f2
    out[3] = r00 * t0 + r01 * t1 + r02 * t2
    out[4] = r10 * t0 + r11 * t1 + r12 * t2
    out[5] = r20 * t0 + r21 * t1 + r22 * t2
    clipped_force = _clip_norm(out, 0, p[P_SAT])
    clipped_torque = _clip_norm(out, 3, p[P_SAT + 1])
    filter_apply(fs, out, 6)
    _deadband(out, 0, p[P_DEADBAND])
    _deadband(out, 3, p[P_DEADBAND + 1])
    return 1 if (clipped_force or clipped_torque) else 0


@njit(cache=True)
def wrench_step_quat(raw, quat, p, fs, rot, out):
    """`wrench_step` with the sensor's rotation made from its quaternion wxyz into rot (3, 3), as
    `rotation_rows` makes it; -2 (nothing touched) for a zero quaternion."""
    if not rotation_into(quat, rot):
        return -2
    return wrench_step(raw, rot, p, fs, out)


def warm(p: np.ndarray, fs: np.ndarray) -> None:
    """Compile (or load numba's disk cache) for the loop's argument types, on copies of the state."""
    wrench_step(np.zeros(6), np.eye(3), p.copy(), fs.copy(), np.empty(6))
    wrench_step_quat(np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0]), p.copy(), fs.copy(), np.empty((3, 3)), np.empty(6))
