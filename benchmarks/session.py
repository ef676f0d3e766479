"""Patient sessions: what a tick costs, how fast the simulation runs, real-time lateness.

    python benchmarks/session.py [--quick]      per template, then a short real-time run
    python benchmarks/session.py --lateness     60 s real time, idle and with the machine loaded
    python benchmarks/session.py --parts        per template, the mean cost of each part of a tick

Prints, per template, the session tick with recording on (measured as the real-time loop runs:
gc frozen and off, pinned, SCHED_FIFO where allowed), twice: (a) the whole tick, as wall and CPU
(this thread's) time p50/p99, and (b) the controller's tick, the whole tick's wall time minus the
simulated world's, measured inside the same tick. In `sim` a tick also steps the world that on a
real robot runs elsewhere: the driver's `advance_to` (MuJoCo physics of the arm and the robot
controller's joint servo, `SimDriver`), the virtual humans' task (`Session._humans_tick`) and the
virtual patient's arm that stands in for a marker tracker's stream. They are wrapped with wall
clock timers; (b) is what is left: driver read, wrench processing, contact, admittance, learnt
model, goals, safety, record. (b) is wall time because the thread's CPU clock is a system call
(the first line gives its cost, 0.5-1.3 us here): timing the world with it put several of them,
and their tails, into every tick measured. Pinned at SCHED_FIFO no ordinary job preempts the
loop, so wall time is its compute time plus interrupts (and whatever the host takes from a VM).
(The inner timers' own cost, under 1 us, stays in (b).)
Then what recording adds per tick; fast-mode speed (simulated / wall seconds, the world
included) at 10 s and 60 s; disk rate. Then real-time lateness p50/p99/max with the loop set up
for real time (gc frozen, pinned, SCHED_FIFO and idle CPUs kept quick to wake, if allowed): a
short run, or with `--lateness` 60 s idle and 60 s with a busy-loop process on every CPU; with the
CPU time the host took from this VM meanwhile (steal), which no priority in the VM gets back.
Goal: controller tick p99 <= 150 us; fast mode >= 5x real time. On a machine other jobs load, the
wall figures grow, the CPU figures much less. The first line gives the machine's speed at a Python
call, a small numpy add and the clocks: machines differ by 3x or more, so compare runs by these too.
The second line (and the last but one) gives the machine's own tail: a fixed workload's p50 and p99
set up as the loop runs, which no code of ours spreads; a tick's p99 over its p50 is partly that.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tasks import templates  # noqa: E402

import studio.session as session_api  # noqa: E402
from studio.session import realtime, record  # noqa: E402

perf, cpu_clock = time.perf_counter_ns, time.thread_time_ns


class WorldTimer:
    """Accumulates, within each tick, the wall time (ns) of the simulated world: the driver's
    `advance_to`, the scheduler's "humans" task and, where the arm markers come from the virtual
    patient's arm rather than a tracker's stream, that arm (each wrapped on this session)."""

    def __init__(self, session):
        self.wall = 0
        driver = session.loop.driver
        driver.advance_to = self._timed(driver.advance_to)
        task = next(t for t in session.loop.scheduler._tasks if t.name == "humans")
        task.fn = self._timed(task.fn)
        feed = getattr(session.markers, "feed", None)
        if feed is not None and feed.source == "virtual":
            feed.poll = self._timed(feed.poll)

    def _timed(self, fn):
        def timed(t):
            w0 = perf()
            out = fn(t)
            self.wall += perf() - w0
            return out
        return timed


def tick_costs(session, n: int, world: WorldTimer | None = None) -> dict:
    """Per tick (us): whole wall and CPU, and with `world` the world's wall time and the
    controller's (the tick's wall time minus the world's)."""
    wall, cpu, world_wall = (np.zeros(n) for _ in range(3))
    step = session.step
    for i in range(n):
        if world is not None:
            world.wall = 0
        c0 = cpu_clock()
        w0 = perf()  # inside the CPU clock's calls: the wall interval holds none of them
        step()
        wall[i] = perf() - w0
        cpu[i] = cpu_clock() - c0
        if world is not None:
            world_wall[i] = world.wall
    out = {"wall": wall / 1e3, "cpu": cpu / 1e3}
    if world is not None:
        out.update(world_wall=world_wall / 1e3, ctrl_wall=(wall - world_wall) / 1e3)
    return out


def fmt(a) -> str:
    return f"p50 {np.percentile(a, 50):6.1f} us  p99 {np.percentile(a, 99):7.1f} us"


def _timed_record_task(session) -> list:
    """Wrap the scheduler's record task to time each of its runs (ns)."""
    costs = []
    task = next(t for t in session.loop.scheduler._tasks if t.name == "record")
    inner = task.fn

    def timed(t):
        t0 = perf()
        inner(t)
        costs.append(perf() - t0)
    task.fn = timed
    return costs


