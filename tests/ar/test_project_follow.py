"""`rehab-studio project --session DIR --follow`: the projected view follows a session while it
runs (a `run --realtime` in a subprocess), by tailing its growing recording; the session's end ends
the follow; a session that dies is reported, not crashed on."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import tasks
from tasks.compile import compile_task

from studio.ar.output import LiveSessionSource, fixed_source
from studio.ar.setup import ArSetup
from studio.cli import main
from studio.recording import open_session

# real-time sessions in subprocesses, one at a time with the other such tests (each pins a CPU at SCHED_FIFO)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("realtime")]

def _start(task_path, folder, seconds):
    return subprocess.Popen([sys.executable, "-m", "studio", "run", str(task_path), "--realtime", "--seconds",
                             str(seconds), "--markers", "none", "-o", str(folder), "--json"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _source(small_task, folder, **kw):
    task = tasks.load(small_task)
    scene = compile_task(task)
    return scene, LiveSessionSource(scene, folder, fixed_source(ArSetup.from_task(task, small_task)), **kw)


def test_the_followed_arm_is_the_recorded_one_until_the_end(small_task, tmp_path):
    folder = tmp_path / "live"
    run = _start(small_task, folder, 2.5)
    try:
        scene, source = _source(small_task, folder)
        seen = []
        while not source.ended:
            frame = source(0.0)
            source.shown()
            if source.t is not None:
                seen.append((source.t, frame.qpos[scene.ids.arm_qpos].copy(), dict(frame.progress)))
            time.sleep(0.03)
        assert run.wait(60) == 0, run.stderr.read()
    finally:
        run.kill()
    assert source.status == "completed"
    recorded = open_session(folder)
    times, q = recorded.signal("robot.q")
    followed = np.array([t for t, _, _ in seen])
    assert len(np.unique(followed)) > 10 and np.all(np.diff(followed) >= 0)  # it moved with the session
    assert followed[0] < 1.0 and followed[-1] == times[-1]  # from early on to the very last tick
    for t, arm, progress in seen:  # every frame shows the recorded pose of its tick exactly
        np.testing.assert_array_equal(arm, q[np.searchsorted(times, t)])
        for gid, (_, value) in progress.items():
            done = [e.payload["progress"] for e in recorded.events("goal_progress") if e.payload["goal"] == gid]
            assert value == 0.0 or value in done
    assert source.report()["lag"]["frames"] > 0  # a real-time session: the lag is measured (benchmarks/ar.py)
    source.close()


def test_project_follow_writes_frames_until_the_session_ends(small_task, tmp_path, capsys):
    folder = tmp_path / "live"
    run = _start(small_task, folder, 6.0)  # (long enough to be followed for seconds after a slow set-up)
    try:
        code = main(["project", str(small_task), "--session", str(folder), "--follow", "--output",
                     str(tmp_path / "frames"), "--rate", "10", "--json"])
        run.wait(60)
    finally:
        run.kill()
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["followed"]["status"] == "completed" and result["followed"]["last_t"] == pytest.approx(5.999)
    assert result["frames"] == len(list((tmp_path / "frames").glob("*.png"))) > 3, result


def _children(pid):
    import psutil

    return psutil.Process(pid).children(recursive=True)


def test_a_dying_session_is_reported(small_task, tmp_path):
    # the session's own process killed: its recorder closes the recording as interrupted
    folder = tmp_path / "killed"
    run = _start(small_task, folder, 60)
    try:
        _, source = _source(small_task, folder)
        while source.t is None or source.t < 0.3:
            source(0.0)
            time.sleep(0.02)
        os.kill(run.pid, signal.SIGKILL)
        while not source.ended:
            source(0.0)
            time.sleep(0.05)
    finally:
        run.kill()
    assert source.status == "interrupted" and source.t >= 0.3
    # the session and its recorder killed: nothing closes the recording; the follow says it stalled
    folder = tmp_path / "both"
    run = _start(small_task, folder, 60)
    try:
        _, source = _source(small_task, folder, stale_s=1.0)
        while source.t is None or source.t < 0.3:
            source(0.0)
            time.sleep(0.02)
        for child in _children(run.pid):
            child.kill()
        os.kill(run.pid, signal.SIGKILL)
        while not source.ended:
            frame = source(0.0)
            time.sleep(0.05)
    finally:
        run.kill()
    assert source.status == "stalled" and frame.qpos is not None


def test_a_paused_session_is_waited_for_and_a_silent_running_one_stalls(small_task, tmp_path):
    """As a dashboard worker records it: ticks, a `pause` command (no ticks while paused), `start`."""
    from studio.recording import start_recording
    from studio.session.record import SIGNALS

    task = tasks.load(small_task)
    recording = start_recording(tmp_path / "s", list(SIGNALS), {"task": task.to_json()})
    writer = recording.writer()
    try:
        for i in range(50):
            writer.write(i / 1000, np.zeros(recording.width))
        writer.event(0.05, "command", {"kind": "pause", "value": None, "by": "ann", "t": 0.05})
        _, source = _source(small_task, tmp_path / "s", stale_s=0.3)
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:  # paused for 5 x stale_s: still followed
            source(0.0)
            time.sleep(0.05)
        assert not source.ended and source.paused and source.t == pytest.approx(0.049)
        writer.event(0.05, "command", {"kind": "start", "value": None, "by": "ann", "t": 0.05})
        while not source.ended:  # running again, yet nothing written: its worker died
            source(0.0)
            time.sleep(0.05)
        assert source.status == "stalled"
    finally:
        recording.close("interrupted")


def test_a_locked_events_database_is_read_next_frame_not_waited_for(small_task, tmp_path):
    """A frame never waits on the events database: while another connection holds it locked (as the
    recorder does while it creates it), the frame goes on without the new events, which the next reads."""
    import sqlite3
    import threading

    from studio.recording import start_recording
    from studio.recording.folder import EVENTS
    from studio.session.record import SIGNALS

    task = tasks.load(small_task)
    recording = start_recording(tmp_path / "s", list(SIGNALS), {"task": task.to_json()})
    writer = recording.writer()
    writer.write(0.0, np.zeros(recording.width))
    gid = task.goals[0]["id"]
    writer.event(0.0, "goal_progress", {"goal": gid, "progress": 0.5})
    while not open_session(tmp_path / "s").events("goal_progress"):
        time.sleep(0.01)
    os.kill(recording.recorder_pid, signal.SIGKILL)  # its connection gone: the lock below can be taken
    while recording.recorder_alive:
        time.sleep(0.01)
    _, source = _source(small_task, tmp_path / "s", stale_s=None)
    lock = sqlite3.connect(tmp_path / "s" / EVENTS, isolation_level=None, check_same_thread=False)
    lock.execute("PRAGMA locking_mode=EXCLUSIVE")
    lock.execute("BEGIN EXCLUSIVE")
    threading.Timer(1.0, lock.close).start()  # a frame that waited (sqlite's default: 5 s) would then read
    source(0.0)
    assert "locked" in source.last_error and source.progress[gid][1] == 0.0 and not source.ended
    time.sleep(1.2)  # (past the lock, and past EVENTS_EVERY_S: this frame reads the events)
    source(0.0)
    assert source.progress[gid][1] == 0.5
    source.close()
    recording.close("interrupted")
