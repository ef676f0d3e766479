"""Starting and closing a recording: the owner's side (ring segment, recorder process, folder)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from studio.recording import folder as files
from studio.recording.ring import (CLOSE_REQUEST, LOOP_EV_HEAD, LOOP_EV_TAIL, OWNER_EV_HEAD, OWNER_EV_TAIL,
                                   RECORDER_STATE, SIG_DROPPED, SIG_HEAD, SIG_TAIL, STATUSES, RecorderState,
                                   RingWriter, _Views, create_segment, owner_event_writer)
from studio.recording.signals import SignalSpec, as_specs, channels, columns

COMPRESSIONS = ("zstd", "lz4", "none")
MAX_RESTARTS = 20  # recorders started after the first one died, per session (a recorder that keeps dying is a fault)


@dataclass(frozen=True)
class RecordingSummary:
    """What `Recording.close` reports. ticks: rows recorded (all segments); dropped: rows the full
    ring refused; bytes: all files of the session folder."""

    folder: str
    status: str
    ticks: int
    dropped: int
    events: int
    events_dropped: int
    bytes: int
    closed_cleanly: bool
    recorder_cpu_s: float | None = None  # CPU time the recorder process used, start to close
    details: dict = field(default_factory=dict)  # what the owner passed to close(details=...)

    def to_json(self) -> dict:
        return asdict(self)


class Recording:
    """A session being recorded. Made by `start_recording`; end it with `close`. The owner calls
    `supervise()` now and then (the session does, 10 times a second): a recorder process that died
    is replaced by one that goes on from the ring into a new segment file."""

    def __init__(self, folder: Path, specs: list[SignalSpec], shm, layout, process, config: dict):
        self.folder, self.signals, self.layout = folder, specs, layout
        self.columns = columns(specs)
        self._shm, self._process, self._config = shm, process, config
        self._views = _Views(shm, layout)
        self._events = owner_event_writer(self._views)
        self._summary: RecordingSummary | None = None
        self.segment = 0  # the segment the current recorder writes (signals.mcap, then signals.N.mcap)

    @property
    def width(self) -> int:
        return self.layout.width

    def writer(self) -> RingWriter:
        """The producer's handle for the loop (one process writes through it). Picklable."""
        return RingWriter(self.layout, self.columns)

    def event(self, t: float, kind: str, payload: dict | None = None) -> bool:
        """Record an event from the owning process (its own ring, so the loop's stays single-producer)."""
        if self._summary is not None:
            raise RuntimeError("recording: already closed")
        return self._events.put(t, kind, payload)

    @property
    def recorder_pid(self) -> int:
        return self._process.pid

    @property
    def recorder_alive(self) -> bool:
        return self._process.poll() is None

    @property
    def dropped(self) -> int:
        return int(self._views.counters[SIG_DROPPED])

    def supervise(self, t: float | None = None) -> bool:
        """Whether a recorder is running, after replacing one that died (up to MAX_RESTARTS times).

        Cheap (one non-blocking wait on the child) and never blocks: the replacement is started, not
        waited for; the ring keeps the loop's rows meanwhile (what overflows it is counted as
        dropped). The death is recorded as a `fault` event {reason: recorder_lost, ...}; the new
        recorder records `recording.resumed` and writes the next segment."""
        if self._summary is not None:
            return False
        code = self._process.poll()
        if code is None:
            return True
        counters = self._views.counters
        restart = self.segment < MAX_RESTARTS
        self._events.put(self._last_t() if t is None else t, "fault", {
            "reason": "recorder_lost", "exit_code": code, "segment": self.segment,
            "rows_in_ring": int(counters[SIG_HEAD]) - int(counters[SIG_TAIL]),
            "rows_dropped_total": self.dropped, "restarted": restart})
        if not restart:
            return False
        self.segment += 1
        counters[RECORDER_STATE] = RecorderState.STARTING
        self._process = _spawn_recorder({**self._config, "segment": self.segment})
        return True

    def _pending(self) -> bool:
        """Rows or events the ring holds that no recorder has stored yet."""
        c = self._views.counters
        return any(int(c[head]) > int(c[tail]) for head, tail in
                   ((SIG_HEAD, SIG_TAIL), (LOOP_EV_HEAD, LOOP_EV_TAIL), (OWNER_EV_HEAD, OWNER_EV_TAIL)))

    def close(self, status: str = "completed", details: dict | None = None, timeout: float = 60.0) -> RecordingSummary:
        """Stop recording once the ring is drained; close every file; return the summary.

        status: completed, interrupted or faulted. details: the session's closing figures (JSON,
        e.g. lateness p50/p99/max and late ticks), kept in summary.json under `details` and as a
        `session.details` event. Safe to call twice."""
        if self._summary is not None:
            return self._summary
        if status not in STATUSES:
            raise ValueError(f"status: must be one of {', '.join(STATUSES)}, got {status!r}")
        if details:
            self._events.put(self._last_t(), files.DETAILS_EVENT, details)
        if self._process.poll() is not None and self._pending():
            self.supervise()  # a dead recorder: one more drains what the ring still holds
        self._views.counters[CLOSE_REQUEST] = 1 + STATUSES.index(status)
        try:
            self._process.wait(timeout)
        except subprocess.TimeoutExpired:  # stuck: end it; the MCAP then lacks a footer, like a killed one
            self._process.kill()
            self._process.wait()
        finished = int(self._views.counters[RECORDER_STATE]) == RecorderState.FINISHED
        summary_path = self.folder / files.SUMMARY
        if finished and summary_path.exists():
            written = json.loads(summary_path.read_text())
        else:  # the recorder died: say so in a summary of our own
            written = {"status": status, "closed_cleanly": False, "details": dict(details or {}), "recorder_exitcode": self._process.returncode,
                       "ended_at": datetime.now(timezone.utc).isoformat(), "rows_written": int(self._views.counters[SIG_HEAD]),
                       "ticks": int(self._views.counters[SIG_TAIL]), "dropped": self.dropped,
                       "segments": [p.name for p in files.signal_segments(self.folder)]}
            if not summary_path.exists():
                files.write_private_json(summary_path, written)
        self._summary = RecordingSummary(
            folder=str(self.folder), status=written["status"], ticks=int(written.get("ticks", 0)),
            dropped=int(written.get("dropped", self.dropped)), events=int(written.get("events", 0)),
            events_dropped=int(written.get("events_dropped", 0)),
            bytes=sum(p.stat().st_size for p in self.folder.iterdir() if p.is_file()),
            closed_cleanly=bool(written.get("closed_cleanly", False)), recorder_cpu_s=written.get("recorder_cpu_s"),
            details=written.get("details", dict(details or {})))
        self._release()
        return self._summary

    def _last_t(self) -> float:
        head = int(self._views.counters[SIG_HEAD])
        return float(self._views.rows[(head - 1) % self.layout.capacity, 0]) if head else 0.0

    def _release(self) -> None:
        self._events = None
        self._views.release()
        try:
            self._shm.unlink()
        except FileNotFoundError:
            pass

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, kind, exc, tb) -> None:
        self.close("completed" if kind is None else "interrupted")


