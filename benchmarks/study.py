"""Wall and CPU time of the thesis studies (`rehab-studio study chN`), one chapter at a time.

    python benchmarks/study.py                 # every chapter's --quick protocol
    python benchmarks/study.py ch3 ch6 --full  # the full protocol of some

Each chapter runs in a fresh interpreter (`python -m studio study ...`, as a user runs it), so the
figures include start-up and imports; CPU is the child's user + system time, which the machine's
load does not inflate the way it does wall time (the load average is printed with each row).
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHAPTERS = ("ch3", "ch4", "ch5", "ch6", "ch7")


def run_one(chapter: str, quick: bool, seed: int, out: Path) -> tuple[float, float, int]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    argv = [sys.executable, "-m", "studio", "study", chapter, "-o", str(out), "--seed", str(seed), "--json"]
    proc = subprocess.run(argv + (["--quick"] if quick else []), capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1])
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        print(proc.stderr, file=sys.stderr)
    return wall, cpu, proc.returncode


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("chapters", nargs="*", default=list(CHAPTERS))
    parser.add_argument("--full", action="store_true", help="the full protocol (default: --quick)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    protocol = "full" if args.full else "quick"
    print(f"{'chapter':8} {'protocol':8} {'wall s':>8} {'CPU s':>8} {'load':>6}  exit")
    with tempfile.TemporaryDirectory() as tmp:
        for chapter in args.chapters:
            load = os.getloadavg()[0]
            wall, cpu, code = run_one(chapter, not args.full, args.seed, Path(tmp) / chapter)
            print(f"{chapter:8} {protocol:8} {wall:8.1f} {cpu:8.1f} {load:6.1f}  {code}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
