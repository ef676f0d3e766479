"""Limits from robot, task and patient combined (lower wins, never above the robot's), and the
loop's fault rules: a run of late ticks holds the robot, a lost driver stops it. Each ends safe."""
import numpy as np
import pytest

from haptics.drivers.base import Command, DriverLost, RobotState
from haptics.loop import HapticLoop
from haptics.safety import LimitSet, SafetyLimits, SafetyMonitor, exceeded

ROBOT = SafetyLimits(max_force_n=300.0, max_tool_speed_m_s=0.5, workspace_min=(-1, -1, 0), workspace_max=(1, 1, 1.5))


def test_the_lower_of_task_and_patient_wins_and_neither_exceeds_the_robot():
    crate = LimitSet(max_force_n=250.0, max_tool_speed_m_s=0.4, source="task")  # a 25 kg crate needs > 100 N
    patient = LimitSet(max_force_n=80.0, max_tool_speed_m_s=0.6, max_torque_nm=8.0, source="patient")
    got = ROBOT.combine(task=crate, patient=patient)
    assert got.max_force_n == 80.0  # the patient's is lower
    assert got.max_tool_speed_m_s == 0.4  # the task's is lower; the patient's 0.6 exceeds the robot's 0.5 anyway
    assert got.max_torque_nm == 8.0 and got.max_angular_speed_rad_s == ROBOT.max_angular_speed_rad_s
    above = ROBOT.combine(task=LimitSet(max_force_n=900.0), patient=LimitSet(max_force_n=500.0))
    assert above.max_force_n == ROBOT.max_force_n  # neither goes above the robot's hard limit
    assert ROBOT.combine() == ROBOT
    # Every combined limit is the minimum over the sources that set it (a property, over random sets).
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, b = rng.uniform(1, 600, 4), rng.uniform(1, 600, 4)
        names = ("max_force_n", "max_torque_nm", "max_tool_speed_m_s", "max_angular_speed_rad_s")
        got = ROBOT.combine(LimitSet(**dict(zip(names, a))), LimitSet(**dict(zip(names, b))))
        for i, name in enumerate(names):
            assert getattr(got, name) == min(a[i], b[i], getattr(ROBOT, name))
            assert getattr(got, name) <= getattr(ROBOT, name)


def test_workspaces_intersect_and_a_disjoint_one_is_refused_by_axis():
    patient = LimitSet(workspace_min=(-0.5, -2.0, 0.2), workspace_max=(0.5, 0.3, 2.0), source="patient")
    got = ROBOT.combine(patient=patient)
    assert got.workspace_min == (-0.5, -1, 0.2) and got.workspace_max == (0.5, 0.3, 1.5)
    with pytest.raises(ValueError, match="do not overlap along y"):
        ROBOT.combine(task=LimitSet(workspace_min=(-1, 0.5, 0)), patient=patient)
    monitor = SafetyMonitor(got)  # the combined limits drive the monitor: outside the patient's box trips
    monitor.enable(0.0)
    state = dict(wrench=np.zeros(6), tool_twist=np.zeros(6), q=np.zeros(7), dq=np.zeros(7))
    from haptics.safety import SafetyInput
    assert monitor.check(0.0, Command.hold(), SafetyInput(tool_position=np.array([0.0, 0.0, 0.5]), stamp=0, **state)).mode == "hold"
    out = monitor.check(0.001, Command.cartesian_velocity(np.zeros(6)),
                        SafetyInput(tool_position=np.array([0.0, 0.5, 0.5]), stamp=1, **state))
    assert out.mode == "hold" and monitor.tripped == "workspace"


def test_needs_beyond_the_patient_are_named_with_both_numbers():
    needs = LimitSet(max_force_n=245.0, workspace_max=(0.9, 1.0, 1.0), source="task")
    patient = LimitSet(max_force_n=80.0, workspace_max=(0.6, 1.0, 1.0), source="patient")
    problems = exceeded(needs, patient)
    assert problems == ["max_force_n: task needs 245 N, the patient's limit is 80 N",
                        "workspace_max: task needs (0.9, 1, 1) m, the patient's workspace allows (0.6, 1, 1) m"]
    assert exceeded(LimitSet(max_force_n=60.0), patient) == []


@pytest.mark.parametrize("field,value", [("max_force_n", -1.0), ("max_tool_speed_m_s", float("nan")),
                                         ("workspace_min", (0, 0))])
def test_a_bad_limit_names_its_source_and_field(field, value):
    with pytest.raises(ValueError, match=f"patient.{field}: must be"):
        LimitSet(source="patient", **{field: value})


# --- faults in the loop ---------------------------------------------------------------------------

class ScriptedDriver:
    """A robot that stands still and answers until `lose_at` s, then raises DriverLost."""

    def __init__(self, lose_at=np.inf):
        self.lose_at, self.t, self.stamp, self.sent = lose_at, 0.0, 0, []

    def advance_to(self, t):
        if t >= self.lose_at:
            raise DriverLost("controller stopped answering")
        self.t, self.stamp = t, self.stamp + 1

    def read(self):
        return RobotState(self.t, np.zeros(7), np.zeros(7), np.zeros(6), np.array([0.4, 0.0, 0.6]),
                          np.array([1.0, 0, 0, 0]), np.zeros(6), self.stamp)

    def send(self, command):
        self.sent.append(command.mode)

    time = property(lambda self: self.t)

    def close(self):
        pass


class Push:
    def step(self, wrench):
        return np.array([0.05, 0, 0, 0, 0, 0])


class Identity:
    def step(self, raw, rotation):
        return np.zeros(6)


