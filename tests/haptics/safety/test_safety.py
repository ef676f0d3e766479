"""Every safety rule driven to trip; fails safe (hold) and latches until reset."""
import numpy as np
import pytest

from haptics.drivers.base import Command
from haptics.safety import SafetyInput, SafetyLimits, SafetyMonitor

DT = 0.001
PUSH = Command.cartesian_velocity([0.1, 0, 0, 0, 0, 0])
LOWER, UPPER = -np.ones(7), np.ones(7)


def calm(stamp, **overrides):
    fields = dict(wrench=np.zeros(6), tool_position=np.array([0.4, 0.0, 0.6]), tool_twist=np.zeros(6),
                  q=np.zeros(7), dq=np.zeros(7), stamp=stamp)
    fields.update(overrides)
    return SafetyInput(**{k: np.asarray(v, float) if k != "stamp" else v for k, v in fields.items()})


def running_monitor(**limits):
    monitor = SafetyMonitor(SafetyLimits(ramp_time_s=0.0, joint_lower=tuple(LOWER), joint_upper=tuple(UPPER), **limits))
    monitor.enable(0.0)
    out = monitor.check(0.0, PUSH, calm(0))
    assert out.mode == "cartesian_velocity" and np.allclose(out.values, PUSH.values)
    return monitor


@pytest.mark.parametrize("rule,inputs", [
    ("force", dict(wrench=[80, 70, 0, 0, 0, 0])),  # |F| = 106 N > 100 N
    ("torque", dict(wrench=[0, 0, 0, 12, 0, 10])),
    ("tool_speed", dict(tool_twist=[0.31, 0, 0, 0, 0, 0])),  # > 0.25 m/s * 1.2
    ("workspace", dict(tool_position=[1.05, 0, 0.6])),
    ("joint_limit", dict(q=[0, 0, 0.97, 0, 0, 0, 0], dq=[0, 0, 0.2, 0, 0, 0, 0])),
    ("nan", dict(wrench=[np.nan, 0, 0, 0, 0, 0])),
    ("nan", dict(wrench=[0, 0, np.inf, 0, 0, 0])),
    ("nan", dict(tool_twist=[0, 0, 0, 0, -np.inf, 0])),
    ("nan", dict(q=[0, 0, 0, np.nan, 0, 0, 0])),
    ("bad_input", dict(wrench=[1.0, 2.0, 3.0])),  # a force without its torque
    ("bad_input", dict(wrench=np.zeros((2, 6)))),
    ("bad_input", dict(tool_position=[0.4, 0.0])),
    ("bad_input", dict(q=np.zeros(6), dq=np.zeros(6))),  # a joint missing
])
def test_state_rules_trip_to_hold(rule, inputs):
    monitor = running_monitor()
    out = monitor.check(DT, PUSH, calm(1, **inputs))
    assert monitor.tripped == rule and out.mode == "hold"
    assert monitor.check(2 * DT, PUSH, calm(2)).mode == "hold"


def test_default_force_limit_trips_well_below_140_newton():
    limits = SafetyLimits()
    assert limits.max_force_n <= 110.0
    monitor = running_monitor()
    assert monitor.check(DT, PUSH, calm(1, wrench=[99.0, 0, 0, 0, 0, 0])).mode == "cartesian_velocity"
    assert monitor.check(2 * DT, PUSH, calm(2, wrench=[0, 0, -101.0, 0, 0, 0])).mode == "hold"


def test_joint_limit_margin_lets_the_joint_move_away():
    monitor = running_monitor()
    away = calm(1, q=[0, 0, 0.97, 0, 0, 0, 0], dq=[0, 0, -0.2, 0, 0, 0, 0])
    assert monitor.check(DT, PUSH, away).mode == "cartesian_velocity"
    assert monitor.check(2 * DT, Command.joint_position([0, 0, 0.99, 0, 0, 0, 0]), calm(2)).mode == "hold"
    assert monitor.tripped == "joint_limit"


def test_nan_command_trips():
    monitor = running_monitor()
    assert monitor.check(DT, Command.cartesian_velocity([np.nan, 0, 0, 0, 0, 0]), calm(1)).mode == "hold"
    assert monitor.tripped == "nan"


