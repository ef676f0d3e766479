"""kill -9 of the loop process of a --realtime session at 20 random (seeded) moments: the recording
opens (interrupted, closed by the recorder once it saw its parent gone) and holds every tick the
loop wrote before the kill, from the first on, none torn.

"Written before the kill" is read from the session's own shared-memory ring: the test attaches to
it (its name is in the recorder's command line) and reads the producer's head, the count of rows
the loop has written, just before and after the kill. That, not the wall clock, is the assertion:
a loop starved of CPU writes late, which is lateness (the loop's own figures and safety rule), not
loss; the gap between the kill and the last tick's start (its wall time from the `clock` event and
the tick's recorded lateness) is printed.

Cheap trials: one parent (tests/session/_run_server.py) has imported everything once and forks each
session, which runs `studio.cli.main(["run", ...])`: a trial costs the session's start-up (build,
recorder; ~1.3 s on a loaded machine), not the interpreter's and the imports' (~1.3 s more). Trials
run one after another: a --realtime session pins itself to one CPU at SCHED_FIFO where allowed, so
two at once only delay each other (measured: 65 s for two lanes, 39 s for one, at load 9).
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from studio.recording import open_session
from studio.recording.ring import SIG_HEAD, RingLayout, _Views, attach_segment

TRIALS = 20
SERVER = Path(__file__).with_name("_run_server.py")


class _Server:
    def __init__(self):
        self.proc = subprocess.Popen([sys.executable, str(SERVER)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     text=True, cwd=os.getcwd())

    def ask(self, line: str) -> str:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return self.proc.stdout.readline().strip()

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=30)


def _wait(predicate, what: str, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    while not (found := predicate()):
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)
    return found


def _recorder_ring(pid: int):
    """The layout of the session's ring, from its recorder's command line, once the recorder runs."""
    for child in psutil.Process(pid).children():
        try:
            cmdline = child.cmdline()
        except psutil.Error:
            continue
        if "studio.recording.recorder" in cmdline:
            return RingLayout(**json.loads(cmdline[-1])["layout"])
    return None


def _trial(server: _Server, folder: Path, k: int) -> dict:
    rng = np.random.default_rng([7, k])
    pid = int(server.ask("run " + json.dumps(["run", "bar_lift", "--realtime", "--seconds", "30", "-o", str(folder),
                                               "--json"])).split()[1])
    try:
        layout = _wait(lambda: _recorder_ring(pid), "the recorder")
        ring = _Views(attach_segment(layout.name), layout)  # outlives the session: the recorder and we map it
        _wait(lambda: int(ring.counters[SIG_HEAD]) >= 20, "the first ticks")
        time.sleep(rng.uniform(0.0, 0.5))  # the kill's random moment
        before = int(ring.counters[SIG_HEAD])
        killed_at = time.time()
        os.kill(pid, signal.SIGKILL)
    finally:
        assert server.ask(f"reap {pid}") in ("exit -9", "exit 0")
    written = int(ring.counters[SIG_HEAD])  # final: no one writes any more
    _wait(lambda: (folder / "summary.json").exists(), "the recorder to close", timeout=30.0)
    ring.release()
    return {"k": k, "folder": folder, "killed_at": killed_at, "before": before, "written": written}


def _check(trial: dict) -> float:
    """Asserts the trial's recording; returns the gap (s) between the last tick's start and the kill."""
    recorded = open_session(trial["folder"])
    assert recorded.status == "interrupted" and recorded.closed_cleanly, trial
    t, q = recorded.signal("robot.q")
    _, lateness = recorded.signal("loop.lateness")
    # the kill landed while we looked: within the 20 ms the recording must hold (this process may wait
    # for a CPU between reading the head and the kill while the session, at SCHED_FIFO, runs on)
    assert 0 <= trial["written"] - trial["before"] <= 20
    assert len(t) == trial["written"] > 0, f"trial {trial['k']}: {len(t)} ticks recorded of {trial['written']} written"
    np.testing.assert_allclose(t, np.arange(len(t)) * 1e-3, atol=1e-9)  # every tick from 0, in order
    assert np.all(np.isfinite(q)) and recorded.summary["dropped"] == 0
    clock = recorded.events("clock")[0].payload
    last_start = clock["wall_time_s"] + (t[-1] - clock["t"]) + lateness[-1, 0]
    return trial["killed_at"] - last_start


@pytest.mark.xdist_group("realtime")  # one real-time session at a time: each pins a CPU at SCHED_FIFO
@pytest.mark.slow
def test_kill_9_of_a_realtime_session_keeps_every_tick_written_before_it(tmp_path):
    started = time.perf_counter()
    server = _Server()
    try:
        trials = [_trial(server, tmp_path / f"s{k}", k) for k in range(TRIALS)]
    finally:
        server.close()
    gaps_ms = [1e3 * _check(trial) for trial in trials]
    print(f"{TRIALS} trials in {time.perf_counter() - started:.1f} s; ms from the last tick's start to the kill: "
          f"median {np.median(gaps_ms):.1f}, max {np.max(gaps_ms):.1f}")
