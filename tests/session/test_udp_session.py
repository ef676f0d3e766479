"""A whole session on the `udp` robot: `studio.session.build(task, robot="udp")` against the loopback
controller in another process, over 127.0.0.1, authenticated with a v2 HMAC key file, recorded.

The loopback runs in lockstep (`--lockstep`, `build(..., lockstep=True)`): one period of physics per
command, on simulated time. Run against the wall clock instead, a loopback starved of CPU for 3 ms
sends no state for three of the session's ticks, and the safety monitor's watchdog rightly trips
`stale_sensor` (a packet held up 50 ms is refused as `stale` too): safe, but a flaky test. In
lockstep a starved process only slows the session down (the test stops the controller for 0.3 s
with SIGSTOP: not one packet is refused); the watchdog is unchanged (its trip is driven in
test_faults and tests/haptics/safety). The few tests on the wall clock (a real arm's pacing) are
tried again when the watchdog trips while the loopback logged a cycle it missed. A hand in the
loopback (`--hand-reach`) holds the flange and lifts it, as the patient lifts the bar's end: the
force reaches the session only through the wrist F/T sensor of the state packets.
"""
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from haptics.drivers.loopback import missed_cycles
from haptics.drivers.protocol import new_key_file
from tasks import templates

import studio.session as session_api
from studio.recording import open_session
from studio.session.realtime import for_the_loop
from studio.session.runtime import SessionError, run_recorded

LIFT_M = 0.14  # the bar's end rises 0.8 m * sin(0.15 rad) ~ 0.12 m to level; the hand's spring yields a little


@pytest.fixture
def link(tmp_path, start_loopback):
    """A lockstep loopback whose hand lifts the flange: (process, address, key file)."""
    key = new_key_file(tmp_path / "robot.key")
    return (*start_loopback(key, "--lockstep", "--hand-reach", f"0,0,{LIFT_M}", "--hand-seconds", "1.5",
                            tool_of="bar_lift"), key)


@pytest.fixture
def realtime_link(tmp_path, start_loopback):
    """A loopback on the wall clock, as a real controller runs: (process, address, key file)."""
    key = new_key_file(tmp_path / "robot.key")
    return (*start_loopback(key, tool_of="bar_lift"), key)


def _session(link):
    _, address, key = link
    return session_api.build(templates.make("bar_lift"), robot="udp", controller=address, key_file=key, human=None,
                             lockstep=True)


@pytest.mark.slow
def test_a_udp_session_lifts_the_bar_is_recorded_and_stops_cleanly(link, tmp_path):
    controller = link[0]
    session = _session(link)
    progress = []

    def starve_the_controller_once(s):  # SIGSTOP: as if it got no CPU for 0.3 s
        if not progress:
            controller.send_signal(signal.SIGSTOP)
            threading.Timer(0.3, controller.send_signal, (signal.SIGCONT,)).start()
        progress.append(s.mean_progress())
    status, summary = run_recorded(session, tmp_path / "s", 3.0, {"robot": "udp"}, callback=starve_the_controller_once)
    session.stop("session over")  # the hold goes out; the controller obeys it
    driver = session.loop.driver
    session.close()
    controller.terminate()
    _, err = controller.communicate(timeout=30)
    assert controller.returncode == 0 and "Traceback" not in err, err

    assert status == "completed" and summary.closed_cleanly and summary.ticks == 3000 and summary.dropped == 0
    assert session.loop.safety.tripped == "estop"  # only the stop's own latch: no rule tripped on the way
    assert all(n == 0 for n in driver.counts.values()), driver.counts  # no packet stale (starved or not), forged, replayed
    assert progress[0] == 0.0 and progress[-1] > 0.2 and np.all(np.diff(progress) >= 0)  # the hold of the level bar
    recorded = open_session(tmp_path / "s")
    assert recorded.status == "completed" and recorded.metadata["parameters"] == {"robot": "udp"}
    t, tool = recorded.signal("robot.tool_position")
    _, hand = recorded.signal("hand.force")
    assert len(t) == 3000 and tool[-1, 2] - tool[0, 2] > 0.1  # the hand lifted the tool
    assert np.max(hand[:, 2]) > 2.0  # ... with an upward force the F/T sensor measured
    assert np.all(np.isnan(recorded.signal("patient.force")[1]))  # a person's own force is not known
    events = recorded.events("goal_progress")
    assert events and events[-1].payload["progress"] > 0.2 and not recorded.events("fault")