def start_recording(folder, signals, metadata: dict | None = None, *, rate_hz: float | None = 1000.0,
                    capacity: int = 32768, chunk_seconds: float = 0.01, compression: str = "zstd",
                    start_timeout: float = 60.0) -> Recording:
    """Create the session folder and the ring, start the recorder process, return the Recording.

    folder: a new or empty folder (made 0700). signals: SignalSpec (or (name, size, unit)) in row
    order. metadata: JSON; `task` (the task document), `task_hash`, `parameters`, anything else.
    capacity: rows the ring holds before it drops (32768: 33 s at 1 kHz, ~20 MB at 80 values a
    row). Returns once the recorder has its files open; raises ValueError for bad input,
    RuntimeError if the recorder fails."""
    folder = Path(folder)
    specs = as_specs(signals)
    if compression not in COMPRESSIONS:
        raise ValueError(f"compression: must be one of {', '.join(COMPRESSIONS)}, got {compression!r}")
    if not 0 < chunk_seconds <= 1:
        raise ValueError(f"chunk_seconds: must be in (0, 1], got {chunk_seconds}")
    files.check_new_folder(folder)
    started_at = datetime.now(timezone.utc).isoformat()
    document = files.build_metadata(specs, channels(specs), metadata or {}, started_at, rate_hz)
    files.make_private_dir(folder)
    files.write_private_json(folder / files.METADATA, document)
    shm, layout = create_segment(sum(s.size for s in specs), capacity)
    config = {"layout": asdict(layout), "folder": str(folder.resolve()), "signals": [s.to_json() for s in specs],
              "chunk_seconds": chunk_seconds, "compression": compression, "owner": os.getpid()}
    process = _spawn_recorder(config)
    recording = Recording(folder, specs, shm, layout, process, config)
    _wait_ready(recording, start_timeout)
    return recording


def _spawn_recorder(config: dict) -> subprocess.Popen:
    """`python -m studio.recording.recorder CONFIG` running this very copy of the package (a fresh
    interpreter: nothing of the caller's main module or threads is inherited, unlike fork or
    multiprocessing's spawn)."""
    import studio

    root = str(Path(studio.__file__).resolve().parents[1])
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.Popen([sys.executable, "-m", "studio.recording.recorder", json.dumps(config)],
                            env=env, stdin=subprocess.DEVNULL, start_new_session=False)


def _wait_ready(recording: Recording, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while int(recording._views.counters[RECORDER_STATE]) == RecorderState.STARTING:
        if recording._process.poll() is not None or time.monotonic() > deadline:
            recording._process.kill()
            recording._process.wait()
            error = recording.folder / "recorder-error.txt"
            detail = error.read_text().strip().splitlines()[-1] if error.exists() else "no error written"
            recording._release()
            raise RuntimeError(f"recording: the recorder process did not start ({detail})")
        time.sleep(0.005)
