"""Patient sessions: what a tick costs, how fast the simulation runs, real-time lateness.

    python benchmarks/session.py [--quick]

Prints, per template: the whole session tick with recording on (driver read, wrench processing,
contact, admittance, learnt model, goals, safety, virtual humans, record) as wall and CPU time
p50/p99; what recording adds per tick; fast-mode speed (simulated / wall seconds) at 10 s and 60 s
(the cost per simulated second should not grow); disk rate. Then real-time lateness p50/p99/max
over a short run with the loop set up for real time (gc frozen, pinned, SCHED_FIFO if allowed).
Goal: tick compute p99 <= 150 us; fast mode >= 5x real time. On a machine other jobs load the
wall figures grow; the CPU figures much less.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tasks import templates  # noqa: E402

import studio.session as session_api  # noqa: E402
from studio.session import realtime, record  # noqa: E402


def tick_costs(session, n: int) -> tuple[np.ndarray, np.ndarray]:
    wall, cpu = np.empty(n), np.empty(n)
    step, perf, proc = session.step, time.perf_counter_ns, time.process_time_ns
    for i in range(n):
        w0, c0 = perf(), proc()
        step()
        cpu[i], wall[i] = proc() - c0, perf() - w0
    return wall / 1e3, cpu / 1e3  # us


def fmt(a) -> str:
    return f"p50 {np.percentile(a, 50):6.1f} us  p99 {np.percentile(a, 99):7.1f} us"


def _timed_record_task(session) -> list:
    """Wrap the scheduler's record task to time each of its runs (ns)."""
    costs = []
    task = next(t for t in session.loop.scheduler._tasks if t.name == "record")
    inner, perf = task.fn, time.perf_counter_ns

    def timed(t):
        t0 = perf()
        inner(t)
        costs.append(perf() - t0)
    task.fn = timed
    return costs


def per_template(name: str, ticks: int, folder: Path) -> None:
    session = session_api.build(templates.make(name))
    session.run(1.0)  # past the start (tare, ramp)
    bare_wall, bare_cpu = tick_costs(session, ticks)
    recorder = record.start(folder / f"{name}-bench", session, {"benchmark": True})
    own = _timed_record_task(session)
    rec_wall, rec_cpu = tick_costs(session, ticks)
    summary = recorder.close("completed")
    seconds = session.time
    print(f"{name}:")
    print(f"  tick, recording on:   wall {fmt(rec_wall)};  CPU {fmt(rec_cpu)}")
    print(f"  tick, recording off:  wall {fmt(bare_wall)};  CPU {fmt(bare_cpu)}")
    own = np.asarray(own) / 1e3
    print(f"  the record task itself (row + ring write): mean {own.mean():.1f} us, p99 {np.percentile(own, 99):.1f} us; "
          f"whole tick on minus off: mean {rec_cpu.mean() - bare_cpu.mean():+.1f} us CPU (the recorder process "
          f"shares the cores); {summary.dropped} of "
          f"{summary.ticks} rows dropped; disk {summary.bytes / 1e6 / (ticks / 1000):.2f} MB/s")
    for span in (10.0, 60.0):
        fresh = session_api.build(templates.make(name))
        w0, c0 = time.perf_counter(), time.process_time()
        fresh.run(span)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        print(f"  fast mode {span:4.0f} s: {span / wall:5.1f}x real time (wall), {span / cpu:5.1f}x per CPU second")
    del seconds


def lateness(seconds: float) -> None:
    session = session_api.build(templates.make("bar_lift"))
    notes = realtime.prepare()
    try:
        session.run(seconds, realtime=True)
    finally:
        realtime.restore()
    late = session.lateness_report()
    print(f"real time, {seconds:g} s of bar_lift: lateness p50 {late['p50_s'] * 1e6:.0f} us, p99 "
          f"{late['p99_s'] * 1e6:.0f} us, max {late['max_s'] * 1e6:.0f} us, {late['late_ticks']} ticks > 1 ms late; "
          f"safety {session.loop.safety.tripped or 'ok'}" + (f"  ({'; '.join(notes)})" if notes else ""))


def main() -> None:
    quick = "--quick" in sys.argv
    ticks = 2000 if quick else 5000
    with tempfile.TemporaryDirectory() as tmp:
        for name in templates.names():
            per_template(name, ticks, Path(tmp))
    lateness(3.0 if quick else 10.0)


if __name__ == "__main__":
    main()
