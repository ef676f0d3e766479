"""Faults end in a safe state: an e-stop holds within one tick; NaN or frozen F/T data trips; a lost
driver stops the session safe, closes the recording and marks it interrupted; a patient's limits
below what the task needs refuse the session, naming both numbers; Ctrl-C stops cleanly."""
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from haptics.drivers.base import DriverLost
from haptics.safety import LimitSet
from tasks import templates

import studio.session as session_api
from studio.recording import open_session
from studio.session.runtime import run_recorded


def _running(name="drawer", seconds=0.5):
    session = session_api.build(templates.make(name))
    session.run(seconds)
    assert session.loop.safety.tripped is None and session.loop.sent.mode == "cartesian_velocity"
    return session


def test_an_estop_holds_from_the_next_tick():
    session = _running()
    session.estop()
    session.step()
    assert session.loop.sent.mode == "hold" and session.loop.safety.tripped == "estop"
    session.run(0.3)
    assert np.linalg.norm(session.loop.state.flange_twist[:3]) < 0.01  # held against the patient's pull


class _Corrupting:
    """The session's driver with its samples changed by `corrupt(state)` while set."""

    def __init__(self, driver):
        self.inner, self.corrupt = driver, None

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def read(self):
        state = self.inner.read()
        return state if self.corrupt is None else self.corrupt(state)


@pytest.mark.parametrize("fault, rule", [
    (lambda s: dataclasses.replace(s, wrench_sensor=np.full(6, np.nan)), "nan"),
    (lambda s: dataclasses.replace(s, stamp=7), "stale_sensor"),
])
def test_nan_or_frozen_ft_data_trips_and_holds(fault, rule):
    session = _running()
    driver = _Corrupting(session.loop.driver)
    session.loop.driver = driver
    driver.corrupt = fault
    session.run(0.05)
    assert session.loop.safety.tripped == rule and session.loop.sent.mode == "hold"


def test_a_lost_driver_stops_safe_closes_the_recording_and_marks_it_interrupted(tmp_path):
    session = session_api.build(templates.make("drawer"))
    driver = _Corrupting(session.loop.driver)
    session.loop.driver = driver
    lost_at = 0.4

    def cut(s):
        if s.time >= lost_at:
            driver.corrupt = lambda state: (_ for _ in ()).throw(DriverLost("no state for 0.25 s"))
    status, summary = run_recorded(session, tmp_path / "s", 5.0, {"mode": "practice"}, callback=cut)
    assert status == "interrupted" and summary.closed_cleanly
    assert session.loop.safety.tripped == "driver_lost" and session.time < 1.0
    recorded = open_session(tmp_path / "s")
    assert recorded.status == "interrupted"
    assert any(e.payload.get("reason") == "driver_lost" for e in recorded.events("fault"))
    t, _ = recorded.signal("robot.tool_position")
    assert t[-1] >= lost_at - 0.01  # everything up to the loss is there


def test_a_patient_limit_below_the_task_load_refuses_naming_both_numbers():
    task = templates.make("crate_lift")  # a 2.5 kg crate at stage 1: 24.5 N at the hand
    with pytest.raises(session_api.SessionError, match=r"max_force_n: task needs 24.5\d* N, the patient's limit is 20 N"):
        session_api.build(task, patient_limits=LimitSet(max_force_n=20.0, source="patient"))
    session = session_api.build(task, patient_limits=LimitSet(max_force_n=60.0, source="patient"))
    assert session.loop.safety.limits.max_force_n == 60.0  # the lower of task and patient wins


def test_a_heavy_crate_raises_the_force_limit_above_the_default_but_not_past_the_robot():
    task = templates.make("crate_lift")
    task.data["difficulty"]["active"] = "stage_6"  # 20 kg
    limits = session_api.build(task).loop.safety.limits
    assert limits.max_force_n == pytest.approx(1.5 * 9.81 * 20.0)
    assert limits.max_force_n <= session_api.runtime.HARD_FORCE_LIMIT_N


@pytest.mark.xdist_group("realtime")  # one real-time session at a time: each pins a CPU at SCHED_FIFO
@pytest.mark.slow
def test_ctrl_c_stops_a_realtime_run_cleanly(tmp_path):
    folder = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "studio", "run", "bar_lift", "--realtime", "--seconds", "60",
                             "-o", str(folder), "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            cwd=os.getcwd())
    deadline = time.monotonic() + 60
    while not (folder / "signals.mcap").exists() or (folder / "signals.mcap").stat().st_size < 20000:
        assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err.decode()
    result = json.loads(out)
    assert result["status"] == "interrupted" and result["lateness"]["ticks"] > 0
    recorded = open_session(folder)
    assert recorded.status == "interrupted" and recorded.closed_cleanly
    assert recorded.events("lateness")


def _wait_until_dead(pid: int, timeout_s: float = 30.0) -> None:
    """Until the killed child `pid` can be waited for, left unreaped for the session's own poll.
    (Its /proc state shows a zombie as soon as its main thread is one; a wait finds it only once
    every thread has gone, which on one machine took over 100 ms of the session's time.)"""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None:
            return
        time.sleep(0.001)
    raise AssertionError(f"the killed process {pid} is still alive after {timeout_s:g} s")


def test_a_recorder_killed_three_times_mid_session_is_replaced_and_the_recording_stays_whole(tmp_path):
    from studio.recording.ring import RECORDER_STATE, RecorderState
    from studio.session.record import SUPERVISE_OFFSET_TICKS, SUPERVISE_RATE_HZ

    session = session_api.build(templates.make("drawer"))
    kills = []

    def kill_the_recorder(s):  # every 0.5 s of session time, once the recorder at work is ready
        recording = s.recorder.recording
        if len(kills) < 3 and s.time >= 0.5 * (len(kills) + 1):
            deadline = time.monotonic() + 30
            while int(recording._views.counters[RECORDER_STATE]) != RecorderState.READY:
                assert time.monotonic() < deadline, "the replacement recorder did not start"
                time.sleep(0.005)
            os.kill(recording.recorder_pid, signal.SIGKILL)
            _wait_until_dead(recording.recorder_pid)  # (torn down in ms of the wall clock: many of the session's)
            kills.append(s.time)
    status, summary = run_recorded(session, tmp_path / "s", 2.5, {"mode": "practice"}, callback=kill_the_recorder)
    assert status == "completed" and summary.closed_cleanly and len(kills) == 3
    recorded = open_session(tmp_path / "s")
    t, q = recorded.signal("robot.q")
    np.testing.assert_allclose(t, np.arange(2500) * 1e-3, atol=1e-9)  # every tick, once (the ring held them)
    assert summary.ticks == 2500 and summary.dropped == 0 and np.all(np.isfinite(q))
    assert recorded.summary["segments"] == ["signals.mcap", "signals.1.mcap", "signals.2.mcap", "signals.3.mcap"]
    lost = [e for e in recorded.events("fault") if e.payload.get("reason") == "recorder_lost"]
    assert len(lost) == 3 and [e.payload["segment"] for e in lost] == [0, 1, 2]
    check = 1.0 / SUPERVISE_RATE_HZ + SUPERVISE_OFFSET_TICKS * 1e-3  # the 10 Hz check, on its own ticks
    # noticed by the second check after the kill at the latest (the first may find it not yet dead)
    assert all(k <= e.t <= k + check + 1e-9 for k, e in zip(kills, lost)), (kills, [e.t for e in lost], check)
    assert len(recorded.events("recording.resumed")) == 3
