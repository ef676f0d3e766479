"""What recording costs a session (issue 10's recording figures).

    python benchmarks/recording.py [--ticks 600000] [--speed 5] [--disk-seconds 30]

A paced producer in this process (gc frozen and disabled, as in the loop process) writes one row per
tick of a realistic 78-wide session (joint angles, velocities and torques, tool pose and twist, raw and
processed wrench, contact and admittance wrenches, patient and therapist, model, goal, lateness) into
the ring; the real recorder process drains it. Prints:
- producer side per tick, the time `RingWriter.write` takes: mean, p50, p99, max (goals: mean <= 10 us,
  p99 <= 50 us), and the rows dropped (goal: 0 over 600,000 ticks);
- disk per second of session (goal <= 0.5 MB/s), for float64 storage (lossless: float64 samples
  hardly compress, ~7.7 bytes each), for the measured signals stored as float32
  (`SignalSpec(dtype="float32")`) and for every signal as float32;
- the recorder's CPU share: its CPU time (after its start-up) over the wall time of the run, as a share
  of one core, in the paced run and in a 1 kHz real-time run (`--realtime-seconds`).

`--speed 5` paces the ticks at 5x real time (the session's fast mode; 600,000 ticks in 2 minutes);
`--speed 1` is the real-time loop. The signals are synthetic but shaped like a session's: smooth
motions plus sensor noise, so they compress like real ones.
"""
from __future__ import annotations

import argparse
import gc
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# benchmarks/ holds an lfd.py: keep this folder off the path so the lfd package (unit checks) is found.
sys.path = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
from studio.recording import SignalSpec, start_recording  # noqa: E402

GOAL_MEAN_US, GOAL_P99_US, GOAL_MB_S = 10.0, 50.0, 0.5
RATE_HZ = 1000.0
# (name, size, unit, measured: stored as float32 in the float32 variant)
SESSION = [("robot.q", 7, "rad", True), ("robot.dq", 7, "rad/s", True), ("robot.tau", 7, "N*m", True),
           ("robot.position", 3, "m", False), ("robot.orientation", 4, "", False),
           ("robot.tool_velocity", 6, "m/s", False), ("sensor.wrench_raw", 6, "N", True),
           ("sensor.wrench", 6, "N", True), ("contact.wrench", 6, "N", False),
           ("admittance.command", 6, "m/s", False), ("patient.position", 3, "m", True),
           ("patient.force", 3, "N", True), ("therapist.position", 3, "m", True), ("model.target", 6, "m", False),
           ("model.force", 3, "N", False), ("goal.progress", 1, "", False), ("loop.lateness", 1, "s", False)]


STORAGE = ("float64", "measured as float32", "all float32")


def specs(storage: str = "float64") -> list[SignalSpec]:
    """The session's signals; `storage` says which are stored as float32 (see STORAGE)."""
    def dtype(measured: bool) -> str:
        return "float32" if storage == "all float32" or (measured and storage == "measured as float32") else "float64"
    return [SignalSpec(n, k, u, dtype(m)) for n, k, u, m in SESSION]


