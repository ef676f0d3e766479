"""An owner process for the crash tests: starts a recording, writes N rows, says the recorder's pid,
then waits to be killed.    python _owner.py FOLDER N"""

import sys
import time

import numpy as np

from studio.recording import SignalSpec, start_recording

if __name__ == "__main__":
    rec = start_recording(sys.argv[1], [SignalSpec("robot.position", 3, "m")], {})
    writer = rec.writer()
    for k in range(int(sys.argv[2])):
        writer.write(k * 1e-3, np.full(3, float(k)))
    writer.event(0.0, "mode", {"mode": "practice"})
    print(rec.recorder_pid, flush=True)
    time.sleep(600)
