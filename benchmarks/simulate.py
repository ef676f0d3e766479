"""Simulation speed of each template: simulated seconds per wall-clock second, idle and scripted.

    python benchmarks/simulate.py [seconds]
"""

from __future__ import annotations

import sys

import tasks
from tasks.compile import compile_task
from tasks.simulate import simulate


def main(seconds: float = 5.0) -> None:
    print(f"{'template':<15} {'mode':<9} {'sim s':>6} {'wall s':>7} {'sim s / wall s':>15}  goal progress")
    for name in tasks.templates.names():
        scene = compile_task(tasks.templates.make(name))
        for mode in ("idle", "scripted"):
            s = simulate(scene, seconds, mode)
            progress = ", ".join(f"{k} {100 * g['progress']:.0f}%" for k, g in s.goals.items())
            print(f"{name:<15} {mode:<9} {s.simulated_s:>6.1f} {s.wall_s:>7.2f} {s.speed:>15.1f}  {progress}"
                  f"{'  NaN!' if s.nan else ''}")


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 5.0)
