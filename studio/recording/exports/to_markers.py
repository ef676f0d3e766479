"""Arm markers out of a recording: a session's samples at the stream's own rate, and the marker
CSV (time_s, NAME_x/y/z, NAME_visible; metres) that `compare arm` and `markers replay` read.
`studio.ar.markers` streams them (Appendix D) and uses this file format too."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

MARKER_NAMES = ("hand", "elbow", "shoulder")


def write_marker_csv(path, times: np.ndarray, positions_m: np.ndarray, visible: np.ndarray,
                     names=MARKER_NAMES) -> Path:
    """(T,), (T, M, 3) metres, (T, M) → CSV (time_s, NAME_x/y/z, NAME_visible)."""
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time_s"] + [f"{n}_{a}" for n in names for a in ("x", "y", "z", "visible")])
        for t, p, v in zip(times, positions_m, visible):
            w.writerow([f"{t:.6f}"] + [x for m in range(len(names)) for x in (*(f"{c:.6f}" for c in p[m]), int(v[m]))])
    return path


def read_marker_csv(path, names=MARKER_NAMES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The file of `write_marker_csv` → times (T,), positions (T, M, 3) m, visible (T, M)."""
    from studio.biomech.io import read_csv_table

    table = read_csv_table(path)
    try:
        times = table["time_s"]
        pos = np.stack([np.stack([table[f"{n}_{a}"] for a in "xyz"], axis=1) for n in names], axis=1)
        vis = np.stack([table[f"{n}_visible"] != 0 for n in names], axis=1)
    except KeyError as exc:
        raise ValueError(f"{path}: missing column {exc.args[0]!r}") from None
    return times, pos, vis


def session_markers(session) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A recorded session's arm markers at the stream's own rate: times (T,) session s, positions
    (T, M, 3) world m, visible (T, M). `session`: a folder or a `studio.recording.Session`. The
    recording holds each sample from its arrival until the next (`studio.session.markers`); one row
    is kept per sample. A session without markers raises ValueError naming the folder."""
    from studio.recording import open_session

    if not hasattr(session, "signal"):
        session = open_session(session)
    if "markers.time" not in session.names:
        raise ValueError(f"{session.folder}: recorded without arm markers (no markers.time signal)")
    _, stamp = session.signal("markers.time")
    _, pos = session.signal("markers.position")
    _, vis = session.signal("markers.visible")
    n = min(len(stamp), len(pos), len(vis))
    stamp = stamp[:n, 0]
    new = np.isfinite(stamp) & np.r_[True, stamp[1:] != stamp[:-1]]
    names = (session.metadata.get("markers") or {}).get("names") or list(MARKER_NAMES)
    return stamp[new], pos[:n][new].reshape(-1, len(names), 3), vis[:n][new] != 0


def export_session_markers(session, path) -> Path:
    """The markers CSV (`write_marker_csv`, what `compare arm` and `markers replay` read) of a session."""
    times, pos, vis = session_markers(session)
    return write_marker_csv(path, times, pos, vis)
