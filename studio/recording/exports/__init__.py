"""Exports of a recorded session: `export(session, "csv"|"rrd"|"lerobot", out=None) -> ExportResult`.

- csv: what `rehab-studio learn` (lfd.read_demonstration) and `compare` (studio.biomech.io) read: a
  `time (s)` column, then `NAME (UNIT)` for a scalar signal and `NAME[i] (UNIT)` for each component
  of a vector one (no unit in brackets for a dimensionless signal); one row per tick. A session with
  arm markers also gets its markers CSV beside it (`NAME.markers.csv`: time_s, hand_x .. shoulder_z in
  metres, NAME_visible; one row per tracker sample), what `compare arm` and `markers replay` read.
- rrd: a Rerun recording (rerun-sdk): timeline `session_time`, a Scalars series per signal under
  `signals/...`, each `*.position` (size 3) as a moving point under `world/...`, events as text logs,
  and the task's scene as static meshes when the metadata holds a task that compiles.
- lerobot: the LeRobot v3.0 layout (one episode), written with pyarrow.

Each export is built in a staging path beside its target and renamed into place when complete, so
a failed export leaves nothing half-written and the session itself is only read. A target that
exists is refused (a finished file is never rewritten). Default targets lie in SESSION/exports/.
Outputs are patient data: files 0600, folders 0700.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from studio.recording.folder import DIR_MODE, make_private_dir
from studio.recording.reading import Session, open_session

FORMATS = ("csv", "rrd", "lerobot")
DEFAULT_NAMES = {"csv": "signals.csv", "rrd": "session.rrd", "lerobot": "lerobot"}


@dataclass
class ExportResult:
    path: Path
    format: str
    ticks: int
    notes: list[str] = field(default_factory=list)  # what was left out and why (e.g. the scene)

    def to_json(self) -> dict:
        return {"path": str(self.path), "format": self.format, "ticks": self.ticks, "notes": self.notes}


def default_target(session_folder: Path, to: str) -> Path:
    return Path(session_folder) / "exports" / DEFAULT_NAMES[to]


def export(session_folder, to: str, out=None) -> ExportResult:
    """Export the session in `session_folder` as `to` (csv, rrd, lerobot) to `out` (file or folder)."""
    if to not in FORMATS:
        raise ValueError(f"--to: must be one of {', '.join(FORMATS)}, got {to!r}")
    session = open_session(session_folder)
    target = Path(out) if out is not None else default_target(session.folder, to)
    if target.exists():
        raise ValueError(f"{target}: exists; an export never overwrites (remove it or choose another -o)")
    if not session.names or not len(session.time):
        raise ValueError(f"{session.folder}: the session holds no recorded ticks to export")
    writer = _writers()[to]
    result = publish(target, lambda staging: writer(session, staging), to, len(session.time))
    if to == "csv" and "markers.time" in session.names:
        result.notes += _export_markers(session, target)
    return result


def markers_target(target: Path) -> Path:
    return target.with_name(target.stem + ".markers.csv")


def _export_markers(session: Session, target: Path) -> list[str]:
    from studio.recording.exports.to_markers import export_session_markers, session_markers

    samples = len(session_markers(session)[0])
    if not samples:
        return ["no arm-marker samples recorded: no markers CSV"]
    path = markers_target(target)
    if path.exists():
        return [f"{path}: exists; the markers CSV was not rewritten"]
    publish(path, lambda staging: export_session_markers(session, staging) and [], "csv", samples)
    return [f"arm markers ({samples} samples) in {path}"]


def publish(target: Path, build, to: str, ticks: int) -> ExportResult:
    """Run build(staging) and rename the staging file or folder to `target` once it succeeded."""
    parent = target.parent
    if not parent.exists():
        make_private_dir(parent)
    staging = parent / f".{target.name}.staging-{os.getpid()}"
    _remove(staging)
    old_umask = os.umask(0o077)  # everything the writers (ours, pyarrow's, rerun's) create is private
    try:
        notes = build(staging) or []
        if staging.is_dir():
            os.chmod(staging, DIR_MODE)
        os.rename(staging, target)
    except BaseException:
        _remove(staging)
        raise
    finally:
        os.umask(old_umask)
    return ExportResult(target, to, ticks, list(notes))


def _remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


def _writers():
    from studio.recording.exports import to_csv, to_lerobot, to_rrd

    return {"csv": to_csv.write, "rrd": to_rrd.write, "lerobot": to_lerobot.write}


__all__ = ["FORMATS", "ExportResult", "Session", "default_target", "export", "publish"]
