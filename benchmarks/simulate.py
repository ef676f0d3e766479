"""Simulation speed of each template on the session runtime (`studio.session.simulate`, what
`rehab-studio simulate` and the editor's Preview run): simulated seconds per wall-clock second,
idle (nobody at the handle) and scripted (the virtual patient practising); then the cost per
simulated second of longer runs, which must stay constant (issue 15 item 13: bar_lift 10 s took
0.06 s, 120 s 3.0 s and 240 s 9.4 s before the trackers kept a fixed state).

    python benchmarks/simulate.py [seconds] [--no-long]
"""

from __future__ import annotations

import sys

import tasks
from studio.session.simulate import simulate

# (template, mode, simulated seconds of each run): the cost per simulated second should not grow
LONG_RUNS = (("bar_lift", "scripted", (10.0, 60.0, 240.0)),
             ("treadmill_gait", "idle", (60.0, 3600.0)))


def main(seconds: float = 5.0, long_runs: bool = True) -> None:
    print(f"{'template':<15} {'mode':<9} {'sim s':>6} {'wall s':>7} {'sim s / wall s':>15}  goal progress")
    for name in tasks.templates.names():
        task = tasks.templates.make(name)
        for mode in ("idle", "scripted"):
            s = simulate(task, seconds, mode)
            progress = ", ".join(f"{k} {100 * g['progress']:.0f}%" for k, g in s.goals.items())
            print(f"{name:<15} {mode:<9} {s.simulated_s:>6.1f} {s.wall_s:>7.2f} {s.speed:>15.1f}  {progress}"
                  f"{'  NaN!' if s.nan else ''}")
    if long_runs:
        print(f"\n{'template':<15} {'mode':<9} {'sim s':>7} {'wall s':>8} {'wall ms per sim s':>18}")
        for name, mode, lengths in LONG_RUNS:
            task = tasks.templates.make(name)
            for length in lengths:
                s = simulate(task, length, mode, every_s=10.0)
                print(f"{name:<15} {mode:<9} {s.simulated_s:>7.0f} {s.wall_s:>8.2f} "
                      f"{1000 * s.wall_s / s.simulated_s:>18.2f}{'  NaN!' if s.nan else ''}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(float(args[0]) if args else 5.0, "--no-long" not in sys.argv)