def per_template(name: str, ticks: int, folder: Path) -> dict:
    session = session_api.build(templates.make(name))
    session.run(1.0)  # past the start (tare, ramp)
    with realtime.for_the_loop() as setup:
        bare = tick_costs(session, ticks)
    recorder = record.start(folder / f"{name}-bench", session, {"benchmark": True})
    own = _timed_record_task(session)
    with realtime.for_the_loop():
        rec = tick_costs(session, ticks, WorldTimer(session))
    summary = recorder.close("completed")
    if setup.notes:
        print(f"  (ticks measured without: {'; '.join(setup.notes)})")
    print(f"{name}:")
    print(f"  (a) whole tick, recording on:   wall {fmt(rec['wall'])};  CPU {fmt(rec['cpu'])}")
    print(f"  (b) controller tick (a - world): wall {fmt(rec['ctrl_wall'])}")
    print(f"      the world in the same ticks: wall {fmt(rec['world_wall'])}")
    print(f"  whole tick, recording off:      wall {fmt(bare['wall'])};  CPU {fmt(bare['cpu'])}")
    own = np.asarray(own) / 1e3
    print(f"  the record task itself (row + ring write): mean {own.mean():.1f} us, p99 {np.percentile(own, 99):.1f} us; "
          f"whole tick on minus off: mean {rec['cpu'].mean() - bare['cpu'].mean():+.1f} us CPU (the recorder process "
          f"shares the cores); {summary.dropped} of "
          f"{summary.ticks} rows dropped; disk {summary.bytes / 1e6 / (ticks / 1000):.2f} MB/s")
    speeds = {}
    for span in (10.0, 60.0):
        fresh = session_api.build(templates.make(name))
        w0, c0 = time.perf_counter(), time.process_time()
        fresh.run(span)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        speeds[span] = span / wall
        print(f"  fast mode {span:4.0f} s: {span / wall:5.1f}x real time (wall), {span / cpu:5.1f}x per CPU second")
    return {"ctrl_p99": float(np.percentile(rec["ctrl_wall"], 99)), "fast_60": speeds[60.0]}


def _ordinary_job() -> None:
    """In a loader child: an ordinary job (normal priority, any CPU), whatever this process is."""
    if hasattr(os, "sched_setscheduler"):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        os.sched_setaffinity(0, range(os.cpu_count() or 1))