def test_a_sensor_fault_flag_trips_nan_although_every_number_is_finite():
    import dataclasses

    monitor = running_monitor()
    assert monitor.check(DT, Command.cartesian_velocity(np.zeros(6)), calm(1)).mode == "cartesian_velocity"
    faulty = dataclasses.replace(calm(2), sensor_fault=True)
    assert monitor.check(2 * DT, Command.cartesian_velocity(np.zeros(6)), faulty).mode == "hold"
    assert monitor.tripped == "nan"
    assert monitor.check(3 * DT, Command.cartesian_velocity(np.zeros(6)), calm(3)).mode == "hold"  # latched


def test_speed_commands_are_clamped_to_the_cap():
    monitor = running_monitor()
    out = monitor.check(DT, Command.cartesian_velocity([0.6, 0.8, 0, 0, 0, 3.0]), calm(1))
    assert np.linalg.norm(out.values[:3]) == pytest.approx(0.25)
    assert np.allclose(out.values[:3] / np.linalg.norm(out.values[:3]), [0.6, 0.8, 0])
    assert np.linalg.norm(out.values[3:]) == pytest.approx(1.0)


def test_stale_sensor_watchdog_trips_on_the_third_missed_tick():
    monitor = running_monitor()
    assert monitor.check(1 * DT, PUSH, calm(5)).mode != "hold"
    assert monitor.check(2 * DT, PUSH, calm(5)).mode != "hold"  # missed 1
    assert monitor.check(3 * DT, PUSH, calm(5)).mode != "hold"  # missed 2
    assert monitor.check(4 * DT, PUSH, calm(5)).mode == "hold"  # missed 3
    assert monitor.tripped == "stale_sensor"


def test_command_rate_limit_trips_on_commands_too_close_together():
    monitor = running_monitor(max_command_rate_hz=250.0)
    assert monitor.check(0.004, PUSH, calm(1)).mode != "hold"
    assert monitor.check(0.006, PUSH, calm(2)).mode == "hold"
    assert monitor.tripped == "command_rate"


def test_estop_latches_until_explicit_reset_then_ramps_up_again():
    monitor = running_monitor()
    monitor.estop(0.01)
    assert monitor.check(0.011, PUSH, calm(1)).mode == "hold"
    with pytest.raises(RuntimeError, match="estop"):
        monitor.enable(0.012)
    assert monitor.check(0.02, PUSH, calm(2)).mode == "hold"
    monitor.reset()
    assert monitor.check(0.03, PUSH, calm(3)).mode == "hold"  # reset alone does not move
    monitor.enable(0.03)
    assert monitor.check(0.031, PUSH, calm(4)).mode == "cartesian_velocity"


def test_ramp_up_after_enable_is_linear_over_ramp_time():
    monitor = SafetyMonitor(SafetyLimits(ramp_time_s=0.5))
    assert monitor.check(0.0, PUSH, calm(0)).mode == "hold"  # not enabled yet
    monitor.enable(1.0)
    for k, t in enumerate([1.0, 1.125, 1.25, 1.5, 2.0]):
        out = monitor.check(t, PUSH, calm(k + 1))
        assert out.values[0] == pytest.approx(0.1 * min(1.0, (t - 1.0) / 0.5))
    assert monitor.check(2.1, Command.joint_velocity(np.ones(7) * 0.1), calm(9)).values[0] == pytest.approx(0.1)


def test_bad_limits_are_rejected_with_the_field_name():
    with pytest.raises(ValueError, match="safety.max_force_n"):
        SafetyLimits(max_force_n=0)
    with pytest.raises(ValueError, match="safety.workspace_min"):
        SafetyLimits(workspace_min=(0, 0, 2))


def test_a_cartesian_target_outside_the_workspace_trips():
    monitor = running_monitor()
    inside = Command.cartesian_position([0.5, 0.0, 0.5], [1, 0, 0, 0])
    assert monitor.check(DT, inside, calm(1)).mode == "cartesian_position"
    assert monitor.check(2 * DT, Command.cartesian_position([0.5, 0.0, 1.7], [1, 0, 0, 0]), calm(2)).mode == "hold"
    assert monitor.tripped == "workspace"


def test_trips_are_counted_per_rule_and_the_first_one_is_kept():
    monitor = running_monitor()
    monitor.check(DT, PUSH, calm(1, wrench=[200.0, 0, 0, 0, 0, 0]))
    monitor.estop(2 * DT)
    assert monitor.tripped == "force" and monitor.status.trip_time == DT
    assert monitor.status.trips["force"] == 1 and monitor.status.trips["estop"] == 1
    assert not monitor.status.enabled
