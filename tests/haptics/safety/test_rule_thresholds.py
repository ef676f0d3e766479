"""The compiled safety checks (haptics._safety_kernels) trip every rule exactly at its threshold, in
the documented order of precedence, and decide as the rules written out in plain numpy here, on
random inputs with NaN, inf and vectors of the wrong length."""
import itertools
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from haptics import safety as safety_module
from haptics.drivers.base import Command
from haptics.safety import RULES, SafetyInput, SafetyLimits, SafetyMonitor

INF = math.inf
LOWER, UPPER = (-1.0, -1.2, -0.9, -2.0, -1.0, -1.5, -3.0), (1.0, 1.3, 0.8, 2.0, 1.1, 1.5, 3.0)
LIMITS = SafetyLimits(max_force_n=50.0, max_torque_nm=5.0, max_tool_speed_m_s=0.25, speed_trip_factor=1.2,
                      max_angular_speed_rad_s=1.0, workspace_min=(-0.7, -0.8, -0.1), workspace_max=(0.9, 0.6, 1.3),
                      joint_lower=LOWER, joint_upper=UPPER, joint_margin_rad=0.05, ramp_time_s=0.0, watchdog_ticks=3)
HOME = dict(wrench=np.zeros(6), tool_position=np.array([0.1, 0.0, 0.6]), tool_twist=np.zeros(6), q=np.zeros(7),
            dq=np.zeros(7))
DT = 0.001
PUSH = Command.cartesian_velocity([0.05, 0, 0, 0, 0, 0])


def below(x):
    return float(np.nextafter(x, -INF))


def above(x):
    return float(np.nextafter(x, INF))


def inputs(stamp=1, sensor_fault=False, **overrides):
    fields = {k: v.copy() for k, v in HOME.items()}
    fields.update({k: np.asarray(v, dtype=float) for k, v in overrides.items()})
    return SafetyInput(stamp=stamp, sensor_fault=sensor_fault, **fields)


def first_check(command=PUSH, limits=LIMITS, **overrides) -> SafetyMonitor:
    """A fresh enabled monitor after one check of these inputs (no earlier command: no rate rule)."""
    monitor = SafetyMonitor(limits)
    monitor.enable(0.0)
    monitor.check(0.0, command, inputs(**overrides))
    return monitor


def with_value(vector: str, index: int, value: float) -> dict:
    v = HOME[vector].copy()
    v[index] = value
    return {vector: v}


# --- each rule at its threshold, from both sides ---------------------------------------------------

@pytest.mark.parametrize("rule,start,limit", [("force", 0, LIMITS.max_force_n), ("torque", 3, LIMITS.max_torque_nm)])
def test_wrench_limits_trip_just_above_the_limit(rule, start, limit):
    """Along an axis (|x| is exact) one ulp either side of the limit; off the axes, vectors whose
    squared norms are exact integers: the limit squared, one less, one more."""
    cases = [(s * np.eye(3)[axis] * x, x > limit) for axis in range(3) for s in (1, -1)
             for x in (limit, below(limit), above(limit))]
    squares = {50.0: ((30, 40, 0), (18, -24, 40), (-7, 7, 49), (1, 0, -50), (0, 50, 1), (-30, -40, 1)),
               5.0: ((3, 4, 0), (0, -3, 4), (2, 2, 4), (1, 0, 5), (-3, -4, 1), (0, 5, -1))}[limit]
    cases += [(np.array(v, float), sum(x * x for x in v) > limit ** 2) for v in squares]
    for vector, trips in cases:
        wrench = np.zeros(6)
        wrench[start:start + 3] = vector
        assert (np.linalg.norm(vector) > limit) == trips  # the reference decision, in numpy
        assert first_check(wrench=wrench).tripped == (rule if trips else None), vector


