"""Reading a session folder, whether it was closed cleanly or killed (an MCAP without footer).

Each MCAP file is read front to back (the seeking reader needs the footer), with mcap's record
classes; a record cut short by a kill ends the reading, and everything before it counts. A folder
whose recorder was replaced holds several segments (signals.mcap, signals.1.mcap, ...):
`read_signals` reads them in order as one stream, every reader of sessions goes through it.
"""

from __future__ import annotations

import json
import sqlite3
import struct
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
from mcap.opcode import Opcode

from studio.recording import folder as files
from studio.recording import mcap_file
from studio.recording.signals import SignalSpec, channel_layout, decode_channel


class SessionError(ValueError):
    """A folder that is not a readable session; the message names the file and the problem."""


@dataclass(frozen=True)
class Event:
    t: float
    kind: str
    payload: dict
    id: int = 0  # the row's id in events.sqlite: `events(after_id=...)` reads only newer ones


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
    def details(self) -> dict:
        """The closing figures the session gave (`Recording.close(details=...)`), e.g. lateness."""
        return dict((self.summary or {}).get("details") or {})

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
        times, values = read_signals(self.folder)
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

    def tail(self) -> "SignalTail":
        """A follower of the signals as the recorder writes them (a live session)."""
        return SignalTail(self.folder)

    def events(self, kind: str | None = None, after_id: int = 0, timeout_s: float = 5.0) -> list[Event]:
        """`timeout_s`: how long to wait for the recorder's lock (it holds one while it creates the
        database); then SessionError."""
        path = self.folder / files.EVENTS
        if not path.is_file():
            return []
        db = sqlite3.connect(path, timeout=timeout_s)
        try:
            query = "SELECT t, kind, payload, id FROM events WHERE id > ?"
            rows = db.execute(query + " AND kind = ? ORDER BY t, id" if kind else query + " ORDER BY t, id",
                              (after_id, kind) if kind else (after_id,)).fetchall()
        except sqlite3.DatabaseError as exc:
            raise SessionError(f"{path}: not a readable events database ({exc})") from None
        finally:
            db.close()
        return [Event(t, k, json.loads(p), i) for t, k, p, i in rows]


def open_session(folder) -> Session:
    """Open a session folder for reading (cleanly closed or killed)."""
    return Session(Path(folder))


