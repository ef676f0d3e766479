"""A synthetic 1 kHz loop for the crash tests: writes row k = sin(t + k) at real time and keeps its
last written time in an 8-byte side file (mmap), which survives its own kill -9.

    python _producer.py LAYOUT_JSON SIDE_FILE
"""

import json
import mmap
import sys
import time

import numpy as np

from studio.recording.ring import RingLayout, RingWriter


def row_at(t: float, width: int) -> np.ndarray:
    return np.sin(t + np.arange(width))


def main(layout_json: str, side_path: str) -> None:
    writer = RingWriter(RingLayout(**json.loads(layout_json)))
    with open(side_path, "r+b") as f:
        side = np.ndarray((1,), np.float64, mmap.mmap(f.fileno(), 8))
    side[0] = -1.0
    start = time.monotonic()
    k = 0
    while True:
        due = start + k * 1e-3
        now = time.monotonic()
        if due > now:
            time.sleep(min(due - now, 0.0005))
            continue
        t = k * 1e-3
        writer.write(t, row_at(t, writer.width))
        side[0] = t  # after the write: the ring holds everything up to side[0]
        k += 1


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