def test_tool_speed_trips_above_the_speed_limit_times_the_trip_factor():
    trip = LIMITS.max_tool_speed_m_s * LIMITS.speed_trip_factor
    for speed, tripped in ((trip, None), (below(trip), None), (above(trip), "tool_speed"), (-above(trip), "tool_speed")):
        for axis in range(3):
            twist = np.zeros(6)
            twist[axis] = speed
            assert (np.linalg.norm(twist[:3]) > trip) == (tripped is not None)
            assert first_check(tool_twist=twist).tripped == tripped
    # the angular half of the twist is not a tool speed
    assert first_check(tool_twist=[0, 0, 0, 100.0, 0, 0]).tripped is None


def test_a_fast_command_is_clamped_not_tripped():
    """The trip is on the measured speed; commands are clamped to the speed limits."""
    monitor = first_check()
    out = monitor.check(DT, Command.cartesian_velocity([3.0, 4.0, 0, 0, 0, -2.0]), inputs(stamp=2))
    assert monitor.tripped is None
    np.testing.assert_allclose(out.values, [0.15, 0.2, 0, 0, 0, -LIMITS.max_angular_speed_rad_s], rtol=1e-15)


@pytest.mark.parametrize("axis", range(3))
def test_workspace_box_includes_its_faces(axis):
    lo, hi = LIMITS.workspace_min[axis], LIMITS.workspace_max[axis]
    for value, tripped in ((lo, None), (above(lo), None), (below(lo), "workspace"), (hi, None), (below(hi), None),
                           (above(hi), "workspace")):
        position = with_value("tool_position", axis, value)
        p = position["tool_position"]
        outside = np.any(p < np.array(LIMITS.workspace_min)) or np.any(p > np.array(LIMITS.workspace_max))
        assert outside == (tripped is not None)
        assert first_check(**position).tripped == tripped
        target = Command.cartesian_position(p, [1.0, 0, 0, 0])  # a position target is held to the box too
        assert first_check(command=target).tripped == tripped


def test_a_cartesian_target_quaternion_is_not_a_position():
    assert first_check(command=Command.cartesian_position([0.1, 0, 0.6], [1e300, -1e300, 5.0, 0])).tripped is None


@pytest.mark.parametrize("joint", [0, 2, 6])
def test_joint_margin_trips_moving_into_it(joint):
    inner_lo, inner_hi = LOWER[joint] + LIMITS.joint_margin_rad, UPPER[joint] - LIMITS.joint_margin_rad
    cases = [  # (q, dq, tripped): inside the margin means strictly beyond lower + margin / upper - margin
        (inner_lo, -0.2, None), (below(inner_lo), -0.2, "joint_limit"), (below(inner_lo), -1e-3, None),
        (below(inner_lo), below(-1e-3), "joint_limit"), (below(inner_lo), 0.2, None),
        (inner_hi, 0.2, None), (above(inner_hi), 0.2, "joint_limit"), (above(inner_hi), 1e-3, None),
        (above(inner_hi), above(1e-3), "joint_limit"), (above(inner_hi), -0.2, None),
        (LOWER[joint] - 0.5, 0.0, None),  # beyond the limit but not moving: may move away
    ]
    for qj, dqj, tripped in cases:
        state = {**with_value("q", joint, qj), **with_value("dq", joint, dqj)}
        q, dq = state["q"], state["dq"]
        lows, highs = np.array(LOWER) + LIMITS.joint_margin_rad, np.array(UPPER) - LIMITS.joint_margin_rad
        reference = np.any(((q < lows) & (dq < -1e-3)) | ((q > highs) & (dq > 1e-3)))
        assert reference == (tripped is not None)
        assert first_check(**state).tripped == tripped, (qj, dqj)