def stolen_s() -> float | None:
    """The CPU time (s, all CPUs) the host has taken from this VM since it booted (/proc/stat's
    steal): a VM's vCPU it takes cannot run the loop, whatever the loop's priority."""
    try:
        with open("/proc/stat") as stat:
            return int(stat.readline().split()[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


def lateness(seconds: float, loaders: int = 0) -> None:
    """A real-time run of bar_lift; with `loaders` busy-loop processes (ordinary jobs) competing
    for the CPUs."""
    stolen_before = stolen_s()
    procs = [subprocess.Popen([sys.executable, "-c", "while 1: pass"], preexec_fn=_ordinary_job)
             for _ in range(loaders)]
    started = time.perf_counter()
    try:
        session = session_api.build(templates.make("bar_lift"))
        with realtime.for_the_loop() as setup:
            session.run(seconds, realtime=True)
        notes = setup.notes
    finally:
        for p in procs:
            p.kill()
            p.wait()
    late = session.lateness_report()
    stolen_after = stolen_s()
    stolen = "" if stolen_before is None or stolen_after is None else \
        f"; the host took {(stolen_after - stolen_before) * 1e3:.0f} ms of CPU from this VM meanwhile (steal)"
    load = f"with {loaders} busy-loop process{'es' if loaders > 1 else ''} loading the machine" if loaders else "no extra load"
    print(f"real time, {seconds:g} s of bar_lift, {load}: lateness p50 {late['p50_s'] * 1e6:.0f} us, p99 "
          f"{late['p99_s'] * 1e6:.0f} us, max {late['max_s'] * 1e6:.0f} us, {late['late_ticks']} ticks > 1 ms late; "
          f"safety {session.loop.safety.tripped or 'ok'}; {time.perf_counter() - started:.0f} s wall{stolen}"
          + (f"  ({'; '.join(notes)})" if notes else ""))


def machine_speed() -> str:
    """This machine's speed at what a tick is made of, to compare figures taken on different
    machines: a Python method call with a little float math, and numpy's add of two 6-vectors
    (each the best of 5 runs)."""
    import timeit

    class Part:
        def step(self, x: float) -> float:
            return x * 0.5 + 1.0

    part, a, b = Part(), np.zeros(6), np.ones(6)
    call = min(timeit.repeat(lambda: part.step(1.0), number=100_000, repeat=5)) / 100_000
    add = min(timeit.repeat(lambda: a + b, number=100_000, repeat=5)) / 100_000
    clocks = [min(timeit.repeat(clock, number=20_000, repeat=5)) / 20_000 for clock in (perf, cpu_clock)]
    return (f"machine: a Python call with float math {call * 1e9:.0f} ns, numpy add of 6-vectors {add * 1e9:.0f} ns; "
            f"reading the wall clock {clocks[0] * 1e9:.0f} ns, this thread's CPU clock {clocks[1] * 1e9:.0f} ns")


def machine_jitter(n: int = 5000) -> str:
    """How much this machine alone spreads a tick's time: a fixed workload (60 numpy adds of
    6-vectors, as much work every time) timed `n` times set up as the loop runs (pinned, SCHED_FIFO
    where allowed, gc off). Its p99 over its p50 is the tail no code of ours makes; on a shared VM
    it changes from minute to minute (1.6x to 4.5x on one machine within the same hour)."""
    a, b = np.zeros(6), np.ones(6)
    spent = np.zeros(n)
    with realtime.for_the_loop():
        for i in range(n):
            t0 = perf()
            x = a
            for _ in range(60):
                x = x + b
            spent[i] = perf() - t0
    p50, p99 = np.percentile(spent, 50) / 1e3, np.percentile(spent, 99) / 1e3
    return f"a fixed workload: p50 {p50:.1f} us, p99 {p99:.1f} us ({p99 / p50:.1f}x the p50)"


TICK_PARTS = (("read", lambda s: s.loop.driver, "read"), ("world", lambda s: s.loop.driver, "advance_to"),
              ("wrench", lambda s: s.loop.wrench_processor, "step"), ("wrench", lambda s: s.loop, "_step_quat"),
              ("contact", lambda s: s.loop.renderer, "render"),
              ("passivity", lambda s: s.loop.contact_observer, "add_power"),
              ("passivity", lambda s: s.loop.hand_observer, "add_power"),
              ("admittance", lambda s: s.loop.admittance, "step"), ("safety", lambda s: s.loop.safety, "check_values"),
              ("send", lambda s: s.loop.driver, "send"))


def tick_parts(name: str, ticks: int = 3000) -> None:
    """The mean cost per tick (us, wall) of each part of `name`'s tick, recording off: the haptic
    chain's parts and the scheduler's other tasks, each wrapped on the session; "glue" is the rest
    of the whole tick (the loop's own code between the parts, the scheduler)."""
    session = session_api.build(templates.make(name))
    session.run(1.0)
    spent: dict[str, int] = {}

    def timed(fn, label):
        def run(*args):
            t0 = perf()
            out = fn(*args)
            spent[label] = spent.get(label, 0) + perf() - t0
            return out
        return run

    for label, owner, attr in TICK_PARTS:
        obj = owner(session)
        if obj is not None and getattr(obj, attr, None) is not None:
            setattr(obj, attr, timed(getattr(obj, attr), label))
    for task in session.loop.scheduler._tasks:
        if task.name not in ("haptic", "command"):
            task.fn = timed(task.fn, task.name)
    with realtime.for_the_loop():
        t0 = perf()
        for _ in range(ticks):
            session.step()
        whole = perf() - t0
    parts = "  ".join(f"{label} {ns / ticks / 1e3:.1f}" for label, ns in spent.items())
    print(f"{name}: whole tick {whole / ticks / 1e3:.1f} us = {parts}  glue {(whole - sum(spent.values())) / ticks / 1e3:.1f}")


def main() -> None:
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}, {os.cpu_count()} CPUs; {machine_speed()}")
    print(f"machine's own tail, set up as the loop runs: {machine_jitter()}")
    if "--lateness" in sys.argv:
        lateness(60.0)
        lateness(60.0, loaders=os.cpu_count() or 1)
        return
    if "--parts" in sys.argv:
        for name in templates.names():
            tick_parts(name)
        return
    quick = "--quick" in sys.argv
    ticks = 2000 if quick else 5000
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in templates.names():
            results[name] = per_template(name, ticks, Path(tmp))
    worst_tick = max(results.items(), key=lambda kv: kv[1]["ctrl_p99"])
    slowest = min(results.items(), key=lambda kv: kv[1]["fast_60"])
    print(f"worst controller tick p99: {worst_tick[1]['ctrl_p99']:.1f} us ({worst_tick[0]}; goal <= 150 us); "
          f"slowest fast mode 60 s: {slowest[1]['fast_60']:.1f}x ({slowest[0]}; goal >= 5x)")
    print(f"machine's own tail now: {machine_jitter()}")
    lateness(3.0 if quick else 10.0)


if __name__ == "__main__":
    main()