def read_signals(folder: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(times by signal, values by signal) of all of a session's MCAP segments, in order, as one
    stream. A tick at a seam that both segments hold (its recorder died after writing it but
    before giving its slot back) counts once."""
    parts, last_t = [], -np.inf
    for path in files.signal_segments(folder):
        times, values = read_mcap(path)
        found = _newer({name: (times[name], values[name]) for name in values}, last_t)
        last_t = max([last_t] + [float(t[-1]) for t, _ in found.values() if len(t)])
        parts.append(found)
    joined = _joined(parts)
    return {n: t for n, (t, _) in joined.items()}, {n: v for n, (_, v) in joined.items()}


def _newer(signals: dict, after_t: float) -> dict:
    """{name: (t, values)} without the rows at or before `after_t` (already read from a segment before)."""
    return {name: (t[t > after_t], v[t > after_t]) for name, (t, v) in signals.items()}


def _joined(parts: list[dict]) -> dict:
    """{name: (t, values)} of consecutive parts, concatenated."""
    out = {}
    for part in parts:
        for name, (t, v) in part.items():
            if name in out:
                t0, v0 = out[name]
                t, v = np.concatenate([t0, t]), np.concatenate([v0, v])
            out[name] = (t, v)
    return out


def read_mcap(path: Path) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(times by signal, values by signal) from a session's MCAP, footer or not.

    Front to back (`mcap_file.records`): a record cut short by a kill ends the reading. Chunks in
    the recorder's packed layout decode with one numpy view each; others record by record."""
    if not path.is_file():
        return {}, {}
    found = _Messages(path)
    try:
        with open(path, "rb") as f:
            for opcode, body in mcap_file.records(f):
                if opcode == Opcode.CHUNK:
                    data = mcap_file.chunk_data(body)
                    if not found.take_packed(data):
                        for inner, inner_body in mcap_file.chunk_records(data):
                            found.take(inner, inner_body)
                else:
                    found.take(opcode, body)
    except SessionError:
        raise
    except (ValueError, struct.error, EOFError) as exc:  # bad magic, a broken chunk, a bad record
        raise SessionError(f"{path}: not a readable MCAP file ({exc})") from None
    return found.signals()


class SignalTail:
    """Follows a session's MCAP while it grows: `read()` returns the signals of the records
    completed since the last call ({name: (t (n,), values (n, size))}), and never a record the
    recorder is still writing (it is read again, whole, next time). When a recorder was replaced it
    goes on into the next segment (the torn end of the one before is never completed), a tick both
    hold returned once. `finished`: the footer was read."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.finished = False
        self._file = None
        self._last_t = -np.inf
        self._open(0)

    def _open(self, segment: int) -> None:
        self.close()
        self.segment, self.path, self.offset = segment, self.folder / files.segment_name(segment), 0
        self._messages = _Messages(self.path)

    def read(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        parts = []
        while True:
            replaced = (self.folder / files.segment_name(self.segment + 1)).is_file()  # (before the read)
            found = _newer(self._read_segment(), self._last_t)
            self._last_t = max([self._last_t] + [float(t[-1]) for t, _ in found.values() if len(t)])
            parts.append(found)
            if self.finished or not replaced:
                return _joined(parts)
            self._open(self.segment + 1)  # what this one holds is all read: its recorder is gone

    def _read_segment(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        if self._file is None:
            if not self.path.is_file():
                return {}
            self._file = open(self.path, "rb")
        self._file.seek(self.offset)
        data = self._file.read()
        at = 0
        if self.offset == 0:
            if len(data) < len(mcap_file.MAGIC):
                return {}
            if data[:len(mcap_file.MAGIC)] != mcap_file.MAGIC:
                raise SessionError(f"{self.path}: not an MCAP file (no MCAP magic at the start)")
            at = len(mcap_file.MAGIC)
        found = self._messages
        try:
            while not self.finished and at + 9 <= len(data):
                opcode, length = struct.unpack_from("<BQ", data, at)
                if at + 9 + length > len(data):
                    break  # still being written
                body = data[at + 9:at + 9 + length]
                at += 9 + length
                if opcode == Opcode.CHUNK:
                    chunk = mcap_file.chunk_data(body)
                    if not found.take_packed(chunk):
                        for inner, inner_body in mcap_file.chunk_records(chunk):
                            found.take(inner, inner_body)
                elif opcode == Opcode.FOOTER:
                    self.finished = True
                else:
                    found.take(opcode, body)
        except (ValueError, struct.error) as exc:
            raise SessionError(f"{self.path}: not a readable MCAP file ({exc})") from None
        self.offset += at
        times, values = found.signals()
        found.clear()
        return {name: (times[name], values[name]) for name in values}

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class _Messages:
    """Messages by channel, as the reading finds them; decoded in one go at the end."""

    def __init__(self, path: Path):
        self.path = path
        self.channels, self.layouts = {}, {}
        self.packed: list[bytes] = []          # chunks in the recorder's layout
        self.layout: mcap_file.PackedLayout | None = None
        self.loose_t: dict[int, list[int]] = {}  # messages of any other layout
        self.loose: dict[int, list[bytes]] = {}

    def take(self, opcode: int, body: bytes) -> None:
        if opcode == Opcode.CHANNEL:  # (the summary section repeats them)
            channel = mcap_file.channel_record(body)
            if channel.id not in self.channels:
                try:
                    self.layouts[channel.id] = channel_layout(channel.metadata)[2]
                except (KeyError, ValueError, TypeError) as exc:
                    raise SessionError(f"{self.path}: channel {channel.topic}: not a rehab-studio signal "
                                       f"channel ({exc})") from None
                self.channels[channel.id] = channel
                self.loose_t[channel.id], self.loose[channel.id] = [], []
                self.layout = None if self.packed else self._packed_layout()
        elif opcode == Opcode.MESSAGE and (message := mcap_file.message_record(body)):
            cid, log_time, payload = message
            dtype = self.layouts.get(cid)
            if dtype is not None and len(payload) == dtype.itemsize:
                self.loose_t[cid].append(log_time)
                self.loose[cid].append(payload)

    def _packed_layout(self):
        ids = sorted(self.layouts)
        return mcap_file.PackedLayout(ids, [self.layouts[cid] for cid in ids])

    def take_packed(self, data: bytes) -> bool:
        """Keep a chunk whole if it is in the recorder's tick-major layout."""
        if self.layout is None or not self.layout.matches(data):
            return False
        self.packed.append(data)
        return True

    def clear(self) -> None:
        """Forget the messages taken (the channels stay known): for reading on from here."""
        self.packed = []
        for cid in self.channels:
            self.loose_t[cid], self.loose[cid] = [], []

    def signals(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        ticks = self.layout.unpack(b"".join(self.packed)) if self.packed else None
        times, values = {}, {}
        for cid, channel in self.channels.items():
            dtype = self.layouts[cid]
            t = np.asarray(self.loose_t[cid], dtype=np.uint64)
            messages = np.frombuffer(b"".join(self.loose[cid]), dtype=dtype)
            if ticks is not None:
                j = self.layout.channel_ids.index(cid)
                t, messages = np.concatenate([ticks[f"log_time{j}"], t]), np.concatenate([ticks[f"data{j}"], messages])
                if len(self.loose_t[cid]):  # both kinds in one file: back into time order
                    order = np.argsort(t, kind="stable")
                    t, messages = t[order], messages[order]
            for name, (_, v) in decode_channel(channel.metadata, messages).items():
                times[name], values[name] = t.astype(np.int64) / 1e9, v
        return times, values