@pytest.mark.parametrize("joint", [1, 5])
def test_joint_position_and_velocity_commands_against_the_margin(joint):
    inner_lo, inner_hi = LOWER[joint] + LIMITS.joint_margin_rad, UPPER[joint] - LIMITS.joint_margin_rad
    for target, tripped in ((inner_lo, None), (below(inner_lo), "joint_limit"), (inner_hi, None),
                            (above(inner_hi), "joint_limit")):
        values = np.zeros(7)
        values[joint] = target
        assert first_check(command=Command.joint_position(values)).tripped == tripped
    # a velocity command may not drive a joint already inside its margin further in (any speed > 0)
    for qj, vj, tripped in ((below(inner_lo), -5e-324, "joint_limit"), (below(inner_lo), 0.0, None),
                            (below(inner_lo), 0.3, None), (inner_lo, -1.0, None),
                            (above(inner_hi), 5e-324, "joint_limit"), (above(inner_hi), 0.0, None),
                            (above(inner_hi), -0.3, None), (inner_hi, 1.0, None)):
        values = np.zeros(7)
        values[joint] = vj
        monitor = first_check(command=Command.joint_velocity(values), **with_value("q", joint, qj))
        assert monitor.tripped == tripped, (qj, vj)


def test_command_rate_trips_commands_closer_than_the_period():
    gap = 1.0 / LIMITS.max_command_rate_hz - 1e-9  # the period, less a nanosecond of float slack
    for t, tripped in ((gap, None), (above(gap), None), (below(gap), "command_rate"), (0.0, "command_rate")):
        monitor = first_check()
        monitor.check(t, PUSH, inputs(stamp=2))
        assert monitor.tripped == tripped, t


