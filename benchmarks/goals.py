"""Per-tick cost of each goal type's live tracker (`Tracker.update`), on the templates' session runs
with the virtual patient (`studio.session.simulate`; painting scores its rendered contact itself, so
paint_coverage is not listed): p50 and p99 in microseconds (goal: p99 <= 20 us each, for the 1 kHz session loop), as wall
time and as the thread's CPU time (the same without the time the OS gave other processes, which
dominates the wall p99 on a loaded machine).

    python benchmarks/goals.py [seconds]
"""

from __future__ import annotations

import sys
import time

import numpy as np

import tasks
from studio.session.simulate import frames

GOAL_P99_US = 20.0


def main(seconds: float = 4.0) -> None:
    print(f"{'goal type':<16} {'template':<15} {'ticks':>7} {'p50 us':>7} {'p99 us':>7} {'max us':>8} "
          f"{'cpu p50':>8} {'cpu p99':>8}  goal p99 <= {GOAL_P99_US:g} us")
    for name in tasks.templates.names():
        task = tasks.templates.make(name)
        spent: dict[str, list[tuple[int, int]]] = {}
        wrap_trackers(spent)
        try:
            for _ in frames(task, seconds, "scripted", every_s=seconds):
                pass
        finally:
            unwrap_trackers()
        for kind, ns in spent.items():
            wall, cpu = (np.asarray(ns) / 1000.0).T
            p50, p99 = np.percentile(wall, [50, 99])
            c50, c99 = np.percentile(cpu, [50, 99])
            verdict = "ok" if p99 <= GOAL_P99_US else "ok on CPU time" if c99 <= GOAL_P99_US else "OVER"
            print(f"{kind:<16} {name:<15} {len(wall):>7} {p50:>7.2f} {p99:>7.2f} {wall.max():>8.1f} "
                  f"{c50:>8.2f} {c99:>8.2f}  {verdict}")


_WRAPPED: list = []


def wrap_trackers(spent: dict[str, list[tuple[int, int]]]) -> None:
    """Time every tracker `update` call (wall ns, thread CPU ns), by goal type (the classes'
    methods, restored after)."""
    for cls in _tracker_classes():
        original = cls.update

        def update(self, state, t, _original=original):
            cpu, start = time.thread_time_ns(), time.perf_counter_ns()
            _original(self, state, t)
            end, cpu_end = time.perf_counter_ns(), time.thread_time_ns()
            spent.setdefault(self.goal.type, []).append((end - start, cpu_end - cpu))
        cls.update = update
        _WRAPPED.append((cls, original))


def unwrap_trackers() -> None:
    while _WRAPPED:
        cls, original = _WRAPPED.pop()
        cls.update = original


def _tracker_classes() -> list[type]:
    from tasks.goals import Tracker

    found, todo = [], list(Tracker.__subclasses__())
    while todo:
        cls = todo.pop()
        found.append(cls)
        todo += cls.__subclasses__()
    return found


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 4.0)
