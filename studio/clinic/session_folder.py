"""A patient session folder (written by `studio.recording`) as the clinic store needs it.

`studio.recording.open_session` reads the folder (metadata.json, signals.mcap, events.sqlite,
summary.json); this adapter adds what ingestion, exports and publishing need: the checked task,
mode, start time and outcome metrics, signals with their units, the hand trajectory, and errors as
ClinicError naming the file. Outcome metrics are metadata.json's `metrics` (if the session runtime
wrote them) plus the last progress of each goal from the events (`goal_progress`).
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from studio.clinic.errors import ClinicError
from studio.recording import SessionError, open_session
from studio.recording import folder as recording_files

# preferred trajectory signals, first found wins (patient hand, then the robot's tool)
POSITION_SIGNALS = ("patient.position", "robot.tool_position", "robot.position", "tool.position")


@dataclass(frozen=True)
class Signal:
    time_s: np.ndarray  # (N,) seconds since the session start
    values: np.ndarray  # (N, D)
    unit: str = ""


@dataclass
class SessionFolder:
    path: Path
    metadata: dict
    task: dict
    mode: str
    started_at: datetime
    metrics: dict
    _session: object = field(repr=False)
    _signals: dict[str, Signal] | None = field(default=None, repr=False)

    def signals(self) -> dict[str, Signal]:
        if self._signals is None:
            try:
                raw = self._session.signals
            except SessionError as exc:
                raise ClinicError(f"session folder: {exc}") from None
            except struct.error:  # studio.recording's reader on a record torn inside its header
                raise ClinicError(f"session folder: {self.path / recording_files.SIGNALS}: a record is cut "
                                  f"short inside its header (a killed writer); the reader cannot recover "
                                  f"the data before it") from None
            units = self._session.units
            self._signals = {n: Signal(np.asarray(t, dtype=np.float64), np.asarray(v).reshape(len(t), -1),
                                       units.get(n, "")) for n, (t, v) in raw.items()}
            if not any(len(s.time_s) for s in self._signals.values()):
                raise ClinicError(f"session folder: {self.path / recording_files.SIGNALS} holds no samples")
        return self._signals

    def position_signal(self) -> str | None:
        names = self.signals()
        for name in POSITION_SIGNALS:
            if name in names and len(names[name].time_s) >= 2:
                return name
        wide = [n for n, s in names.items() if s.values.shape[1] == 3 and len(s.time_s) >= 2]
        return wide[0] if wide else None


def exportable(signals: dict[str, Signal]) -> dict[str, Signal]:
    """The signals without image, video, audio or biometric channels (see `deidentify`)."""
    from studio.clinic.deidentify import exportable_signal

    return {n: s for n, s in signals.items() if exportable_signal(n)}


def signals_npz(signals: dict[str, Signal]) -> bytes:
    """Signals as npz bytes: arrays `NAME` (N, D) and `NAME.time_s` (N,), times from the session start."""
    arrays = {}
    for name, signal in signals.items():
        arrays[name] = signal.values
        arrays[f"{name}.time_s"] = signal.time_s
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def task_hash(document: dict) -> str:
    """SHA-256 (hex) of the task's canonical JSON, as `studio.recording` stamps it in metadata.json."""
    return recording_files.task_hash(document).removeprefix("sha256:")


def open_session_folder(path: str | Path) -> SessionFolder:
    path = Path(path)
    if not path.is_dir():
        raise ClinicError(f"session folder: {path} does not exist or is not a folder")
    meta_path = path / recording_files.METADATA
    if not meta_path.is_file():
        raise ClinicError(f"session folder: {meta_path} is missing")
    if not (path / recording_files.SIGNALS).is_file():
        raise ClinicError(f"session folder: {path / recording_files.SIGNALS} is missing")
    try:
        session = open_session(path)
        events = session.events("goal_progress")
        mode_events = session.events("mode")
    except (SessionError, KeyError, TypeError) as exc:
        raise ClinicError(f"session folder: {exc}") from None
    metadata = session.metadata
    task = metadata.get("task")
    if not isinstance(task, dict):
        raise ClinicError(f"{meta_path}: task: must be the task document (a JSON object)")
    try:
        started = datetime.fromisoformat(str(metadata.get("started_at")))
    except ValueError:
        raise ClinicError(f"{meta_path}: started_at: must be an ISO 8601 time, got {metadata.get('started_at')!r}") from None
    mode = metadata.get("mode") or (mode_events[0].payload.get("mode") if mode_events else None) or "unknown"
    if not isinstance(mode, str):
        raise ClinicError(f"{meta_path}: mode: must be a string")
    metrics = dict(metadata.get("metrics") or {})
    for event in events:  # later progress of a goal overwrites earlier
        goal, progress = event.payload.get("goal"), event.payload.get("progress")
        if isinstance(goal, str) and isinstance(progress, (int, float)):
            metrics[f"goal.{goal}.progress"] = float(progress)
    return SessionFolder(path.resolve(), metadata, task, mode,
                         started if started.tzinfo else started.replace(tzinfo=timezone.utc), metrics, session)
