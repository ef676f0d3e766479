"""The recorder process: drains the ring into the session folder.

Signals go to MCAP (`mcap_file.McapFile`) in chunks of `chunk_seconds` of session time; each
finished chunk is written straight to the OS (the file is unbuffered), and only then are its rows'
ring slots given back (`RingReader.commit_rows`): a recorder killed at any moment leaves what it had
not written in the ring, for the recorder that takes over (config `segment` > 0: a new file
`signals.N.mcap`, never an old one reopened). A chunk is also closed when it has waited
`chunk_seconds` of wall time (a stalled or killed producer). Events go to SQLite (WAL), one
transaction per batch that also stores how far each event ring was taken. A thread of its own
fsyncs the file about once a second, for power loss (the drain never waits on the disk).

It ends when the owner asks (`CLOSE_REQUEST`), on SIGTERM, or when its parent is gone (the owner
was killed): then it drains what is left and closes every file as `interrupted`. SIGINT is ignored:
Ctrl-C reaches the whole process group, and the owner closes the recording itself.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from studio.recording import folder as files
from studio.recording.mcap_file import McapFile, TickPacker
from studio.recording.ring import RecorderState, RingLayout, RingReader
from studio.recording.signals import CDR_LE_HEADER, MESSAGE_ENCODING, SCHEMA_ENCODING, SignalSpec, channels

POLL_S = 0.002  # each wake-up costs ~30 us of CPU (timer, switches); 2 ms keeps a chunk on disk within ~12 ms
FSYNC_EVERY_S = float(os.environ.get("REHAB_FSYNC_S", "1.0"))


class McapSink:
    """The session's MCAP file: one channel per signal group, chunks closed by session time."""

    def __init__(self, path: Path, specs, metadata: dict, chunk_seconds: float, compression: str,
                 first_row: int = 0, segment: int = 0):
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, files.FILE_MODE)
        self.file = os.fdopen(fd, "wb", buffering=0)  # unbuffered: a finished chunk is at once the OS's
        self.mcap = McapFile(self.file, compression)
        self.mcap.add_metadata("rehab-studio", {"metadata.json": json.dumps(metadata, sort_keys=True)})
        self.mcap.add_metadata("rehab-studio.segment", {"index": str(segment), "first_row": str(first_row)})
        self.channels = []
        for c in channels(specs):
            schema = self.mcap.add_schema(c.schema_name, SCHEMA_ENCODING, c.schema_text().encode())
            self.channels.append((self.mcap.add_channel(c.topic, MESSAGE_ENCODING, schema, c.metadata()), c))
        self._packer = TickPacker([cid for cid, _ in self.channels],
                                  [(c.message_dtype, CDR_LE_HEADER, c.value_places()) for _, c in self.channels],
                                  sum(spec.size for spec in specs))
        self.chunk_ns = int(round(chunk_seconds * 1e9))
        self.chunk_seconds = chunk_seconds
        self.pending: list[np.ndarray] = []  # rows of the chunk being built
        self.pending_since = 0.0
        self.first_row = self.next_row = int(first_row)  # ring indexes: the message sequence numbers
        self.first_t = self.last_t = None
        self._stop_sync = threading.Event()
        self._syncer = threading.Thread(target=self._sync_every_second, name="fsync", daemon=True)
        self._syncer.start()

    def _sync_every_second(self) -> None:
        # fsync can block for seconds on a busy disk: never in the draining thread (the ring would fill)
        while not self._stop_sync.wait(FSYNC_EVERY_S):
            os.fsync(self.file.fileno())

    def add(self, block: np.ndarray) -> None:
        """Rows (n, 1 + width), time first: kept until they span a chunk, then written."""
        if not len(block):
            return
        if not self.pending:
            self.pending_since = time.monotonic()
        self.pending.append(block)
        self.first_t = float(block[0, 0]) if self.first_t is None else self.first_t
        self.last_t = float(block[-1, 0])
        rows = np.concatenate(self.pending) if len(self.pending) > 1 else block
        times = _nanoseconds(rows[:, 0])
        start = 0
        while True:  # every full chunk's worth: [t0, t0 + chunk)
            cut = start + int(np.searchsorted(times[start:], times[start] + self.chunk_ns))
            if cut >= len(rows):
                break
            self._write(rows[start:cut], times[start:cut])
            start = cut
        self.pending = [rows[start:]] if start else [rows]
        if start:
            self.pending_since = time.monotonic()

    def end_chunk_if_old(self) -> None:
        """Write the chunk being built if it has waited a chunk's time (a stalled or killed producer)."""
        if self.pending and time.monotonic() - self.pending_since >= self.chunk_seconds:
            self.end_chunk()

    def end_chunk(self) -> None:
        if self.pending:
            rows = np.concatenate(self.pending)
            self.pending = []
            self._write(rows, _nanoseconds(rows[:, 0]))

    @property
    def ticks(self) -> int:
        """Rows written to this segment."""
        return self.next_row - self.first_row

    def _write(self, rows: np.ndarray, times: np.ndarray) -> None:
        messages = self._packer.pack(rows[:, 1:], times, self.next_row)
        self.mcap.add_chunk(messages, self._packer.channel_ids)
        self.next_row += len(rows)

    def finish(self) -> None:
        self.end_chunk()
        self._stop_sync.set()
        self._syncer.join()
        self.mcap.finish()  # summary, footer
        os.fsync(self.file.fileno())
        self.file.close()


