"""The safety monitor's per-tick rule checks and command shaping in one compiled call (numba, cached
on disk). Imported by `haptics.safety.SafetyMonitor` on construction, so importing `haptics` does
not load numba.

`check` decides the numeric rules of `haptics.safety` in the monitor's order of precedence (nan,
bad_input, [stale_sensor: kept in Python, between bad_input and command_rate], command_rate, force,
torque, tool_speed, workspace, joint_limit) and returns the first that fires (OK: none). When none
does, it also computes the ramp after enable and writes the shaped velocity command (speed clamp,
ramp) into `out`. The arithmetic is the Python monitor's, operation for operation (the same float64
operations in the same order, no fastmath): decisions and shaped values are bit-for-bit the same.
Python's `min`/`max` are spelled out (`_py_min`, `_py_max`) so that a NaN argument behaves as it
does in Python.

Parameter layout (`params`, float64, built by `bind`):
  0 max_force_n, 1 max_torque_nm, 2 the tool-speed trip (max_tool_speed_m_s * speed_trip_factor),
  3..5 workspace_min, 6..8 workspace_max, 9 the command-rate gap (1 / max_command_rate_hz - 1e-9),
  10 max_tool_speed_m_s, 11 max_angular_speed_rad_s, 12 ramp_time_s,
  13 the number of joint lower limits (-1: no joint limits), 14 the number of joint upper limits,
  15... the lower limits plus the margin, then the upper limits minus the margin.
"""
from __future__ import annotations

import math

import numpy as np
from numba import float64, int64, njit, types

from ._kernel_math import all_finite, py_max, py_min

# Rule codes (0: no rule fired). Python maps them to the rule names of `haptics.safety.RULES`.
OK, NAN, BAD_INPUT, COMMAND_RATE, FORCE, TORQUE, TOOL_SPEED, WORKSPACE, JOINT_LIMIT = range(9)
SHORT_TWIST = -1  # a cartesian_velocity command with fewer than 6 values (not a rule: a broken Command)
# Command modes (haptics.drivers.base.MODES); any other mode: -1.
HOLD, JOINT_VELOCITY, JOINT_POSITION, CARTESIAN_VELOCITY, CARTESIAN_POSITION = range(5)

P_FORCE, P_TORQUE, P_SPEED_TRIP, P_LO, P_HI, P_GAP, P_SPEED, P_ANGULAR, P_RAMP, P_NLO, P_NHI, P_JOINTS = (
    0, 1, 2, 3, 6, 9, 10, 11, 12, 13, 14, 15)


def bind(limits) -> np.ndarray:
    """The parameter array of a `SafetyLimits` (layout in the module docstring)."""
    head = [limits.max_force_n, limits.max_torque_nm, limits.max_tool_speed_m_s * limits.speed_trip_factor,
            *_floats(limits.workspace_min), *_floats(limits.workspace_max), 1.0 / limits.max_command_rate_hz - 1e-9,
            limits.max_tool_speed_m_s, limits.max_angular_speed_rad_s, limits.ramp_time_s]
    if limits.joint_lower is None:
        return np.array(head + [-1.0, -1.0], dtype=np.float64)
    m = limits.joint_margin_rad
    lows = [lo + m for lo in _floats(limits.joint_lower)]  # the joint range shrunk by the margin
    highs = [hi - m for hi in _floats(limits.joint_upper)]
    return np.array(head + [float(len(lows)), float(len(highs))] + lows + highs, dtype=np.float64)


def _floats(values) -> list:
    return np.asarray(values, dtype=float).ravel().tolist()


_VECTOR = types.Array(float64, 1, "A", readonly=True)  # takes any 1-D float64 array: strided, read-only or not
_BUFFER = float64[::1]
_SIGNATURE = types.Tuple((int64, float64))(_BUFFER, _VECTOR, _VECTOR, _VECTOR, _VECTOR, _VECTOR, _VECTOR, int64,
                                           float64, float64, float64, _BUFFER)


@njit(cache=True)
def _norm3(v, start):
    x, y, z = v[start], v[start + 1], v[start + 2]
    return math.sqrt(x * x + y * y + z * z)


@njit(_SIGNATURE, cache=True)
def check(params, wrench, position, twist, q, dq, values, mode, t, last_command_time, enable_time, out):
    """(rule code, ramp) for one tick. last_command_time: NaN when there was no command yet (the
    command-rate rule then holds, as `t - NaN < gap` is false). When the code is OK and `mode` is a
    velocity mode, `out` (as long as `values`) receives the shaped command; enable_time is only used
    for the ramp (any number while the monitor is not enabled)."""
    if not (all_finite(wrench) and all_finite(position) and all_finite(twist) and all_finite(q) and all_finite(dq)
            and all_finite(values)):
        return NAN, 0.0
    n_lo, n_hi = int(params[P_NLO]), int(params[P_NHI])
    joints = q.size if n_lo < 0 else n_lo
    if wrench.size != 6 or position.size != 3 or twist.size != 6 or q.size != joints or dq.size != joints:
        return BAD_INPUT, 0.0
    if t - last_command_time < params[P_GAP]:
        return COMMAND_RATE, 0.0
    if _norm3(wrench, 0) > params[P_FORCE]:
        return FORCE, 0.0
    if _norm3(wrench, 3) > params[P_TORQUE]:
        return TORQUE, 0.0
    if _norm3(twist, 0) > params[P_SPEED_TRIP]:
        return TOOL_SPEED, 0.0
    for i in range(3):
        if position[i] < params[P_LO + i] or position[i] > params[P_HI + i]:
            return WORKSPACE, 0.0
    if mode == CARTESIAN_POSITION:
        for i in range(min(3, values.size)):
            if values[i] < params[P_LO + i] or values[i] > params[P_HI + i]:
                return WORKSPACE, 0.0
    if n_lo >= 0:
        lows, highs = params[P_JOINTS:P_JOINTS + n_lo], params[P_JOINTS + n_lo:P_JOINTS + n_lo + n_hi]
        n = min(n_lo, n_hi)  # (q and dq have n_lo values here)
        for i in range(n):  # inside a margin and still moving into it
            if (q[i] < lows[i] and dq[i] < -1e-3) or (q[i] > highs[i] and dq[i] > 1e-3):
                return JOINT_LIMIT, 0.0
        if mode == JOINT_POSITION:
            for i in range(min(n, values.size)):
                if values[i] < lows[i] or values[i] > highs[i]:
                    return JOINT_LIMIT, 0.0
        elif mode == JOINT_VELOCITY:
            for i in range(min(n, values.size)):
                if (q[i] < lows[i] and values[i] < 0) or (q[i] > highs[i] and values[i] > 0):
                    return JOINT_LIMIT, 0.0
    # No rule fired: the ramp after enable and the shaped velocity command.
    ramp_time = params[P_RAMP]
    ramp = 1.0 if ramp_time == 0 else py_min(1.0, py_max(0.0, (t - enable_time) / ramp_time))
    if mode == CARTESIAN_VELOCITY:
        if values.size < 6:
            return SHORT_TWIST, ramp
        linear = py_min(1.0, params[P_SPEED] / py_max(_norm3(values, 0), 1e-12))
        angular = py_min(1.0, params[P_ANGULAR] / py_max(_norm3(values, 3), 1e-12))
        for i in range(values.size):
            out[i] = ramp * (values[i] * (linear if i < 3 else angular))
    elif mode == JOINT_VELOCITY:
        for i in range(values.size):
            out[i] = ramp * values[i]
    return OK, ramp
