"""Telerobotic demonstration as a session feature (`studio.session.telerobot`): the slave follows
the master by haptics.teleop's own position mapping, the reflected force reaches the master's
motors, the passivity observer's energy stays non-negative with a passive task side, and the
master is recorded by name with units for `learn`."""
import subprocess
import sys

import numpy as np
import pytest

from haptics.teleop import Teleoperation, TeleopScaling
from studio.cli import main
from studio.recording import open_session
from studio.session import SessionError, build
from studio.session.demos import read_session_demonstration
from studio.session.humans import Reach, Waypoint
from studio.session.runtime import run_recorded
from studio.session.telerobot import TELEROBOT_SIGNALS, TelerobotSettings
from tasks import templates

SETTINGS = TelerobotSettings(position_scale=2.0, force_scale=0.5)


def _compliant_drawer():
    from tasks.document import Task

    document = templates.make("drawer").to_json()
    document["robot"]["admittance"]["damping_n_s_per_m"] = [300.0] * 3  # ch. 6's: the slave can follow
    return Task.from_json(document)


@pytest.fixture(scope="module")
def drawer_recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tele") / "drawer"
    session = build(_compliant_drawer(), mode="demonstrate", demonstration="telerobotic", telerobot=SETTINGS, seed=4)
    anchor = session.telerobot.anchor.copy()
    status, _ = run_recorded(session, folder, 3.0, {"mode": "demonstrate"})
    session.close()
    assert status == "completed" and session.loop.safety.tripped is None
    return open_session(folder), session, anchor


def test_the_slave_target_is_haptics_teleops_mapping_of_the_master_and_the_robot_follows_it(drawer_recording):
    recorded, session, anchor = drawer_recording
    _, master = recorded.signal("master.position")
    _, target = recorded.signal("teleop.slave_target")
    _, tool = recorded.signal("robot.tool_position")
    own = Teleoperation(TeleopScaling(position_scale=2.0, force_scale=0.5), compliance=None, passivity=None)
    own.engage(np.zeros(3), np.eye(3), anchor, np.eye(3))
    # the target of tick k is the mapping of the master before that tick's step (row k-1)
    expected = np.array([own.slave_target(m, np.eye(3))[0] for m in master[:-1]])
    np.testing.assert_allclose(target[1:], expected, atol=1e-12)
    axis = session.primary.axis
    moved = np.abs((target - anchor) @ axis)
    assert moved.max() > 0.01  # the therapist opened the drawer through the master, 2x scaled
    lag = np.abs((tool - target) @ axis)[500:]
    assert np.mean(lag) < 0.25 * moved.max()  # and the robot at the handle followed it


def test_the_reflected_force_reaches_the_master_scaled_and_limited(drawer_recording):
    recorded, session, _ = drawer_recording
    _, felt = recorded.signal("master.force")
    _, contact = recorded.signal("contact.force")
    _, patient = recorded.signal("patient.force")
    _, damping = recorded.signal("teleop.passivity_damping")
    load = contact[1:] + patient[:-1]  # the sensed load: this tick's contact, the patient's last force
    expected = 0.5 * load
    norm = np.linalg.norm(expected, axis=1, keepdims=True)
    limit = session.telerobot.master.device.max_force_n
    expected = np.where(norm > limit, expected * limit / np.maximum(norm, 1e-12), expected)
    idle = damping[1:, 0] == 0.0
    assert idle.sum() > 100 and np.abs(expected[idle]).max() > 1.0
    np.testing.assert_allclose(felt[1:][idle], expected[idle], atol=1e-9)


def test_passivity_holds_with_a_passive_task_side():
    """Without the patient's spring (an active source) the drawer is passive: the observer's energy
    at the master port stays >= 0 while the therapist opens it through the master."""
    session = build(_compliant_drawer(), mode="demonstrate", demonstration="telerobotic",
                    telerobot=TelerobotSettings(force_scale=1.0), seed=1)
    scenario = session.primary
    scenario.patient_force = lambda t, x, v: np.zeros(3)
    scenario.therapist_plan = Reach(scenario.handle, [Waypoint(scenario.handle + 0.06 * scenario.axis, 1e9)], 0.05,
                                    start_time=0.2)
    energies = []
    session.listeners.append(lambda s: energies.append(s.telerobot.teleop.observer.energy))
    session.run(3.0)
    session.close()
    assert scenario.opening() > 0.03
    assert min(energies) >= -1e-9


def test_the_master_is_recorded_by_name_with_units_for_learn(drawer_recording):
    recorded, _, _ = drawer_recording
    for name, width, unit in TELEROBOT_SIGNALS:
        t, values = recorded.signal(name)
        assert values.shape == (3000, width) and recorded.units[name] == unit
    demo, _ = read_session_demonstration(recorded.folder)
    assert {"master.position", "master.force", "teleop.slave_target"} <= set(demo.names)


def test_the_bar_far_end_follows_the_slave():
    session = build(templates.make("bar_lift"), mode="demonstrate", demonstration="telerobotic", seed=2)
    rows = []
    session.listeners.append(lambda s: rows.append((s.telerobot.slave_target[2], s.primary.bar.pivot[2],
                                                    s.primary.therapist_z)))
    session.run(2.0)
    session.close()
    target, pivot, wanted = np.array(rows).T
    np.testing.assert_allclose(pivot, target, atol=1e-12)
    assert np.ptp(wanted) > 0.01 and np.abs(pivot[-500:] - wanted[-500:]).mean() < 0.5 * np.ptp(wanted)


@pytest.mark.parametrize("kwargs, words", [
    ({"mode": "practice", "demonstration": "telerobotic"}, "mode 'demonstrate'"),
    ({"mode": "demonstrate", "demonstration": "by_post"}, "demonstration: must be one of"),
])
def test_refusals_name_the_field(kwargs, words):
    with pytest.raises(SessionError, match=words):
        build(templates.make("drawer"), **kwargs)


def test_a_task_without_a_slave_side_is_refused():
    with pytest.raises(SessionError, match="paint_coverage"):
        build(templates.make("painting_wall"), mode="demonstrate", demonstration="telerobotic")


def test_run_via_telerobot_records_the_master(tmp_path, capsys):
    folder = tmp_path / "s"
    assert main(["run", "bar_lift", "--mode", "demonstrate", "--via", "telerobot", "--seconds", "1", "-o",
                 str(folder), "--json"]) == 0
    recorded = open_session(folder)
    assert recorded.metadata["parameters"]["demonstration"] == "telerobotic"
    assert recorded.signal("master.position")[1].shape == (1000, 3)
    proc = subprocess.run([sys.executable, "-m", "studio", "run", "drawer", "--via", "telerobot", "-o",
                           str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--via" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_the_same_seed_gives_the_same_telerobotic_demonstration():
    def master_path(seed):
        session = build(templates.make("bar_lift"), mode="demonstrate", demonstration="telerobotic", seed=seed)
        path = []
        session.listeners.append(lambda s: path.append(s.telerobot.master.position.copy()))
        session.run(0.5)
        session.close()
        return np.array(path)

    first = master_path(7)
    assert np.array_equal(first, master_path(7)) and not np.array_equal(first, master_path(8))