def a_loop(driver, **limits):
    safety = SafetyMonitor(SafetyLimits(ramp_time_s=0.0, **limits))
    loop = HapticLoop(driver, Push(), safety, wrench_processor=Identity())
    safety.enable(0.0)
    return loop, safety


def test_a_run_of_late_ticks_puts_the_robot_in_a_safe_hold():
    driver = ScriptedDriver()
    loop, safety = a_loop(driver, max_late_ticks=5, late_tick_s=0.002)
    lateness = [0.003, 0.003, 0.0, 0.003, 0.003, 0.003, 0.003, 0.0025] + [0.0] * 5  # a short run, then 5 in a row
    for late in lateness:
        loop.scheduler.on_lateness(loop.scheduler.time, late)
        loop.scheduler.step()
    assert safety.tripped == "late_ticks" and "5 ticks in a row" in safety.status.trip_detail
    assert safety.status.trips["late_ticks"] == 1
    assert driver.sent[:7] == ["cartesian_velocity"] * 7 and set(driver.sent[7:]) == {"hold"}
    assert loop.stop_reason is None  # a hold, not a stop: the loop keeps commanding hold
    with pytest.raises(RuntimeError, match="late_ticks"):
        safety.enable(1.0)


def test_periods_let_go_after_a_stall_count_as_the_late_ticks_they_would_have_been():
    """A clock that skips the periods a stall took (a robot on its own clock) tells safety how many:
    each counts as a tick a period less late than the one before, so a 30 ms stall makes 28 ticks
    over 2 ms late in a row (20 trip), a 6 ms one 4 (no trip), as ticks run back to back would."""
    for stall_s, trips in ((0.030, True), (0.006, False)):
        safety = SafetyMonitor(SafetyLimits(max_late_ticks=20, late_tick_s=0.002))
        safety.note_lateness(0.1, stall_s, missed=int(stall_s / 0.001), period_s=0.001)
        assert (safety.tripped == "late_ticks") is trips, stall_s
    safety = SafetyMonitor(SafetyLimits(max_late_ticks=20, late_tick_s=0.002))
    safety.note_lateness(0.1, 0.030)  # the same lateness, nothing let go: one late tick
    assert safety.tripped is None


def test_real_time_runs_feed_every_ticks_lateness_to_safety(monkeypatch):
    import haptics.loop as loop_module

    clock = [0.0]

    def slow_clock():  # every reading of the clock is 3 ms later than the one before: every tick late
        clock[0] += 0.003
        return clock[0]

    monkeypatch.setattr(loop_module.time, "perf_counter", slow_clock)
    monkeypatch.setattr(loop_module, "wait_until", lambda target: None)
    driver = ScriptedDriver()
    loop, safety = a_loop(driver, max_late_ticks=10)
    report = loop.run(0.05, realtime=True)
    assert report.ticks == 50 and report.overruns >= 10
    assert safety.tripped == "late_ticks" and driver.sent[-1] == "hold"


def test_a_lost_driver_is_a_safe_stop_recorded_as_the_trip():
    driver = ScriptedDriver(lose_at=0.010)
    loop, safety = a_loop(driver)
    loop.run(1.0)
    assert loop.scheduler.tick == 11  # the run ended on the tick the driver was lost
    assert safety.tripped == "driver_lost" and "stopped answering" in safety.status.trip_detail
    assert loop.stop_reason.startswith("driver lost") and driver.sent[-1] == "hold"
    assert np.all(loop.velocity_command == 0)


def test_a_udp_controller_that_goes_away_is_a_safe_stop():
    import socket
    import time

    from haptics.drivers.protocol import TYPE_STATE, LinkKey, encode, state_fields
    from haptics.drivers.udp import UdpDriver

    now = [100.0]
    controller = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    controller.bind(("127.0.0.1", 0))
    key = LinkKey(bytes(32))
    driver = UdpDriver(controller.getsockname(), key, clock=lambda: now[0], lost_after_s=0.1)
    try:
        state = ScriptedDriver().read()
        controller.sendto(encode(TYPE_STATE, 1, 100.0, state_fields(state), key, 5, driver.session), driver.address)
        time.sleep(0.01)
        driver.poll()
        loop, safety = a_loop(driver)
        loop.scheduler.step()
        assert driver.read().stamp == 1 and safety.tripped is None
        now[0] = 100.2  # 200 ms without a valid state
        loop.scheduler.step()
        assert safety.tripped == "driver_lost" and "no valid state" in safety.status.trip_detail
        assert loop.scheduler.stopped
        assert loop.run(1.0) is None and loop.scheduler.tick == 2  # nothing more runs
    finally:
        driver.close()
        controller.close()


def test_a_heavy_crate_raises_the_task_limit_but_never_past_the_robot_or_the_patient():
    crate = LimitSet.for_loads([25.0 * 9.81, 12.0])  # a 25 kg crate's weight, a drawer's spring
    assert crate.max_force_n == pytest.approx(1.5 * 245.25) and crate.source == "task"
    default = SafetyLimits()
    assert crate.max_force_n > default.max_force_n  # more than the default 100 N at the hand
    assert ROBOT.combine(task=crate).max_force_n == ROBOT.max_force_n  # 368 N asked, the robot allows 300
    weak = LimitSet(max_force_n=150.0, source="patient")
    assert ROBOT.combine(task=crate, patient=weak).max_force_n == 150.0
    assert exceeded(LimitSet(max_force_n=245.25, source="task"), weak) == [
        "max_force_n: task needs 245.25 N, the patient's limit is 150 N"]
    with pytest.raises(ValueError, match="task.loads_n"):
        LimitSet.for_loads([])
