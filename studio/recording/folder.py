"""The session folder: its files, private modes, metadata and the events database.

    SESSION/
      metadata.json    written once at the start: format, task and its hash, software, parameters,
                       signals with units, the MCAP encoding (readable without our code)
      signals.mcap     every signal at full rate (see studio.recording.signals for the encoding)
      signals.N.mcap   N = 1, 2, ...: the segments that follow it when a recorder process died and
                       another took over (from the ring, where the first stopped); read in order of
                       N as one stream, a tick repeated at a seam counts once (`signal_segments`)
      events.sqlite    events, goal progress, mode changes, faults, commands (SQLite, WAL)
      summary.json     written once at a clean close: status, ticks, dropped rows, bytes

Patient data: folders 0700, files 0600. No file is rewritten once finished (a recorder that takes
over starts a new segment); summary.json comes into being by an atomic rename.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import sqlite3
from pathlib import Path

METADATA, SIGNALS, EVENTS, SUMMARY = "metadata.json", "signals.mcap", "events.sqlite", "summary.json"
FORMAT = "rehab-studio session"
FORMAT_VERSION = 1
FILE_MODE, DIR_MODE = 0o600, 0o700
DETAILS_EVENT = "session.details"  # the owner's closing figures; copied into summary.json "details"

EVENTS_SCHEMA = """
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY,
    t REAL NOT NULL,              -- session time, s
    kind TEXT NOT NULL,           -- mode, goal_progress, fault, command, ... (free)
    payload TEXT NOT NULL         -- JSON object
);
CREATE INDEX IF NOT EXISTS events_kind ON events (kind, t);
CREATE VIEW IF NOT EXISTS mode_changes AS
    SELECT t, json_extract(payload, '$.mode') AS mode, payload FROM events WHERE kind = 'mode';
CREATE VIEW IF NOT EXISTS goal_progress AS
    SELECT t, json_extract(payload, '$.goal') AS goal, json_extract(payload, '$.progress') AS progress, payload
    FROM events WHERE kind = 'goal_progress';
CREATE VIEW IF NOT EXISTS faults AS SELECT t, payload FROM events WHERE kind = 'fault';
CREATE TABLE IF NOT EXISTS ring_positions (  -- events taken from each ring, committed with them, so a
    ring TEXT PRIMARY KEY,                   -- recorder that takes over stores none twice
    taken INTEGER NOT NULL
);
"""
_SEGMENT = re.compile(r"^signals(?:\.([1-9][0-9]*))?\.mcap$")


def segment_name(index: int) -> str:
    """The MCAP file of segment `index`: signals.mcap, then signals.1.mcap, signals.2.mcap, ..."""
    return SIGNALS if index == 0 else f"signals.{index}.mcap"


def signal_segments(folder: Path) -> list[Path]:
    """The session's MCAP segments in recording order."""
    found = []
    for path in Path(folder).iterdir():
        match = _SEGMENT.match(path.name)
        if match and path.is_file():
            found.append((int(match.group(1) or 0), path))
    return [path for _, path in sorted(found)]


def make_private_dir(path: Path) -> Path:
    path.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)
    os.chmod(path, DIR_MODE)
    return path


def write_private_json(path: Path, data: dict) -> None:
    """Write JSON to a new file, 0600, by an atomic rename (a reader sees all of it or nothing)."""
    text = json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"
    staging = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(staging, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(staging, path)


def task_hash(task) -> str:
    """sha256 of the task's canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(task, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def software() -> dict:
    return {"name": "rehab-studio", "version": _dist_version("rehab-studio"), "python": platform.python_version(),
            "mcap": _dist_version("mcap"), "platform": platform.platform()}


def _dist_version(name: str) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return ""


def build_metadata(specs, channels, metadata: dict, started_at: str, rate_hz: float | None) -> dict:
    """The metadata.json document. `metadata` may hold `task` (the task document as JSON),
    `task_hash`, `parameters` and any other JSON fields, which are kept as given."""
    if metadata is not None and not isinstance(metadata, dict):
        raise ValueError(f"metadata: must be a JSON object (dict), got {type(metadata).__name__}")
    extra = dict(metadata or {})
    task = extra.pop("task", None)
    if task is not None and hasattr(task, "to_json"):
        task = task.to_json()
    where = {s.name: {"channel": c.topic, "field": f} for c in channels for s, f in zip(c.signals, c.fields)}
    out = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "started_at": started_at,
        "software": software(), "task": task,
        "task_hash": extra.pop("task_hash", None) or (task_hash(task) if task is not None else None),
        "parameters": extra.pop("parameters", {}), "rate_hz": rate_hz,
        "signals": [{**s.to_json(), **where[s.name]} for s in specs],  # in row order
        "units": {s.name: s.unit for s in specs},
        "files": {"signals": SIGNALS, "events": EVENTS, "summary": SUMMARY},
        "encoding": {
            "signals": "MCAP, one channel per signal group (topic /GROUP), one message per tick; "
                       "signals.mcap, then signals.1.mcap, signals.2.mcap, ... if a recorder was replaced: "
                       "one stream in that order, a tick (sequence = its index from the session start) "
                       "repeated at a seam counts once; "
                       "log_time = session time in ns since started_at; schema ros2msg, message cdr: "
                       "4-byte CDR little-endian header then float64 arrays in schema order; channel "
                       "metadata 'signals' lists name, size, unit and field",
            "events": "SQLite table events(t REAL seconds, kind TEXT, payload TEXT JSON); views "
                      "mode_changes, goal_progress, faults",
        },
    }
    for key, value in extra.items():
        out.setdefault(key, value)
    try:  # fail here, before anything is written, on metadata that is not JSON
        json.dumps(out, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"metadata: must be JSON with finite numbers ({exc})") from None
    return out


def open_events(path: Path) -> sqlite3.Connection:
    """The events database, created 0600 if new, in WAL mode."""
    if not path.exists():
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE))
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: a killed process loses no commit
    db.executescript(EVENTS_SCHEMA)
    return db


def check_new_folder(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{folder}: not a folder")
    if folder.is_dir() and any(folder.iterdir()):
        raise ValueError(f"{folder}: not empty (a session folder is written once; choose a new one)")