def _ring_time(reader: RingReader) -> float:
    """The session time where the ring stands: its oldest row not yet taken, else its newest (0 before any)."""
    at = reader.taken if reader.pending_rows() > 0 else reader.taken - 1
    return float(reader._views.rows[at % reader.layout.capacity, 0]) if at >= 0 else 0.0


def _nanoseconds(t: np.ndarray) -> np.ndarray:
    return np.maximum(np.rint(t * 1e9), 0).astype(np.uint64)


class EventSink:
    def __init__(self, path: Path):
        self.db = files.open_events(path)
        self.count = 0
        self.details: dict = {}  # the owner's closing figures (`Recording.close(details=...)`)
        for (payload,) in self.db.execute("SELECT payload FROM events WHERE kind = ?", (files.DETAILS_EVENT,)):
            self.details.update(json.loads(payload))  # stored by a recorder this one took over from

    def positions(self) -> dict[str, int]:
        """How far each event ring had been taken when the last batch was committed."""
        return dict(self.db.execute("SELECT ring, taken FROM ring_positions").fetchall())

    def add(self, events, positions: dict[str, int] | None = None) -> None:
        """Store `events` and, in the same transaction, the ring `positions` they were taken up to."""
        if not events:
            return
        rows = [(t, kind, json.dumps(payload, separators=(",", ":"), allow_nan=False)) for t, kind, payload in events]
        for _, kind, payload in events:
            if kind == files.DETAILS_EVENT:
                self.details.update(payload)
        with self.db:
            self.db.execute("BEGIN")
            self.db.executemany("INSERT INTO events (t, kind, payload) VALUES (?, ?, ?)", rows)
            if positions:
                self.db.executemany("INSERT OR REPLACE INTO ring_positions (ring, taken) VALUES (?, ?)",
                                    list(positions.items()))
        self.count += len(rows)

    def close(self) -> None:
        self.db.close()


def main(config: dict) -> str:
    """Entry point of the recorder process (`config` from `studio.recording.start_recording`)."""
    os.umask(0o077)
    _out_of_the_loops_way(int(config.get("owner", os.getppid())))
    _raise_priority()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stop = {"status": None}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(status="interrupted"))
    layout = RingLayout(**config["layout"])
    folder = Path(config["folder"])
    reader = RingReader(layout)
    try:
        status = _record(reader, folder, config, stop)
    except BaseException:
        reader.set_state(RecorderState.FAILED)
        (folder / "recorder-error.txt").write_text(traceback.format_exc())
        raise
    finally:
        reader.close()
    return status