def test_stale_sensor_trips_on_the_watchdog_tick():
    monitor = first_check(stamp=7)
    for k in range(1, LIMITS.watchdog_ticks):  # the same stamp again: missed 1, 2
        assert monitor.check(k * DT, PUSH, inputs(stamp=7)).mode == "cartesian_velocity"
    monitor.check(LIMITS.watchdog_ticks * DT, PUSH, inputs(stamp=7))  # missed 3
    assert monitor.tripped == "stale_sensor"
    fresh = first_check(stamp=0)
    for k in range(1, 30):  # stamps 0 1 1 2 2 3 ...: never more than one missed in a row
        fresh.check(k * DT, PUSH, inputs(stamp=(k + 1) // 2))
    assert fresh.tripped is None


@pytest.mark.parametrize("vector,size", [(k, len(v)) for k, v in HOME.items()])
def test_any_non_finite_number_trips_nan_and_the_largest_finite_one_does_not(vector, size):
    for index, value in itertools.product(range(size), (math.nan, INF, -INF)):
        assert first_check(**with_value(vector, index, value)).tripped == "nan"
    huge = with_value(vector, size - 1, 1.7976931348623157e308)
    assert first_check(**huge).tripped != "nan"  # (another rule may see it)
    for mode, size_ in (("cartesian_velocity", 6), ("joint_velocity", 7), ("joint_position", 7),
                        ("cartesian_position", 7)):
        for value in (math.nan, INF, -INF):
            values = np.zeros(size_)
            if mode == "cartesian_position":
                values[:3] = HOME["tool_position"]
            values[size_ - 1] = value
            assert first_check(command=Command(mode, values)).tripped == "nan"
    assert first_check(sensor_fault=True).tripped == "nan"


@pytest.mark.parametrize("vector,size", [(k, len(v)) for k, v in HOME.items()])
def test_a_vector_of_the_wrong_length_trips_bad_input(vector, size):
    for n in (0, size - 1, size + 1, 2 * size):
        assert first_check(**{vector: np.zeros(n)}).tripped == "bad_input", n
    assert first_check(**{vector: np.zeros((1, size))}).tripped is None  # the numbers count, not the shape
    # without joint limits, q and dq need only agree with each other
    free = SafetyLimits(ramp_time_s=0.0)
    if vector in ("q", "dq"):
        assert first_check(limits=free, q=np.zeros(6), dq=np.zeros(6)).tripped is None
        assert first_check(limits=free, q=np.zeros(6), dq=np.zeros(7)).tripped == "bad_input"


def test_inputs_given_as_lists_other_dtypes_or_strided_views_decide_alike():
    strided = np.zeros(12)[::2]
    readonly = np.zeros(7)
    readonly.flags.writeable = False
    for overrides in (dict(wrench=[0.0] * 6), dict(q=np.zeros(7, np.float32)), dict(tool_twist=strided),
                      dict(dq=readonly), dict(tool_position=np.array([0.1, 0.0, 0.6], ">f8"))):
        monitor = SafetyMonitor(LIMITS)
        monitor.enable(0.0)
        fields = {**{k: v.copy() for k, v in HOME.items()}, **overrides}
        out = monitor.check(0.0, PUSH, SafetyInput(stamp=1, **fields))
        assert monitor.tripped is None and out.values.tolist() == PUSH.values.tolist()
        fields = {**fields, "wrench": [51.0, 0.0, 0.0, 0.0, 0.0, 0.0]}
        monitor.check(DT, PUSH, SafetyInput(stamp=2, **fields))
        assert monitor.tripped == "force"


# --- precedence and latching ---------------------------------------------------------------------

ORDER = ("nan", "bad_input", "stale_sensor", "command_rate", "force", "torque", "tool_speed", "workspace",
         "joint_limit")


def test_the_order_of_precedence_is_the_documented_one_for_every_combination_of_faults():
    """Every subset of rules fired at once: the first in order trips, latches and is counted once."""
    for count in range(1, len(ORDER) + 1):
        for fired in itertools.combinations(ORDER, count):
            monitor = SafetyMonitor(LIMITS)
            monitor.enable(0.0)
            for k in range(LIMITS.watchdog_ticks + 1):  # calm ticks, stamps 4 5 5 5: missed 0 0 1 2
                monitor.check(k * DT, PUSH, inputs(stamp=5 if k else 4))
            assert monitor.tripped is None and monitor.status.ramp == 1.0
            t = LIMITS.watchdog_ticks * DT + (0.5 * DT if "command_rate" in fired else DT)
            fields = {k: v.copy() for k, v in HOME.items()}
            if "nan" in fired:
                fields["tool_twist"][5] = math.nan  # the angular twist: no other rule looks at it
            if "bad_input" in fired:
                fields["tool_position"] = np.append(fields["tool_position"], 0.0)
            if "force" in fired:
                fields["wrench"][0] = 60.0
            if "torque" in fired:
                fields["wrench"][5] = -6.0
            if "tool_speed" in fired:
                fields["tool_twist"][1] = 0.4
            if "workspace" in fired:
                fields["tool_position"][2] = 1.4
            if "joint_limit" in fired:
                fields["q"][3], fields["dq"][3] = 1.99, 0.5
            stamp = 5 if "stale_sensor" in fired else 6
            out = monitor.check(t, PUSH, SafetyInput(stamp=stamp, **fields))
            assert (monitor.tripped, out.mode) == (fired[0], "hold"), fired
            assert monitor.status.trip_time == t and monitor.status.trip_detail == ""
            out = monitor.check(t + DT, PUSH, inputs(stamp=99))  # latched: calm inputs hold
            assert (monitor.tripped, out.mode) == (fired[0], "hold")
            assert monitor.status.trips == {rule: int(rule == fired[0]) for rule in RULES}
            with pytest.raises(RuntimeError, match=f"tripped by {fired[0]}"):
                monitor.enable(t)


def test_replacing_the_limits_rebinds_every_number_the_checks_use():
    monitor = first_check(wrench=[40.0, 0, 0, 0, 0, 0])
    assert monitor.tripped is None
    monitor.limits = SafetyLimits(**{**LIMITS.__dict__, "max_force_n": 30.0, "workspace_max": (0.05, 0.6, 1.3)})
    monitor.check(DT, PUSH, inputs(stamp=2, wrench=[29.0, 0, 0, 0, 0, 0], tool_position=[0.04, 0, 0.6]))
    assert monitor.tripped is None
    monitor.check(2 * DT, PUSH, inputs(stamp=3, wrench=[31.0, 0, 0, 0, 0, 0]))
    assert monitor.tripped == "force"
    boxed = first_check()
    boxed.limits = SafetyLimits(**{**LIMITS.__dict__, "workspace_max": (0.05, 0.6, 1.3)})
    boxed.check(DT, PUSH, inputs(stamp=2))  # x = 0.1 is now outside
    assert boxed.tripped == "workspace"


def test_the_kernel_codes_are_the_monitor_tables():
    from haptics import _safety_kernels as k

    assert safety_module._RULE_OF_CODE[k.OK] is None
    for name in ("nan", "bad_input", "command_rate", "force", "torque", "tool_speed", "workspace", "joint_limit"):
        assert safety_module._RULE_OF_CODE[getattr(k, name.upper())] == name and name in RULES
    assert len(safety_module._RULE_OF_CODE) == 9
    for mode, code in safety_module._MODE_CODES.items():
        assert getattr(k, mode.upper()) == code


def test_importing_haptics_does_not_load_numba():
    code = "import sys, haptics, haptics.safety, haptics.loop; print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --- the decision against the rules in plain numpy, on random inputs ------------------------------

SIZES = {"wrench": 6, "tool_position": 3, "tool_twist": 6, "q": 7, "dq": 7}
MODE_SIZES = {"hold": 0, "joint_velocity": 7, "joint_position": 7, "cartesian_velocity": 6, "cartesian_position": 7}
MODES = ("cartesian_velocity", "joint_velocity", "joint_position", "cartesian_position", "hold")
SPECIAL = st.sampled_from([math.nan, INF, -INF, 5e-324, -0.0, 1e308, -1e308])
LEVELS = st.sampled_from([0.2, 0.6, 1.0])  # how far out the numbers go: mostly calm, sometimes past a limit


def vector(draw, n, scale):
    return np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n))) * np.asarray(scale) * draw(LEVELS)


