"""Progress metrics and reports of a long session: a 10-minute recording at 1 kHz (the session
runtime's signal list, written by the real recorder; the hand does a minimum-jerk reach out and
back every 4 s) -> `session_metrics` (read + segment + SPARC per movement), the HTML page alone
(what the dashboard serves), and the full report (HTML + CSV + PDF), with the files' sizes.
Median of repeated runs; the machine may be shared.

    python benchmarks/reports.py [--minutes 10]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

# benchmarks/lfd.py would shadow the lfd package; the repository root first, so this checkout's code runs
sys.path[:] = [str(Path(__file__).resolve().parents[1])] + [p for p in sys.path
                                                          if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from studio.biomech.movement import minimum_jerk  # noqa: E402
from studio.dashboard import progress, reports  # noqa: E402
from studio.recording import start_recording  # noqa: E402
from studio.session.record import SIGNALS  # noqa: E402

RATE = 1000.0


def hand_path(minutes: float) -> np.ndarray:
    a, b = np.array([0.3, -0.2, 0.5]), np.array([0.3, 0.1, 0.7])
    cycle = np.vstack([np.repeat(a[None], 1000, 0), minimum_jerk(a, b, 1.0, RATE)[:-1],
                       np.repeat(b[None], 1000, 0), minimum_jerk(b, a, 1.0, RATE)[:-1]])
    return np.tile(cycle, (int(np.ceil(minutes * 60 / 4)), 1))[: int(minutes * 60 * RATE)]


def record(folder: Path, minutes: float) -> float:
    x = hand_path(minutes)
    recording = start_recording(folder, list(SIGNALS), {"task": {"metadata": {"name": "benchmark reach"}}})
    writer = recording.writer()
    cols = writer.columns
    row = np.zeros(recording.width)
    rng = np.random.default_rng(0)
    started = time.perf_counter()
    for i, p in enumerate(x):
        row[cols["patient.position"]] = p
        row[cols["hand.force"]] = (0.0, 0.0, 20.0 + rng.normal())
        row[cols["goal.progress"]] = i / len(x)
        while not writer.write(i / RATE, row):
            time.sleep(0.0005)
    recording.close("completed")
    return time.perf_counter() - started


def median_s(func, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        out.append(time.perf_counter() - start)
    return statistics.median(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "session"
        wrote = record(folder, args.minutes)
        size = sum(p.stat().st_size for p in folder.iterdir())
        print(f"recorded {args.minutes:g} min at 1 kHz ({size / 1e6:.1f} MB) in {wrote:.1f} s")
        m = progress.session_metrics(folder)
        print(f"{len(m.movements)} movements, SPARC {m.sparc:.3f}, path-length ratio {m.path_length_ratio:.4f}")
        print(f"session_metrics:      {median_s(lambda: progress.session_metrics(folder), args.repeats):7.2f} s")
        print(f"session_report_html:  {median_s(lambda: reports.session_report_html(m), args.repeats):7.2f} s")
        out = Path(tmp) / "report"
        print(f"session_report (+PDF): {median_s(lambda: reports.session_report(m, out), args.repeats):6.2f} s")
        for path in sorted(out.iterdir()):
            print(f"  {path.name:14s} {path.stat().st_size / 1e3:8.1f} kB")


if __name__ == "__main__":
    main()
