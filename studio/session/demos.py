"""Session folders as LfD demonstrations: `rehab-studio learn` reads a recorded session directly,
by signal name (`patient.position`, `robot.tool_velocity`, `hand.force`, `therapist.position`, ...),
and a model records the task it was learnt on (the task's content hash) and its signals, so that
`run --mode assist` can refuse a model learnt on another task."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def is_session(path) -> bool:
    from studio.recording.folder import METADATA

    p = Path(path)
    return p.is_dir() and (p / METADATA).is_file()


def read_session_demonstration(folder, label: str = ""):
    """An `lfd.Demonstration` of every finite signal of a session folder (NaN signals, e.g. the
    virtual humans' forces on a real robot, are left out), and the session's task hash."""
    import lfd
    from studio.recording import open_session

    session = open_session(folder)
    signals, units = {}, session.units
    for name, (t, values) in session.signals.items():
        if len(t) >= 4 and np.all(np.isfinite(values)):
            signals[name] = values
            time = t
    if not signals:
        raise ValueError(f"{folder}: the session holds no complete signal to learn from")
    demo = lfd.Demonstration.from_arrays(time, signals, units, label=label, source=str(folder))
    return demo, session.metadata.get("task_hash")


def read_demonstrations(paths) -> tuple[list, str | None]:
    """Demonstrations from files (CSV/NPZ) or session folders; the task hash they share (None
    when none is a session). Sessions of different tasks are refused, naming both."""
    import lfd

    demos, hashes = [], {}
    for path in paths:
        if is_session(path):
            demo, digest = read_session_demonstration(path)
            hashes[str(path)] = digest
            demos.append(demo)
        else:
            demos.append(lfd.read_demonstration(path))
    distinct = sorted(set(hashes.values()))
    if len(distinct) > 1:
        first = next(p for p, h in hashes.items() if h == distinct[0])
        other = next(p for p, h in hashes.items() if h == distinct[1])
        raise ValueError(f"DEMO: {first} and {other} were recorded on different tasks "
                         f"({distinct[0][:19]}... vs {distinct[1][:19]}...)")
    return demos, (distinct[0] if distinct else None)