@pytest.mark.slow
def test_the_controller_killed_mid_session_stops_it_safe_and_the_recording_closes_interrupted(link, tmp_path):
    controller = link[0]
    session = _session(link)
    killed = []

    def kill_the_controller(s):
        if s.time >= 1.0 and not killed:
            controller.kill()  # SIGKILL: no last packet
            controller.wait()
            killed.append(s.time)
    status, summary = run_recorded(session, tmp_path / "s", 5.0, {"robot": "udp"}, callback=kill_the_controller)
    session.close()
    assert status == "interrupted" and summary.closed_cleanly
    assert session.loop.safety.tripped == "driver_lost" and session.loop.sent.mode == "hold"
    assert killed and session.time < killed[0] + 0.01  # stopped at the first tick without an answer
    recorded = open_session(tmp_path / "s")
    assert recorded.status == "interrupted"
    assert [e.payload["reason"] for e in recorded.events("fault")] == ["driver_lost", "driver_lost"]
    t, _ = recorded.signal("robot.q")
    assert t[-1] >= killed[0] - 0.001  # every tick up to the loss is there


def test_a_drawer_on_the_real_robot_is_refused_while_the_tool_is_away_from_its_handle(link):
    """A real arm starts where it is (no IK places it, as in sim): the drawer's stiff virtual coupling
    would pull it to the handle at once, so the session is refused, naming the distance."""
    _, address, key = link
    from haptics.drivers.udp import UdpDriver

    probe = UdpDriver(address, key)  # where the loopback's arm is
    flange = probe.wait_for_state(timeout_s=20.0).flange_pos
    probe.close()
    task = templates.make("drawer")
    with pytest.raises(session_api.SessionError,
                       match=r"robot: the tool is \d\.\d{3} m from the held site '[^']+' of goal 'open'; bring the arm "
                             r"there \(within 0.02 m\)") as refused:
        session_api.build(task, robot="udp", controller=address, key_file=key, human=None, lockstep=True)
    distance = float(str(refused.value).split("the tool is ")[1].split(" m")[0])
    assert 0.02 < distance < 2.0 and np.all(np.isfinite(flange))
    # the crate latches once the tool reaches its handle: the same arm may start away from it
    session_api.build(templates.make("crate_lift"), robot="udp", controller=address, key_file=key, human=None,
                      lockstep=True).close()


@pytest.mark.slow
def test_a_controller_frozen_before_a_realtime_run_is_a_safe_stop_before_any_tick(realtime_link, tmp_path):
    """The link is asked afresh before ticks are paced (`HapticLoop.resume`): a controller that no
    longer answers then stops the session safe, and the recording closes interrupted, empty."""
    controller, address, key = realtime_link
    session = session_api.build(templates.make("painting_wall"), robot="udp", controller=address, key_file=key,
                                human=None)
    controller.send_signal(signal.SIGSTOP)
    status, summary = run_recorded(session, tmp_path / "s", 2.0, {"robot": "udp"}, realtime=True)
    session.close()
    assert status == "interrupted" and summary.closed_cleanly and summary.ticks == 0
    assert session.loop.safety.tripped == "driver_lost" and session.loop.sent.mode == "hold"
    assert "of resuming after" in session.stopped
    faults = open_session(tmp_path / "s").events("fault")
    assert [e.payload["reason"] for e in faults] == ["driver_lost"] and "resuming" in faults[0].payload["detail"]