def session_rows(n: int, seed: int = 0) -> np.ndarray:
    """n ticks of smooth motions (0.2-1.5 Hz) with sensor-like noise on the measured signals."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE_HZ
    cols = []
    for _, size, _, measured in SESSION:
        f = rng.uniform(0.2, 1.5, size)
        a = rng.uniform(0.05, 20.0, size)
        block = a * np.sin(2 * np.pi * f * t[:, None] + rng.uniform(0, 6, size))
        if measured:
            block += 0.002 * a * rng.standard_normal((n, size))
        cols.append(block)
    return np.hstack(cols)


def run(folder: Path, ticks: int, speed: float, storage: str) -> dict:
    table = session_rows(20_000)
    rec = start_recording(folder, specs(storage), {"parameters": {"benchmark": True}})
    writer = rec.writer()
    costs = np.empty(ticks, dtype=np.int64)
    period = 1.0 / (RATE_HZ * speed)
    gc.collect()
    gc.freeze()
    gc.disable()
    clock = time.perf_counter_ns
    cpu_at_start = _cpu_seconds(rec.recorder_pid)  # after its start-up (imports, files)
    start = time.perf_counter()
    try:
        for k in range(ticks):
            ahead = start + k * period - time.perf_counter()
            if ahead > 0:  # sleep, not spin: the recorder shares the 2 cores (late ticks catch up)
                time.sleep(ahead)
            row = table[k % len(table)]
            t0 = clock()
            writer.write(k / RATE_HZ, row)
            costs[k] = clock() - t0
            if k % 1000 == 0:
                writer.event(k / RATE_HZ, "goal_progress", {"goal": "g", "progress": k / ticks})
    finally:
        gc.enable()
        gc.unfreeze()
    wall = time.perf_counter() - start
    recorder_cpu = _cpu_seconds(rec.recorder_pid) - cpu_at_start
    summary = rec.close()
    us = costs / 1e3
    size = sum(p.stat().st_size for p in folder.iterdir())
    return {"ticks": ticks, "width": rec.width, "dropped": summary.dropped, "recorded": summary.ticks,
            "mean_us": float(us.mean()), "p50_us": float(np.percentile(us, 50)),
            "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max()),
            "mb_per_s": size / 1e6 / (ticks / RATE_HZ), "wall_s": wall,
            "recorder_cpu_share": recorder_cpu / wall}


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process, from /proc (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ticks", type=int, default=600_000)
    parser.add_argument("--speed", type=float, default=5.0, help="pace as a multiple of real time (1 = real time)")
    parser.add_argument("--disk-seconds", type=float, default=30.0,
                        help="session seconds of the float32-storage disk runs")
    parser.add_argument("--realtime-seconds", type=float, default=30.0,
                        help="seconds of the 1 kHz real-time run that measures the recorder's CPU share")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="rehab-recording-bench-"))
    try:
        main_run = run(root / "main", args.ticks, args.speed, STORAGE[0])
        disk = {storage: run(root / f"disk{i}", int(args.disk_seconds * RATE_HZ), args.speed, storage)
                for i, storage in enumerate(STORAGE[1:], 1)}
        realtime = run(root / "realtime", int(args.realtime_seconds * RATE_HZ), 1.0, STORAGE[0])
    finally:
        shutil.rmtree(root, ignore_errors=True)
    r = main_run
    print(f"recording, {r['width']} float64 per tick, {r['ticks']} ticks at {args.speed:g}x real time "
          f"({r['wall_s']:.0f} s wall)")
    print(f"  producer RingWriter.write per tick: mean {r['mean_us']:.2f} us (goal <= {GOAL_MEAN_US:g}), "
          f"p50 {r['p50_us']:.2f}, p99 {r['p99_us']:.2f} us (goal <= {GOAL_P99_US:g}), max {r['max_us']:.0f} us")
    print(f"  rows dropped: {r['dropped']} of {r['ticks']} (goal 0); rows in the MCAP: {r['recorded']}")
    print(f"  disk, float64 storage: {r['mb_per_s']:.3f} MB per session second (goal <= {GOAL_MB_S:g})")
    for storage, d in disk.items():
        print(f"  disk, {storage} storage: {d['mb_per_s']:.3f} MB per session second ({d['ticks']} ticks, "
              f"dropped {d['dropped']})")
    print(f"  recorder CPU (after its start-up): {100 * r['recorder_cpu_share']:.1f} % of one core at "
          f"{args.speed:g}x real time; {100 * realtime['recorder_cpu_share']:.1f} % at 1 kHz real time "
          f"({realtime['ticks']} ticks; write mean {realtime['mean_us']:.2f} us, p99 {realtime['p99_us']:.2f} us, "
          f"dropped {realtime['dropped']})")


if __name__ == "__main__":
    main()
