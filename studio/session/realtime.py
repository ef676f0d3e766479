"""Setting the loop's process up for real time: the garbage collector frozen and off (a collection
in the 1 kHz loop costs milliseconds), the process pinned to one CPU, SCHED_FIFO and idle CPUs
kept quick to wake (`haptics.loop.hold_cpus_awake`) where the system allows them (root or
CAP_SYS_NICE); where it does not, one note each says so. `realtime_clock`
paces ticks against the wall clock."""
from __future__ import annotations

import gc
import os

def prepare() -> list[str]:
    """Make this process fit for the 1 kHz loop. Returns notes on what could not be done."""
    from haptics.loop import realtime_scheduling

    gc.collect()
    gc.freeze()  # everything alive now is never scanned again
    gc.disable()
    return realtime_scheduling(-1)  # the last CPU (a stand-in controller takes the first)


def restore() -> None:
    from haptics.loop import let_cpus_sleep

    gc.enable()
    gc.unfreeze()
    let_cpus_sleep()


class for_the_loop:
    """`with for_the_loop() as setup:` this process set up for the 1 kHz loop (`prepare`; its notes
    in `setup.notes`) for a while, and put back afterwards: the collector, the scheduling policy,
    the CPU affinity and the CPUs' sleep (the approach before a session, a benchmark's measured ticks)."""

    def __enter__(self):
        self.policy = os.sched_getscheduler(0) if hasattr(os, "sched_getscheduler") else None
        self.param = os.sched_getparam(0) if self.policy is not None else None
        self.cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
        self.notes = prepare()
        return self

    def __exit__(self, *exc):
        restore()
        if self.policy is not None:
            try:
                os.sched_setscheduler(0, self.policy, self.param)
            except OSError:
                pass
        if self.cpus is not None:
            os.sched_setaffinity(0, self.cpus)


class realtime_clock:
    """Paces ticks of period `dt` against `time.perf_counter` (`haptics.loop.wait_until`): `wait()`
    sleeps to the next tick and returns how late it woke (s). Behind the clock, the ticks it owes
    run back to back (a session's time counts its ticks), or with `skip_missed` the periods a stall
    took are let go (`missed` at the last wait, `skipped` in all) and the next tick waits for its
    time: for a controller that samples on its own clock (a real arm), where ticks back to back
    would only resend the one state's answer (and three checks of one state trip stale_sensor).
    After `wait()`, `i * dt` is the time of the tick it woke for (with `skip_missed`, of the last
    period the stall took)."""

    def __init__(self, dt: float, skip_missed: bool = False):
        import time

        from haptics.loop import wait_until

        self.dt, self.start, self.i, self.skip_missed, self.skipped = dt, time.perf_counter(), 0, skip_missed, 0
        self.missed = 0  # the periods the last `wait()` let go
        self._now, self._wait_until = time.perf_counter, wait_until  # bound here, not looked up every tick

    def wait(self) -> float:
        target = self.start + self.i * self.dt
        self.i += 1
        self._wait_until(target)
        late = self._now() - target
        self.missed = int(late / self.dt) if self.skip_missed and late >= self.dt else 0
        self.i += self.missed
        self.skipped += self.missed
        return late