@st.composite
def cases(draw):
    fields = dict(wrench=vector(draw, 6, [45, 45, 45, 4, 4, 4]),
                  tool_position=vector(draw, 3, [0.9, 0.8, 0.8]) + [0.1, 0.0, 0.6],
                  tool_twist=vector(draw, 6, [0.25, 0.25, 0.25, 2, 2, 2]), q=vector(draw, 7, 1.6),
                  dq=vector(draw, 7, 0.004))
    mode = draw(st.sampled_from(MODES))
    values = vector(draw, MODE_SIZES[mode], 1.2)
    if mode == "cartesian_position":
        values[:3] += [0.1, 0.0, 0.6]
    if draw(st.integers(0, 9)) == 0:  # a number that is not finite, or extreme
        name = draw(st.sampled_from(list(SIZES) + (["values"] if len(values) else [])))
        target = values if name == "values" else fields[name]
        target[draw(st.integers(0, len(target) - 1))] = draw(SPECIAL)
    if draw(st.integers(0, 14)) == 0:  # a vector one too long or short, or empty
        name = draw(st.sampled_from(list(SIZES)))
        n = draw(st.sampled_from([SIZES[name] - 1, SIZES[name] + 1, 0]))
        fields[name] = np.resize(fields[name], n)
    dt = draw(st.sampled_from([DT, DT, DT, 2 * DT, 0.999 * DT, 0.5 * DT]))
    return fields, Command(mode, values), dt, draw(st.floats(0.0, 0.05)), draw(st.booleans())