def _out_of_the_loops_way(owner: int) -> None:
    """Off the CPUs of a real-time loop that started it, if any others are left: it inherits the
    loop's pinning (not its SCHED_FIFO, which resets on fork: `haptics.loop.realtime_scheduling`),
    and on the loop's CPU each chunk's work would delay the loop's ticks. An owner at normal
    priority keeps its recorder where it put it (a job the user pinned stays on its CPUs)."""
    if not hasattr(os, "sched_setaffinity"):
        return
    try:
        if os.sched_getscheduler(owner) & ~getattr(os, "SCHED_RESET_ON_FORK", 0) not in (os.SCHED_FIFO, os.SCHED_RR):
            return
        others = set(range(os.cpu_count() or 1)) - os.sched_getaffinity(owner)
        if others:
            os.sched_setaffinity(0, others)
    except OSError:  # the owner gone, or those CPUs not ours to use: stay where it is
        pass


def _raise_priority() -> bool:
    """nice -10 where allowed (root or CAP_SYS_NICE): on a busy machine a wake-up then comes soon, so
    a finished chunk reaches the disk within the crash-safety bound. Elsewhere it runs as it is."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, max(-10, os.getpriority(os.PRIO_PROCESS, 0) - 10))
        return True
    except OSError:
        return False


def _record(reader: RingReader, folder: Path, config: dict, stop: dict) -> str:
    specs = [SignalSpec.from_json(s) for s in config["signals"]]  # checked by the owner
    metadata = json.loads((folder / files.METADATA).read_text())
    segment = int(config.get("segment", 0))
    sink = McapSink(folder / files.segment_name(segment), specs, metadata, config["chunk_seconds"],
                    config["compression"], first_row=reader.taken, segment=segment)
    events = EventSink(folder / files.EVENTS)
    reader.skip_events(events.positions())
    parent = config.get("owner", os.getppid())  # (from the config: the owner may be gone before we get here)
    dropped_seen = 0
    if segment:  # taking over from a recorder that died: say from where, and what the ring refused meanwhile
        events.add([(_ring_time(reader), "recording.resumed",
                     {"segment": segment, "file": files.segment_name(segment), "from_row": reader.taken,
                      "rows_dropped_total": reader.dropped})])
    reader.set_state(RecorderState.READY)
    while True:
        block = reader.take_rows()
        sink.add(block)
        batch = reader.take_events()
        if reader.dropped != dropped_seen:  # say when the ring overflowed, at the time it did
            dropped_seen = reader.dropped
            batch.append((sink.last_t if sink.last_t is not None else 0.0, "recording.dropped",
                          {"rows_dropped_total": dropped_seen}))
        events.add(batch, reader.event_positions)
        reader.commit_events()
        sink.end_chunk_if_old()
        reader.commit_rows(sink.next_row)
        status = stop["status"] or reader.close_request()
        if status is None and os.getppid() != parent:
            status = "interrupted"  # the owner was killed: keep what we have
        if status is not None and reader.pending_rows() == 0:
            break
        if not len(block):
            time.sleep(POLL_S)
    events.add(reader.take_events(), reader.event_positions)
    reader.commit_events()
    sink.finish()
    reader.commit_rows(sink.next_row)
    count = events.db.execute("SELECT count(*) FROM events").fetchone()[0]
    events.close()
    segments = [p.name for p in files.signal_segments(folder)]
    summary = {
        "status": status, "closed_cleanly": True, "ended_at": datetime.now(timezone.utc).isoformat(),
        "ticks": sink.next_row, "dropped": reader.dropped, "events": count,
        "events_dropped": reader.events_dropped, "recorder_cpu_s": time.process_time(),
        "first_t": sink.first_t, "last_t": sink.last_t, "details": events.details,
        "segments": segments, "recorder_restarts": segment,
        "bytes": {name: (folder / name).stat().st_size for name in (*segments, files.EVENTS, files.METADATA)},
    }
    files.write_private_json(folder / files.SUMMARY, summary)
    reader.set_state(RecorderState.FINISHED)
    return status


if __name__ == "__main__":
    import sys

    main(json.loads(sys.argv[1]))
