"""CSV export: `time (s)`, then one column per signal component, named as `lfd` reads them."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from studio.recording.folder import FILE_MODE
from studio.recording.reading import Session
from studio.recording.signals import SignalSpec


def component_names(spec: SignalSpec) -> list[str]:
    """`NAME` for a scalar signal, `NAME[0]`..`NAME[n-1]` for a vector one."""
    return [spec.name] if spec.size == 1 else [f"{spec.name}[{i}]" for i in range(spec.size)]


def header(spec: SignalSpec) -> list[str]:
    return [f"{c} ({spec.unit})" if spec.unit else c for c in component_names(spec)]


def table(session: Session) -> tuple[list[str], np.ndarray]:
    """(column names, data (N, 1 + all components)) with time first; rows cut to the shortest signal."""
    n = min(len(session.signal(s.name)[0]) for s in session.specs)
    names = ["time (s)"] + [h for s in session.specs for h in header(s)]
    data = np.hstack([session.time[:n, None]] + [session.signal(s.name)[1][:n] for s in session.specs])
    return names, data


def write(session: Session, path: Path) -> list[str]:
    names, data = table(session)
    with open(path, "x", newline="", encoding="utf-8") as f:
        path.chmod(FILE_MODE)
        f.write(",".join(names) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.17g")  # 17 digits: every float64 comes back exactly
    return []