def reference_rule(lim: SafetyLimits, command: Command, f: dict, dt: float) -> str | None:
    """The rules of haptics.safety in plain numpy, in their order (no stale sensor here: new stamps)."""
    every = np.concatenate([f[k] for k in SIZES] + [command.values])
    if not np.all(np.isfinite(every)):
        return "nan"
    if any(len(f[k]) != n for k, n in SIZES.items()):
        return "bad_input"
    if dt < 1.0 / lim.max_command_rate_hz - 1e-9:
        return "command_rate"
    if np.linalg.norm(f["wrench"][:3]) > lim.max_force_n:
        return "force"
    if np.linalg.norm(f["wrench"][3:]) > lim.max_torque_nm:
        return "torque"
    if np.linalg.norm(f["tool_twist"][:3]) > lim.max_tool_speed_m_s * lim.speed_trip_factor:
        return "tool_speed"
    lo, hi = np.array(lim.workspace_min), np.array(lim.workspace_max)
    if np.any(f["tool_position"] < lo) or np.any(f["tool_position"] > hi):
        return "workspace"
    if command.mode == "cartesian_position" and (np.any(command.values[:3] < lo) or np.any(command.values[:3] > hi)):
        return "workspace"
    lows, highs = np.array(lim.joint_lower) + lim.joint_margin_rad, np.array(lim.joint_upper) - lim.joint_margin_rad
    q, dq, v = f["q"], f["dq"], command.values
    if np.any(((q < lows) & (dq < -1e-3)) | ((q > highs) & (dq > 1e-3))):
        return "joint_limit"
    if command.mode == "joint_position" and np.any((v < lows) | (v > highs)):
        return "joint_limit"
    if command.mode == "joint_velocity" and np.any(((q < lows) & (v < 0)) | ((q > highs) & (v > 0))):
        return "joint_limit"
    return None


def near_a_norm_limit(lim: SafetyLimits, f: dict) -> bool:
    """A norm within rounding of its limit (decided by the threshold tests above, not here)."""
    pairs = ((f["wrench"][:3], lim.max_force_n), (f["wrench"][3:], lim.max_torque_nm),
             (f["tool_twist"][:3], lim.max_tool_speed_m_s * lim.speed_trip_factor))
    return any(len(v) == 3 and abs(float(np.linalg.norm(v)) - limit) <= 1e-12 * limit for v, limit in pairs)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_random_inputs_decide_as_the_numpy_rules(case):
    fields, command, dt, since_enable, ramped = case
    lim = SafetyLimits(**{**LIMITS.__dict__, "ramp_time_s": 0.02 if ramped else 0.0})
    with np.errstate(over="ignore"):
        assume(not near_a_norm_limit(lim, fields))
    monitor = SafetyMonitor(lim)
    t0 = 1.0
    monitor.enable(t0 - since_enable)
    calm = {k: v.copy() for k, v in HOME.items()}
    assert monitor.check(t0, PUSH, SafetyInput(stamp=1, **calm)).mode == "cartesian_velocity"
    out = monitor.check(t0 + dt, command, SafetyInput(stamp=2, **fields))
    with np.errstate(over="ignore"):  # (a norm of numbers near 1e308)
        expected = reference_rule(lim, command, fields, dt)
    event(f"{command.mode}: {expected}")
    assert monitor.tripped == expected
    if expected is not None or command.mode == "hold":
        assert out.mode == "hold" and monitor.status.ramp == 0.0
        return
    ramp = 1.0 if not ramped else float(np.clip((t0 + dt - (t0 - since_enable)) / 0.02, 0.0, 1.0))
    assert monitor.status.ramp == pytest.approx(ramp, rel=1e-12, abs=1e-15)
    v = command.values.copy()
    if command.mode == "cartesian_velocity":
        with np.errstate(over="ignore"):  # (a norm of numbers near 1e308: inf, and the speed clamps to 0)
            v[:3] *= min(1.0, lim.max_tool_speed_m_s / max(np.linalg.norm(v[:3]), 1e-12))
            v[3:] *= min(1.0, lim.max_angular_speed_rad_s / max(np.linalg.norm(v[3:]), 1e-12))
        assert np.linalg.norm(out.values[:3]) <= lim.max_tool_speed_m_s * (1 + 1e-12)
    if command.mode in ("cartesian_velocity", "joint_velocity"):
        v = ramp * v
        assert out.values is not command.values
    else:
        assert out is command  # a position target passes unscaled
    assert out.mode == command.mode
    np.testing.assert_allclose(out.values, v, rtol=1e-12, atol=1e-300)
