"""Reading a session folder, whether it was closed cleanly or killed (an MCAP without footer).

The MCAP file is read front to back with `mcap.stream_reader.StreamReader` (the seeking reader
needs the footer); a record cut short by a kill ends the reading, and everything before it counts.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from studio.recording import folder as files
from studio.recording.signals import SignalSpec, decode_channel


class SessionError(ValueError):
    """A folder that is not a readable session; the message names the file and the problem."""


@dataclass(frozen=True)
class Event:
    t: float
    kind: str
    payload: dict


class Session:
    """One recorded session (read-only). `signals[name]` -> (t (N,), values (N, size))."""

    def __init__(self, folder: Path):
        self.folder = folder
        path = folder / files.METADATA
        if not path.is_file():
            raise SessionError(f"{folder}: not a session folder (no {files.METADATA})")
        try:
            self.metadata = json.loads(path.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError) as exc:
            raise SessionError(f"{path}: not valid JSON ({exc})") from None
        if self.metadata.get("format") != files.FORMAT:
            raise SessionError(f"{path}: format: must be {files.FORMAT!r}, got {self.metadata.get('format')!r}")
        summary = folder / files.SUMMARY
        self.summary = json.loads(summary.read_text(encoding="utf-8")) if summary.is_file() else None
        self.specs = [SignalSpec.from_json(s) for s in self.metadata["signals"]]

    @property
    def status(self) -> str:
        """completed, interrupted or faulted; a session that was never closed reads as interrupted."""
        return self.summary["status"] if self.summary else "interrupted"

    @property
    def closed_cleanly(self) -> bool:
        return bool(self.summary and self.summary.get("closed_cleanly"))

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.specs]

    @property
    def units(self) -> dict[str, str]:
        return {s.name: s.unit for s in self.specs}

    @property
    def task(self) -> dict | None:
        return self.metadata.get("task")

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        if name not in self.signals:
            raise SessionError(f"{self.folder}: signal {name!r}: not recorded (has {', '.join(self.names)})")
        return self.signals[name]

    @cached_property
    def signals(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        times, values = read_mcap(self.folder / files.SIGNALS)
        out = {}
        for s in self.specs:
            if s.name in values:
                out[s.name] = (times[s.name], values[s.name])
            else:  # killed before its first chunk: no rows, but the signal exists
                out[s.name] = (np.empty(0), np.empty((0, s.size)))
        return out

    @property
    def time(self) -> np.ndarray:
        """The common clock of all signals (they are written together, one row per tick)."""
        return self.signals[self.names[0]][0]

    def events(self, kind: str | None = None) -> list[Event]:
        path = self.folder / files.EVENTS
        if not path.is_file():
            return []
        db = sqlite3.connect(path)
        try:
            query = "SELECT t, kind, payload FROM events"
            rows = db.execute(query + " WHERE kind = ? ORDER BY t, id" if kind else query + " ORDER BY t, id",
                              (kind,) if kind else ()).fetchall()
        except sqlite3.DatabaseError as exc:
            raise SessionError(f"{path}: not a readable events database ({exc})") from None
        finally:
            db.close()
        return [Event(t, k, json.loads(p)) for t, k, p in rows]


def open_session(folder) -> Session:
    """Open a session folder for reading (cleanly closed or killed)."""
    return Session(Path(folder))


def read_mcap(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(times by signal, values by signal) from a session's MCAP, footer or not."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message

    if not path.is_file():
        return {}, {}
    channels: dict[int, Channel] = {}
    payloads: dict[int, list[bytes]] = {}
    stamps: dict[int, list[int]] = {}
    with open(path, "rb") as f:
        try:
            for record in _records(f):
                if isinstance(record, Message):
                    payloads[record.channel_id].append(record.data)
                    stamps[record.channel_id].append(record.log_time)
                elif isinstance(record, Channel):
                    channels[record.id] = record
                    payloads.setdefault(record.id, [])
                    stamps.setdefault(record.id, [])
        except (McapError, EOFError) as exc:
            if not _truncated(exc):
                raise SessionError(f"{path}: not a readable MCAP file ({exc})") from None
    times, values = {}, {}
    for cid, channel in channels.items():
        t = np.asarray(stamps[cid], dtype=np.int64) / 1e9
        try:
            decoded = decode_channel(channel.metadata, payloads[cid])
        except (KeyError, ValueError) as exc:
            raise SessionError(f"{path}: channel {channel.topic}: not a rehab-studio signal channel ({exc})") from None
        for name, (_, v) in decoded.items():
            times[name], values[name] = t, v
    return times, values


def _records(f):
    from mcap.stream_reader import StreamReader

    yield from StreamReader(f, record_size_limit=1 << 30).records


def _truncated(exc: Exception) -> bool:
    from mcap.exceptions import EndOfFile

    return isinstance(exc, (EndOfFile, EOFError))
