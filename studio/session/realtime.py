"""Setting the loop's process up for real time: the garbage collector frozen and off (a collection
in the 1 kHz loop costs milliseconds), the process pinned to one CPU, and SCHED_FIFO where the
system allows it (root or CAP_SYS_NICE); where it does not, one note says so. `realtime_clock`
paces ticks against the wall clock."""
from __future__ import annotations

import gc
import os

FIFO_PRIORITY = 50


def prepare() -> list[str]:
    """Make this process fit for the 1 kHz loop. Returns notes on what could not be done."""
    notes = []
    gc.collect()
    gc.freeze()  # everything alive now is never scanned again
    gc.disable()
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        try:
            os.sched_setaffinity(0, {cpus[-1]})
        except OSError as exc:
            notes.append(f"cpu affinity not set ({exc.strerror})")
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
        except (PermissionError, OSError) as exc:
            notes.append(f"SCHED_FIFO not allowed here ({getattr(exc, 'strerror', exc)}); running at normal priority")
    else:
        notes.append("SCHED_FIFO not available on this system; running at normal priority")
    return notes


def restore() -> None:
    gc.enable()
    gc.unfreeze()


class realtime_clock:
    """Paces ticks of period `dt` against `time.perf_counter` (`haptics.loop.wait_until`): `wait()`
    sleeps to the next tick and returns how late it woke (s). Behind the clock, the ticks it owes
    run back to back (a session's time counts its ticks), or with `skip_missed` the periods a stall
    took are let go (`skipped` counts them) and the next tick waits for its time: for a path set in
    real time on a controller that samples at its own rate, where ticks back to back would only
    resend the one state's answer. After `wait()`, `i * dt` is the time of the tick it woke for
    (with `skip_missed`, of the last period the stall took)."""

    def __init__(self, dt: float, skip_missed: bool = False):
        import time

        from haptics.loop import wait_until

        self.dt, self.start, self.i, self.skip_missed, self.skipped = dt, time.perf_counter(), 0, skip_missed, 0
        self._now, self._wait_until = time.perf_counter, wait_until  # bound here, not looked up every tick

    def wait(self) -> float:
        target = self.start + self.i * self.dt
        self.i += 1
        self._wait_until(target)
        late = self._now() - target
        if self.skip_missed and late >= self.dt:
            missed = int(late / self.dt)
            self.i += missed
            self.skipped += missed
        return late
