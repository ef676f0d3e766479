"""kill -9 of the loop process of a --realtime session at random moments: the recording opens
(interrupted) and holds every tick up to no more than 20 ms before the kill. The session's `clock`
event ties session time to the wall clock, which gives the session time of the kill."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from studio.recording import open_session

TRIALS = 10
MARGIN_S = 0.020


def _trial(folder, rng):
    proc = subprocess.Popen([sys.executable, "-m", "studio", "run", "bar_lift", "--realtime", "--seconds", "30",
                             "-o", str(folder), "--json"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not (folder / "signals.mcap").exists() or (folder / "signals.mcap").stat().st_size < 4096:
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.01)
    time.sleep(rng.uniform(0.1, 0.6))
    killed_at = time.time()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    return killed_at


@pytest.mark.slow
def test_kill_9_of_a_realtime_session_keeps_everything_up_to_20_ms_before(tmp_path):
    rng = np.random.default_rng(7)
    for k in range(TRIALS):
        folder = tmp_path / f"s{k}"
        killed_at = _trial(folder, rng)
        time.sleep(0.5)  # the recorder drains what the ring holds, then ends
        recorded = open_session(folder)
        assert recorded.status == "interrupted"
        clock = recorded.events("clock")[0].payload
        t, q = recorded.signal("robot.q")
        due = clock["t"] + (killed_at - clock["wall_time_s"])  # the session time at the kill
        assert len(t) > 0 and np.all(np.diff(t) > 0) and np.all(np.isfinite(q))
        assert t[-1] >= due - MARGIN_S, f"trial {k}: last tick {t[-1]:.3f} s, killed at {due:.3f} s"