@pytest.mark.slow
@pytest.mark.xdist_group("realtime")  # one real-time session at a time: each pins a CPU at SCHED_FIFO
def test_run_on_the_udp_robot_is_paced_even_without_realtime(realtime_link, tmp_path):
    """A real robot keeps its own time: `rehab-studio run --robot udp` paces its ticks to the wall
    clock (as the dashboard does), saying so, rather than running them as fast as it goes."""
    _, (host, port), key = realtime_link
    done = subprocess.run([sys.executable, "-m", "studio", "run", "painting_wall", "--robot", "udp", "--controller",
                           f"{host}:{port}", "--key", str(key), "--seconds", "0.5", "-o", str(tmp_path / "s")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "a udp robot runs on the wall clock" in done.stderr
    recorded = open_session(tmp_path / "s")
    assert recorded.metadata["parameters"]["realtime"] is True
    lateness = recorded.events("lateness")  # kept only for paced runs
    assert lateness and lateness[0].payload["ticks"] == 500


@pytest.mark.xdist_group("realtime")  # one real-time session at a time: each pins a CPU at SCHED_FIFO
@pytest.mark.parametrize("stall_s, holds", [(0.006, None), (0.04, "late_ticks")])
def test_a_stall_of_the_loop_on_a_real_robot_lets_its_ticks_go_and_a_long_one_holds(realtime_link, stall_s, holds,
                                                                                    monkeypatch):
    """On a controller sampling on its own clock, a 6 ms stall of ours costs its ticks, not the
    session: ticks back to back after it would read one state three times (stale_sensor). A 40 ms
    one is a run of late ticks and holds (late_ticks), as it did when the owed ticks ran."""
    _, _, key = realtime_link

    def attempt(address):
        session = session_api.build(templates.make("bar_lift"), robot="udp", controller=address, key_file=key,
                                    human=None)
        stalled = []

        def stall_once(s):
            if not stalled and s.time >= 0.3:
                stalled.append(s.time)
                time.sleep(stall_s)
        session.listeners.append(stall_once)
        try:
            with for_the_loop():  # as `rehab-studio run` sets the loop up
                session.run(0.8, realtime=True)
            status = session.loop.safety.status
            assert stalled and status.tripped == holds, (status.tripped, status.trip_time, stalled)
            if holds is None:
                assert session.stopped is None and session.time == pytest.approx(0.8)
                late = np.asarray(session.lateness_log)
                assert late.max() > stall_s - 0.002  # the tick after the stall woke that late, once
                assert np.sum(late > 0.001) <= 3  # and the next ones on time (none owed back to back)
        finally:
            session.close()
    _unless_the_controller_missed_its_clock(lambda: realtime_link[:2], attempt, monkeypatch)


SILENT_PERIODS = 1.1  # a controller keeping its 1 kHz sends a new state in every window longer than a period (+ delivery)


def _unless_the_controller_missed_its_clock(start, attempt, monkeypatch, tries: int = 3):
    """`attempt(address)`'s result, on the loopback `start()` gives: (process, address). A
    stale_sensor trip it fails on is ours unless the controller was silent then: the reads that
    tripped (the watchdog's three of one stamp) span more than SILENT_PERIODS periods, so nothing new
    came for that long, which a controller keeping 1 kHz never does. Reads bunched closer than that
    (a loop of ours catching up on one state) fail the test. The watchdog rightly trips on a silence,
    and a machine that is not the controller's own hardware makes them now and then (this VM: a bare
    1 kHz loop at SCHED_FIFO, alone, wakes up to 10 ms late in its bad spells; the loopback's own tick
    costs up to ~1 ms). Then it is tried again, `tries` times in all, and skipped if every try was
    spoiled so; the skip names each silence and what the loopback logged of it (`missed_cycles`)."""
    from haptics.safety import SafetyMonitor

    trips, trip = [], SafetyMonitor._trip

    def timed_trip(self, reason, t, detail=""):
        trips.append((time.monotonic(), reason))
        trip(self, reason, t, detail)
    monkeypatch.setattr(SafetyMonitor, "_trip", timed_trip)
    reads = _logged_reads(monkeypatch)
    spoiled = []
    for _ in range(tries):
        loopback, address = start()
        trips.clear()
        reads.clear()
        try:
            return attempt(address)
        except (AssertionError, SessionError) as failure:
            stale = [when for when, reason in trips if reason == "stale_sensor"]
            silent = _silence_before(reads, stale[0]) if stale else 0.0
            if "stale_sensor" not in str(failure) or silent <= SILENT_PERIODS * 1e-3:
                raise
            time.sleep(0.1)  # the loopback's late state gone out and logged
            logged = [late for sent, late in missed_cycles(loopback.missed_log) if stale[0] - 0.01 <= sent <= stale[0] + 0.01]
            spoiled.append(f"nothing new for {1e3 * silent:.1f} ms over the trip (the loopback logged states "
                           f"{', '.join(f'{1e3 * late:.1f}' for late in logged) or 'none'} ms late)")
    pytest.skip(f"the watchdog tripped on a silence of the loopback in all {tries} tries on this machine: "
                f"{'; '.join(spoiled)}")


def _silence_before(reads: list, tripped: float) -> float:
    """How long (s) the reads before `tripped` (monotonic) saw the stamp they ended on: from its
    first read to the last read before the trip. reads: (monotonic, stamp, ...) as `_logged_reads`."""
    before = [(when, stamp) for when, stamp, *_ in reads if when <= tripped]
    if not before:
        return 0.0
    last, stamp = before[-1]
    first = last
    for when, seen in reversed(before):
        if seen != stamp:
            break
        first = when
    return last - first


def test_only_a_silence_of_the_controller_is_blamed_on_the_machine():
    """The rule above: three reads of one stamp bunched within a period are ours (a loop catching
    up); spread over more, the controller sent nothing new for that long."""
    bunched = [(0.000, 7), (0.001, 8), (0.0019, 9), (0.00195, 9), (0.0020, 9)]
    spread = [(0.000, 7), (0.001, 8), (0.0020, 9), (0.0030, 9), (0.0040, 9), (0.0041, 10)]
    assert _silence_before(bunched, 0.00201) == pytest.approx(0.0001) and 0.0001 < SILENT_PERIODS * 1e-3
    assert _silence_before(spread, 0.00401) == pytest.approx(0.002) and 0.002 > SILENT_PERIODS * 1e-3
    assert _silence_before(spread, -1.0) == 0.0  # no read before the trip


def _logged_reads(monkeypatch, before=None) -> list:
    """(time.monotonic, state stamp, state) of every `UdpDriver.read`, `before()` called ahead of
    each (the clock of the trips' times and the loopback's log)."""
    from haptics.drivers.udp import UdpDriver

    reads, read = [], UdpDriver.read

    def logged(self):
        if before is not None:
            before()
        state = read(self)
        reads.append((time.monotonic(), state.stamp, state))
        return state
    monkeypatch.setattr(UdpDriver, "read", logged)
    return reads


@pytest.fixture
def still_link(tmp_path, start_loopback):
    """A lockstep loopback with nobody at its arm, the drawer's tool on it: (process, address, key file)."""
    key = new_key_file(tmp_path / "robot.key")
    return (*start_loopback(key, "--lockstep", tool_of="drawer"), key)


def _held_site_in_base(task, site: str) -> np.ndarray:
    """The site's position in the robot's base frame, from the compiled scene's own kinematics."""
    import mujoco

    from haptics.robot.rotations import quat_to_matrix
    from tasks.compile import compile_task

    scene = compile_task(task)
    data = scene.make_data()
    mujoco.mj_kinematics(scene.model, data)
    base = task.spec.robot.base
    return quat_to_matrix(base.quat).T @ (data.site(site).xpos - np.asarray(base.pos, float))


@pytest.mark.slow
def test_the_approach_brings_the_real_arm_to_the_drawer_handle_slowly_and_the_session_then_starts_there(
        still_link, monkeypatch):
    """`build(..., approach=True)`: the arm streams to the start the simulation would use, the tool's
    speed within the approach's limit on the way, and the drawer's coupling then starts at rest
    (without it, the 3 kN/m coupling would pull the tool the whole way at once)."""
    from haptics.drivers.lockstep import LockstepUdpDriver
    from haptics.forces import WrenchProcessor
    from haptics.robot.rotations import quat_to_matrix
    from studio.session.approach import APPROACH_SPEED_M_S, ARRIVED_M

    _, address, key = still_link
    tools, raw_forces, hand_forces = [], [], []
    read, step_quat = LockstepUdpDriver.read, WrenchProcessor.step_quat

    def recorded_read(self):
        state = read(self)
        tools.append(np.asarray(state.flange_pos) + quat_to_matrix(state.flange_quat) @ np.array([0.0, 0.0, 0.08]))
        raw_forces.append(np.asarray(state.wrench_sensor[:3], float))
        return state

    def recorded_step(self, raw, quat):
        hand = step_quat(self, raw, quat)
        hand_forces.append(float(np.linalg.norm(hand[:3])))
        return hand
    monkeypatch.setattr(LockstepUdpDriver, "read", recorded_read)
    monkeypatch.setattr(WrenchProcessor, "step_quat", recorded_step)
    task = templates.make("drawer")
    handle = _held_site_in_base(task, "drawer/grasp/handle")
    session = session_api.build(task, robot="udp", controller=address, key_file=key, human=None, lockstep=True,
                                approach=True)
    try:
        # the flange turned: the loopback's tool (0.3 kg, the task's) weighs differently in the sensor
        # frame, yet the approach felt no hand: its processor takes the task's model of the tool
        # (only tared, it would have felt the whole change)
        turned = float(np.linalg.norm(raw_forces[-1] - raw_forces[0]))
        assert turned > 1.5
        assert max(hand_forces) < 0.3 * turned
        path = np.array(tools)
        assert np.linalg.norm(path[0] - handle) > 0.3  # it started far from the handle
        assert np.linalg.norm(path[-1] - handle) < ARRIVED_M + 1e-3
        speeds = np.linalg.norm(np.diff(path, axis=0), axis=1) / 1e-3  # one state per 1 ms period
        assert 0.5 * APPROACH_SPEED_M_S < np.max(speeds) < 1.1 * APPROACH_SPEED_M_S
        session.run(0.5)
        assert session.loop.safety.tripped is None and session.stopped is None
        assert np.max(np.abs(session.loop.contact_wrench[:3])) < 20.0  # the coupling at rest, not ~900 N
        assert session.time == pytest.approx(0.5)  # the session's clock starts after the approach's
    finally:
        session.close()


@pytest.mark.slow
@pytest.mark.xdist_group("realtime")  # paced at 1 kHz: one real-time run at a time
def test_on_the_wall_clock_the_approach_streams_to_a_controller_on_its_own_clock_and_arrives(
        tmp_path, start_loopback, monkeypatch):
    """As against a real arm: the loopback runs free at 1 kHz (not lockstep) and the approach paces
    its set-points to the wall clock, through a stall of ours. It arrives at the drawer's handle with
    the tool's speed, by the controller's own sample times, within the approach's limit, and the
    session starts there."""
    from haptics.robot.rotations import quat_to_matrix
    from studio.session.approach import APPROACH_SPEED_M_S, ARRIVED_M

    key = new_key_file(tmp_path / "robot.key")
    count = [0]

    def stall_mid_way():  # a 6 ms stall of ours mid-way: the path goes on, no set-points back to back
        count[0] += 1
        if count[0] == 1500:
            time.sleep(0.006)
    reads = _logged_reads(monkeypatch, stall_mid_way)
    task = templates.make("drawer")
    handle = _held_site_in_base(task, "drawer/grasp/handle")

    def attempt(address):  # (each on a loopback of its own: its arm at home)
        reads.clear()
        count[0] = 0
        session = session_api.build(task, robot="udp", controller=address, key_file=key, human=None, approach=True)
        try:
            samples = {state.time: np.asarray(state.flange_pos) + quat_to_matrix(state.flange_quat) @ np.array(
                [0.0, 0.0, 0.08]) for _, _, state in reads}  # by the controller's timestamp: a repeat is one sample
            times = np.array(sorted(samples))
            path = np.array([samples[t] for t in times])
            assert np.linalg.norm(path[0] - handle) > 0.3  # it started far from the handle
            assert np.linalg.norm(path[-1] - handle) < ARRIVED_M + 1e-3
            # the speed over 20 ms of the controller's clock (a free-running link may skip a state or repeat one)
            window = np.searchsorted(times, times + 0.02)
            ok = window < len(times)
            speeds = np.linalg.norm(path[window[ok]] - path[ok], axis=1) / (times[window[ok]] - times[ok])
            assert 0.5 * APPROACH_SPEED_M_S < speeds.max() < 1.1 * APPROACH_SPEED_M_S
            assert times[-1] - times[0] > np.linalg.norm(path[0] - handle) / APPROACH_SPEED_M_S  # no faster on average
            session.run(0.3, realtime=True)
            assert session.loop.safety.tripped is None and session.stopped is None, session.loop.safety.tripped
            assert np.max(np.abs(session.loop.contact_wrench[:3])) < 20.0  # the coupling at rest
        finally:
            session.close()
    _unless_the_controller_missed_its_clock(lambda: start_loopback(key, tool_of="drawer"), attempt, monkeypatch)


@pytest.mark.slow
def test_a_hand_on_the_arm_stops_the_approach_which_names_the_force_and_the_distance_left(tmp_path, start_loopback):
    """A hand holds the loopback's flange where it is (a spring, up to 40 N): as the arm moves off,
    the force reaches the approach's 20 N limit, safety trips and the arm holds; the build fails."""
    key = new_key_file(tmp_path / "robot.key")
    _, address = start_loopback(key, "--lockstep", "--hand-reach", "0,0,0", tool_of="drawer")
    with pytest.raises(session_api.SessionError,
                       match=r"robot: the approach stopped: safety tripped 'force' \(a force of (\d+\.\d) N at the "
                             r"tool; the approach stops at 20 N\), with the tool (\d\.\d{3}) m from the held site "
                             r"'drawer/grasp/handle'; the arm holds") as stopped:
        session_api.build(templates.make("drawer"), robot="udp", controller=address, key_file=key, human=None,
                          lockstep=True, approach=True)
    text = str(stopped.value)
    force = float(text.split("a force of ")[1].split(" N")[0])
    left = float(text.split("with the tool ")[1].split(" m")[0])
    assert 20.0 <= force < 25.0  # caught as it passed the limit (the hand's spring: 500 N/m)
    assert 0.3 < left  # stopped within a few cm of where it started


def test_an_approach_longer_than_its_limit_is_refused_before_anything_moves(still_link):
    from haptics.drivers.lockstep import LockstepUdpDriver
    from haptics.safety import SafetyLimits
    from haptics.forces import WrenchProcessor
    from haptics.robot.rotations import quat_to_matrix
    from studio.session.approach import APPROACH_MAX_M, ApproachError, approach

    _, address, key = still_link
    driver = LockstepUdpDriver(address, key)
    try:
        state = driver.wait_for_state(timeout_s=20.0)
        offset = np.array([0.0, 0.0, 0.08])
        tool = np.asarray(state.flange_pos) + quat_to_matrix(state.flange_quat) @ offset
        far = tool + np.array([APPROACH_MAX_M + 0.05, 0.0, 0.0])
        with pytest.raises(ApproachError, match=r"the tool is 0\.850 m from the held site 'x'; the "
                                                           r"approach moves it at most 0\.8 m: jog the arm nearer"):
            approach(driver, far, offset, (), SafetyLimits(), WrenchProcessor(), "x", realtime=False)
        assert driver.read().stamp == state.stamp  # no command sent: the lockstep arm did not step
    finally:
        driver.close()


@pytest.mark.slow
def test_a_controller_lost_during_the_approach_stops_it_and_the_build_fails_naming_the_link(still_link):
    """The controller killed a second into the approach: no answer within the driver's loss limit,
    so the approach stops (a hold sent if the link takes it) and the build fails, saying so."""
    controller, address, key = still_link
    threading.Timer(1.0, controller.kill).start()
    with pytest.raises(session_api.SessionError,
                       match=r"robot: the approach to the held site 'drawer/grasp/handle' stopped: the link was lost "
                             r"\(udp: no answer from"):
        session_api.build(templates.make("drawer"), robot="udp", controller=address, key_file=key, human=None,
                          lockstep=True, approach=True)


@pytest.mark.parametrize("name", templates.names())
def test_a_real_arm_s_tool_weighs_what_the_simulated_arm_s_tool_weighs(name):
    """On udp the controller reports no masses: the wrench processor takes the tool from the task's
    model of the arm, the same mass and centre of mass the simulated arm's sensor carries."""
    from studio.session.runtime import tool_load

    task = templates.make(name)
    session = session_api.build(task)
    try:
        simulated = session.loop.wrench_processor.settings.tool
    finally:
        session.close()
    real = tool_load(task)
    assert real.mass_kg == pytest.approx(simulated.mass_kg) and real.mass_kg > 0.1
    np.testing.assert_allclose(real.com_sensor_m, simulated.com_sensor_m, atol=1e-9)
