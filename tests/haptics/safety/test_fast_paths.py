"""The float-math safety monitor decides exactly as a plain numpy statement of its rules, on random
inputs that trip every rule (and none)."""
import numpy as np

from haptics.drivers.base import Command
from haptics.safety import SafetyInput, SafetyLimits, SafetyMonitor

LIMITS = SafetyLimits(max_force_n=30.0, max_torque_nm=3.0, max_tool_speed_m_s=0.2, ramp_time_s=0.01,
                      joint_lower=(-1.0,) * 7, joint_upper=(1.0,) * 7, joint_margin_rad=0.1)
MODES = {"cartesian_velocity": 6, "joint_velocity": 7, "joint_position": 7, "cartesian_position": 7, "hold": 0}


def reference_violation(lim: SafetyLimits, command: Command, s: SafetyInput) -> str | None:
    """The rules after nan / stale sensor / command rate (which these tests keep satisfied)."""
    lo, hi = np.array(lim.workspace_min), np.array(lim.workspace_max)
    jlo, jhi = np.array(lim.joint_lower) + lim.joint_margin_rad, np.array(lim.joint_upper) - lim.joint_margin_rad
    if not np.isfinite(np.concatenate([s.wrench, s.tool_position, s.tool_twist, s.q, s.dq, command.values])).all():
        return "nan"
    if np.linalg.norm(s.wrench[:3]) > lim.max_force_n:
        return "force"
    if np.linalg.norm(s.wrench[3:]) > lim.max_torque_nm:
        return "torque"
    if np.linalg.norm(s.tool_twist[:3]) > lim.max_tool_speed_m_s * lim.speed_trip_factor:
        return "tool_speed"
    target_out = command.mode == "cartesian_position" and (np.any(command.values[:3] < lo) or np.any(command.values[:3] > hi))
    if np.any(s.tool_position < lo) or np.any(s.tool_position > hi) or target_out:
        return "workspace"
    low, high = s.q < jlo, s.q > jhi
    if np.any((low & (s.dq < -1e-3)) | (high & (s.dq > 1e-3))):
        return "joint_limit"
    if command.mode == "joint_position" and (np.any(command.values < jlo) or np.any(command.values > jhi)):
        return "joint_limit"
    if command.mode == "joint_velocity" and np.any((low & (command.values < 0)) | (high & (command.values > 0))):
        return "joint_limit"
    return None


def reference_shaped(lim: SafetyLimits, command: Command, ramp: float) -> np.ndarray:
    v = command.values.copy()
    if command.mode == "cartesian_velocity":
        v[:3] *= min(1.0, lim.max_tool_speed_m_s / max(np.linalg.norm(v[:3]), 1e-12))
        v[3:] *= min(1.0, lim.max_angular_speed_rad_s / max(np.linalg.norm(v[3:]), 1e-12))
    return ramp * v if command.mode in ("cartesian_velocity", "joint_velocity") else v


def random_case(rng):
    mode = rng.choice(list(MODES))
    q = rng.uniform(-1.0, 1.0, 7)
    values = q + rng.normal(scale=0.05, size=7) if mode == "joint_position" else rng.normal(scale=0.4, size=MODES[mode])
    if mode == "cartesian_position":
        values[:3] = rng.normal(scale=[0.6, 0.6, 0.5]) + [0, 0, 0.6]
    inputs = SafetyInput(rng.normal(scale=[12, 12, 12, 1.2, 1.2, 1.2]), rng.normal(scale=[0.5, 0.5, 0.4]) + [0, 0, 0.6],
                         rng.normal(scale=0.08, size=6), q, rng.normal(scale=0.05, size=7), 1)
    if rng.random() < 0.05:
        inputs.dq[rng.integers(7)] = np.nan
    return Command(str(mode), values), inputs


def test_random_inputs_trip_as_the_reference_rules_say_and_shape_commands_alike():
    rng, seen, shaped = np.random.default_rng(4), set(), 0
    for _ in range(3000):
        command, inputs = random_case(rng)
        monitor = SafetyMonitor(LIMITS)
        monitor.enable(0.0)
        t = rng.uniform(0.0, 0.02)  # within and after the ramp
        out = monitor.check(t, command, inputs)
        expected = reference_violation(LIMITS, command, inputs)
        seen.add(expected)
        assert monitor.tripped == expected
        if expected is None and command.mode != "hold":
            assert out.mode == command.mode
            np.testing.assert_allclose(out.values, reference_shaped(LIMITS, command, min(1.0, t / 0.01)), rtol=1e-12,
                                       atol=1e-15)
            shaped += 1
        else:
            assert out.mode == "hold"
    assert shaped > 100
    assert seen == {None, "nan", "force", "torque", "tool_speed", "workspace", "joint_limit"}
