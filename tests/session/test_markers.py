"""Arm markers recorded into sessions (issue 11, ch. 7 / Appendix D): a live UDP stream replayed by
`rehab-studio markers replay` lands in the recording exactly as sent; a sim session's markers are
its virtual patient's arm; `export --to csv` writes the markers CSV and `compare arm` reads
session folders straight away."""
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from studio.ar.markers import read_marker_csv, session_markers, write_marker_csv
from studio.cli import main
from studio.recording import open_session


def _sim_session(folder, seed):
    from tasks import templates

    import studio.session as api
    from studio.session.runtime import run_recorded

    session = api.build(templates.make("painting_wall"), seed=seed)
    run_recorded(session, folder, 3.0, {"seed": seed})
    session.close()
    return folder


@pytest.fixture(scope="module")
def sim_sessions(tmp_path_factory):
    root = tmp_path_factory.mktemp("marker_sessions")
    return _sim_session(root / "a", 0), _sim_session(root / "b", 1)


def test_sim_markers_are_the_virtual_arm(sim_sessions):
    from tasks import templates

    import studio.session as api
    from studio.session.arm import ArmModel, session_geometry
    from studio.session.body import FOREARM_M, UPPER_ARM_M

    recorded = open_session(sim_sessions[0])
    assert recorded.metadata["markers"]["source"] == "virtual" and recorded.units["markers.position"] == "m"
    times, pos, vis = session_markers(recorded)
    assert len(times) == 60 and np.allclose(np.diff(times), 0.05) and vis.all()  # 20 Hz for 3 s
    # the hand marker is the tool's working point, in the world frame (robot.tool_position is base)
    task = templates.make("painting_wall")
    session = api.build(task, seed=0)
    t, tool = recorded.signal("robot.tool_position")
    at = np.searchsorted(t, times)
    assert np.allclose(pos[:, 0], session.base_pos + tool[at] @ session.base_rot.T, atol=1e-12)
    # the two links keep their lengths (the hand is within reach on this wall)
    assert np.allclose(np.linalg.norm(pos[:, 1] - pos[:, 2], axis=1), UPPER_ARM_M, atol=1e-9)
    assert np.allclose(np.linalg.norm(pos[:, 0] - pos[:, 1], axis=1), FOREARM_M, atol=1e-9)
    # and the same arm, fed the recorded hand and patient force, gives the recorded elbow and shoulder
    up, rest = session_geometry(session)
    arm = ArmModel(rest, up, np.random.default_rng(0))
    _, force = recorded.signal("patient.force")
    expect = np.array([arm.markers(tool[i], force[i], 0.05) for i in at]).reshape(-1, 3, 3)
    world = session.base_pos + expect @ session.base_rot.T
    session.close()
    assert np.allclose(pos, world, atol=1e-12)


def test_export_csv_writes_the_markers_compare_reads(sim_sessions, tmp_path, capsys):
    out = tmp_path / "a.csv"
    assert main(["export", str(sim_sessions[0]), "--to", "csv", "-o", str(out), "--json"]) == 0
    notes = json.loads(capsys.readouterr().out)["notes"]
    assert any("a.markers.csv" in n for n in notes)
    times, pos, vis = read_marker_csv(tmp_path / "a.markers.csv")
    t0, p0, v0 = session_markers(sim_sessions[0])
    assert np.allclose(times, t0, atol=1e-6) and np.allclose(pos, p0, atol=1e-6) and (vis == v0).all()


