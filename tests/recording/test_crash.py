"""kill -9 at random moments: the recording opens as the kill left it, and once the owner has
replaced the recorder (`Recording.supervise`) it holds every row the producer wrote before the kill.

Real processes: a synthetic 1 kHz producer (tests/recording/_producer.py, real time) writes through
the ring; the recorder process drains it. Even trials kill the recorder while the producer runs;
odd trials kill the producer and then, 0-30 ms later, the recorder too (a loop process and its
recorder killed; the owner lives, as the dashboard's does). The torn file reads as a prefix; what
the killed recorder had not yet written was still in the ring, and the next recorder writes it into
the next segment. The producer's last written time is read from a side file it maps, which
outlives it.
"""

import json
import mmap
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

import studio
from studio.recording import SignalSpec, open_session, start_recording

PRODUCER = Path(__file__).with_name("_producer.py")
SPECS = [SignalSpec("robot.position", 3, "m"), SignalSpec("robot.velocity", 3, "m/s"),
         SignalSpec("sensor.wrench", 6, "N"), SignalSpec("patient.position", 3, "m")]
WIDTH = 15
TRIALS = 20


def _start_producer(rec, side_path: Path) -> subprocess.Popen:
    root = str(Path(studio.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=root)
    return subprocess.Popen([sys.executable, str(PRODUCER), json.dumps(asdict(rec.layout)), str(side_path)],
                            env=env, stdin=subprocess.DEVNULL)


def _wait(predicate, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


def _trial(tmp_path: Path, k: int, rng) -> dict:
    side_path = tmp_path / f"side{k}"
    side_path.write_bytes(np.float64(-2.0).tobytes())
    with open(side_path, "r+b") as f:
        side = np.ndarray((1,), np.float64, mmap.mmap(f.fileno(), 8))
    rec = start_recording(tmp_path / f"s{k}", SPECS, {"trial": k})
    producer = _start_producer(rec, side_path)
    try:
        _wait(lambda: side[0] >= 0)
        time.sleep(rng.uniform(0.1, 0.5))
        if k % 2 == 0:
            last_t = float(side[0])  # everything up to here is in the ring
            os.kill(rec.recorder_pid, signal.SIGKILL)
        else:
            os.kill(producer.pid, signal.SIGKILL)
            producer.wait()
            last_t = float(side[0])
            time.sleep(rng.uniform(0.0, 0.03))
            os.kill(rec.recorder_pid, signal.SIGKILL)
        rec._process.wait()
        session = open_session(tmp_path / f"s{k}")  # before anything closes: as a crash leaves it
        torn_t = _check_rows(session)
        assert session.summary is None and session.status == "interrupted"
        assert rec.supervise()  # the owner replaces the recorder; it goes on from the ring
    finally:
        producer.kill()
        producer.wait()
        summary = rec.close("interrupted")
    final = open_session(tmp_path / f"s{k}")
    t = _check_rows(final)
    assert summary.closed_cleanly and final.summary["segments"] == ["signals.mcap", "signals.1.mcap"]
    assert [e.payload["reason"] for e in final.events("fault")] == ["recorder_lost"]
    return {"last_t": last_t, "torn_t": float(torn_t[-1]) if len(torn_t) else -1.0,
            "recorded_t": float(t[-1]) if len(t) else -1.0}


def _check_rows(session) -> np.ndarray:
    """The rows are the producer's, every tick from 0 on, none torn; returns their times."""
    t, position = session.signal("robot.position")
    _, wrench = session.signal("sensor.wrench")
    np.testing.assert_allclose(t, np.arange(len(t)) * 1e-3, atol=1e-9)
    expected = np.sin((np.arange(len(t)) * 1e-3)[:, None] + np.arange(WIDTH))
    np.testing.assert_array_equal(position, expected[:, 0:3])
    np.testing.assert_array_equal(wrench, expected[:, 6:12])
    return t


@pytest.mark.slow
def test_kill_9_at_random_moments_loses_nothing_the_ring_held(tmp_path):
    rng = np.random.default_rng(10)
    results = [_trial(tmp_path, k, rng) for k in range(TRIALS)]
    torn_ms = [1e3 * (r["last_t"] - r["torn_t"]) for r in results]
    lost_ms = [1e3 * (r["last_t"] - r["recorded_t"]) for r in results]
    print("ms not yet on disk at the kill, per trial:", np.round(torn_ms, 1).tolist())
    assert all(lost < 1e-6 for lost in lost_ms), f"ms lost per trial: {np.round(lost_ms, 1).tolist()}"


def test_a_killed_owner_lets_the_recorder_drain_and_close_as_interrupted(tmp_path):
    import psutil

    root = str(Path(studio.__file__).resolve().parents[1])
    owner = subprocess.Popen([sys.executable, str(PRODUCER.with_name("_owner.py")), str(tmp_path / "s"), "300"],
                             env=dict(os.environ, PYTHONPATH=root), stdout=subprocess.PIPE, text=True)
    try:
        recorder = psutil.Process(int(owner.stdout.readline()))
    finally:
        owner.kill()  # SIGKILL
        owner.wait()
    recorder.wait(30)  # it sees its parent gone, drains the ring and closes every file
    session = open_session(tmp_path / "s")
    assert session.closed_cleanly and session.status == "interrupted"
    t, values = session.signal("robot.position")
    np.testing.assert_array_equal(values[:, 0], np.arange(300.0))
    assert session.events("mode")[0].payload == {"mode": "practice"}
