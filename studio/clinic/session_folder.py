"""Reading a patient session folder (written by `studio.recording`) for ingestion, export and publishing.

A session folder holds `metadata.json` (the task and its hash, mode, parameters, units, start time,
outcome metrics), `signals.mcap` (every signal) and `events.sqlite`. This module needs only the
metadata and the signals; a missing or corrupt folder raises ClinicError naming the file.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from studio.clinic.errors import ClinicError

METADATA = "metadata.json"
SIGNALS = "signals.mcap"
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
    _signals: dict[str, Signal] | None = field(default=None, repr=False)

    @property
    def task(self) -> dict:
        return self.metadata["task"]

    @property
    def mode(self) -> str:
        return self.metadata["mode"]

    @property
    def started_at(self) -> datetime:
        return self.metadata["_started_at"]

    @property
    def metrics(self) -> dict:
        return self.metadata.get("metrics", {})

    def signals(self) -> dict[str, Signal]:
        if self._signals is None:
            self._signals = read_signals(self.path / SIGNALS, self.metadata.get("units", {}))
        return self._signals

    def position_signal(self) -> str | None:
        names = self.signals()
        for name in POSITION_SIGNALS:
            if name in names:
                return name
        wide = [n for n, s in names.items() if s.values.shape[1] == 3]
        return wide[0] if wide else None


def task_hash(document: dict) -> str:
    """SHA-256 of the task's canonical JSON (sorted keys, no spaces): the task's version identity."""
    text = json.dumps(document, sort_keys=True, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def open_session_folder(path: str | Path) -> SessionFolder:
    path = Path(path)
    if not path.is_dir():
        raise ClinicError(f"session folder: {path} does not exist or is not a folder")
    meta_path = path / METADATA
    try:
        metadata = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ClinicError(f"session folder: {meta_path} is missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ClinicError(f"session folder: {meta_path} is not valid JSON ({exc})") from None
    if not isinstance(metadata, dict):
        raise ClinicError(f"{meta_path}: must be a JSON object")
    for key, kind in (("task", dict), ("mode", str), ("started_at", str)):
        if not isinstance(metadata.get(key), kind):
            raise ClinicError(f"{meta_path}: {key}: must be a JSON {kind.__name__}")
    try:
        started = datetime.fromisoformat(metadata["started_at"])
    except ValueError:
        raise ClinicError(f"{meta_path}: started_at: must be an ISO 8601 time, got {metadata['started_at']!r}") from None
    metadata["_started_at"] = started if started.tzinfo else started.replace(tzinfo=timezone.utc)
    if not (path / SIGNALS).is_file():
        raise ClinicError(f"session folder: {path / SIGNALS} is missing")
    return SessionFolder(path.resolve(), metadata)


def read_signals(path: Path, units: dict) -> dict[str, Signal]:
    """Signals from the MCAP file, times made relative to the first sample of the session.

    Each channel is one signal; each message a block of samples, JSON {"t": [s...], "values": [[...]...]}
    with absolute times in seconds. A file cut short by a crash is read up to its last whole message.
    """
    from mcap.exceptions import McapError
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message

    blocks: dict[int, list] = {}
    topics: dict[int, str] = {}
    try:
        with open(path, "rb") as stream:
            for record in StreamReader(stream).records:
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    blocks.setdefault(record.channel_id, []).append(json.loads(record.data))
    except (McapError, ValueError, KeyError, EOFError) as exc:
        if not blocks:
            raise ClinicError(f"session folder: {path} is not a readable MCAP file ({type(exc).__name__}: {exc})") from None
    signals: dict[str, Signal] = {}
    for channel, parts in blocks.items():
        try:
            t = np.concatenate([np.asarray(p["t"], dtype=np.float64) for p in parts])
            v = np.concatenate([np.asarray(p["values"], dtype=np.float64).reshape(len(p["t"]), -1) for p in parts])
        except (KeyError, TypeError, ValueError):
            raise ClinicError(f"session folder: {path}: channel {topics.get(channel, channel)!r} holds "
                              f"messages that are not sample blocks") from None
        name = topics.get(channel, str(channel))
        signals[name] = Signal(t, v, str(units.get(name, "")))
    if not signals:
        raise ClinicError(f"session folder: {path} holds no signals")
    start = min(float(s.time_s[0]) for s in signals.values() if len(s.time_s))
    return {n: Signal(s.time_s - start, s.values, s.unit) for n, s in signals.items()}