def test_compare_arm_reads_two_sessions(sim_sessions, tmp_path, capsys):
    a, b = sim_sessions
    assert main(["compare", "arm", "--real", str(a), "--robot", str(b), "-o", str(tmp_path / "r"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["whole_dataset"]["h2e"]["n1"] == 60 and result["whole_dataset"]["h2e"]["n2"] == 60


def test_compare_arm_refuses_a_session_without_markers(tmp_path, sim_sessions):
    from tasks import templates

    import studio.session as api
    from studio.session.runtime import run_recorded

    session = api.build(templates.make("painting_wall"), markers="none")
    run_recorded(session, tmp_path / "none", 0.2, {})
    session.close()
    proc = subprocess.run([sys.executable, "-m", "studio", "compare", "arm", "--real", str(sim_sessions[0]),
                           "--robot", str(tmp_path / "none"), "-o", str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "0 usable frame" in proc.stderr, proc.stderr


@pytest.mark.xdist_group("realtime")  # one real-time session at a time: each pins a CPU at SCHED_FIFO
@pytest.mark.slow  # a real-time session in a subprocess
def test_a_udp_stream_is_recorded_as_sent(tmp_path):
    rng = np.random.default_rng(3)
    n = 30
    times = np.arange(n) / 20.0
    sent = rng.uniform(-1.0, 2.0, (n, 3, 3)).round(6)  # the CSV's precision: what is sent is what was written
    visible = rng.random((n, 3)) > 0.2
    write_marker_csv(tmp_path / "stream.csv", times, sent, visible)
    folder = tmp_path / "live"
    session = subprocess.Popen([sys.executable, "-m", "studio", "run", "painting_wall", "--realtime", "--seconds",
                                "120", "--markers", "udp://127.0.0.1:0", "-o", str(folder), "--json"],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = session.stderr.readline()
        assert "arm markers from udp://127.0.0.1:" in line, line
        port = int(line.rsplit(":", 1)[1])
        bad = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for packet in (b"short", np.full(12, np.nan).tobytes(), np.full(12, 2.0).tobytes()):
            bad.sendto(packet, ("127.0.0.1", port))  # wrong length, not finite, visible not 0/1
        bad.close()
        replay = subprocess.run([sys.executable, "-m", "studio", "markers", "replay", str(tmp_path / "stream.csv"),
                                 "--to", f"127.0.0.1:{port}"], capture_output=True, text=True, timeout=60)
        assert replay.returncode == 0, replay.stderr
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not (  # all recorded (what came before the start was queued)
                (folder / "signals.mcap").is_file() and len(session_markers(folder)[0]) >= n):
            time.sleep(0.2)
        os.kill(session.pid, signal.SIGINT)  # Ctrl-C: a clean stop, recorded as interrupted
        out, err = session.communicate(timeout=120)
    finally:
        session.kill()
    assert session.returncode == 0, err
    assert json.loads(out)["markers"]["rejected"] == 3
    recorded = open_session(folder)
    got_t, got, got_vis = session_markers(recorded)
    assert len(got_t) == n and np.all(np.diff(got_t) > 0)
    assert np.allclose(got, sent, rtol=0, atol=1e-12) and (got_vis == visible).all()  # metres, world frame
    assert recorded.signal("markers.rejected")[1][-1, 0] == 3
    assert recorded.events("markers")[0].payload["rejected"] == 3
    assert recorded.metadata["markers"]["source"] == f"udp://127.0.0.1:{port}"


def test_bad_marker_source_is_refused_in_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "studio", "run", "drawer", "--markers", "udp://nowhere",
                           "-o", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--markers" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_a_replayed_marker_file_is_recorded_at_its_own_timing(tmp_path):
    from tasks import templates

    import studio.session as api
    from studio.session.runtime import run_recorded

    times = np.arange(0.0, 0.9, 0.05)
    pos = np.random.default_rng(1).normal(0.0, 0.3, (len(times), 3, 3)).round(6)
    write_marker_csv(tmp_path / "m.csv", times + 7.0, pos, np.ones((len(times), 3), bool))  # any start time
    session = api.build(templates.make("drawer"), markers=str(tmp_path / "m.csv"))
    run_recorded(session, tmp_path / "s", 1.0, {})
    session.close()
    got_t, got, vis = session_markers(tmp_path / "s")
    assert np.allclose(got, pos, atol=1e-12) and vis.all()
    assert np.all(np.abs(got_t - times) <= 0.01 + 1e-9)  # each at its time, within one 100 Hz poll
