"""The recorder process: drains the ring into the session folder.

Signals go to MCAP in chunks of about `chunk_seconds` of session time; each finished chunk is
pushed through Python's buffer to the OS at once (`Writer.flush`), so a kill -9 of any process loses
at most the open chunk. A chunk is also closed when it has waited `chunk_seconds` of wall time (a
stalled or killed producer). Events go to SQLite (WAL), one transaction per batch. A thread of
its own fsyncs the file about once a second, for power loss (the drain never waits on the disk).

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
from studio.recording.ring import RecorderState, RingLayout, RingReader
from studio.recording.signals import MESSAGE_ENCODING, SCHEMA_ENCODING, SignalSpec, channels

POLL_S = 0.001
FSYNC_EVERY_S = 1.0


class McapSink:
    """The MCAP writer for one session: one channel per signal group, chunks closed by time."""

    def __init__(self, path: Path, specs, metadata: dict, chunk_seconds: float, compression: str):
        from mcap.writer import CompressionType, IndexType, Writer

        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, files.FILE_MODE)
        self.file = os.fdopen(fd, "wb")
        self.writer = Writer(self.file, chunk_size=1 << 30,  # we close chunks by time, not by size
                             compression=CompressionType[compression.upper()],
                             index_types=IndexType.ALL & ~IndexType.MESSAGE)  # chunk indexes suffice
        self.writer.start(profile="", library="rehab-studio")
        self.writer.add_metadata("rehab-studio", {"metadata.json": json.dumps(metadata, sort_keys=True)})
        self.channels = []
        for c in channels(specs):
            schema = self.writer.register_schema(c.schema_name, SCHEMA_ENCODING, c.schema_text().encode())
            cid = self.writer.register_channel(c.topic, MESSAGE_ENCODING, schema, c.metadata())
            self.channels.append((cid, c))
        self.writer.flush()
        self.chunk_ns = int(round(chunk_seconds * 1e9))
        self.chunk_seconds = chunk_seconds
        self.chunk_start_ns: int | None = None
        self.chunk_opened_wall = 0.0
        self.ticks = 0
        self.first_t = self.last_t = None
        self._stop_sync = threading.Event()
        self._syncer = threading.Thread(target=self._sync_every_second, name="fsync", daemon=True)
        self._syncer.start()

    def _sync_every_second(self) -> None:
        # fsync can block for seconds on a busy disk: never in the draining thread (the ring would fill)
        while not self._stop_sync.wait(FSYNC_EVERY_S):
            os.fsync(self.file.fileno())

    def add(self, block: np.ndarray) -> None:
        """Rows (n, 1 + width), time first."""
        times = np.rint(block[:, 0] * 1e9).astype(np.int64)
        parts = [(cid, c.encode(block[:, 1:])) for cid, c in self.channels]
        add = self.writer.add_message
        for i, ns in enumerate(times.tolist()):
            if self.chunk_start_ns is None:
                self.chunk_start_ns, self.chunk_opened_wall = ns, time.monotonic()
            elif ns - self.chunk_start_ns >= self.chunk_ns:
                self.end_chunk()
                self.chunk_start_ns, self.chunk_opened_wall = ns, time.monotonic()
            ns = max(ns, 0)
            for cid, messages in parts:
                add(cid, ns, messages[i], ns, self.ticks)
            self.ticks += 1
        if len(block):
            self.first_t = float(block[0, 0]) if self.first_t is None else self.first_t
            self.last_t = float(block[-1, 0])

    def end_chunk_if_old(self) -> None:
        if self.chunk_start_ns is not None and time.monotonic() - self.chunk_opened_wall >= self.chunk_seconds:
            self.end_chunk()

    def end_chunk(self) -> None:
        """Finish the open chunk and hand it to the OS (a kill -9 of us no longer loses it)."""
        self.writer.flush()
        self.chunk_start_ns = None

    def finish(self) -> None:
        self._stop_sync.set()
        self._syncer.join()
        self.writer.finish()  # last chunk, summary, footer
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()


class EventSink:
    def __init__(self, path: Path):
        self.db = files.open_events(path)
        self.count = 0

    def add(self, events) -> None:
        if not events:
            return
        rows = [(t, kind, json.dumps(payload, separators=(",", ":"), allow_nan=False)) for t, kind, payload in events]
        with self.db:
            self.db.execute("BEGIN")
            self.db.executemany("INSERT INTO events (t, kind, payload) VALUES (?, ?, ?)", rows)
        self.count += len(rows)

    def close(self) -> None:
        self.db.close()


def main(config: dict) -> None:
    """Entry point of the recorder process (`config` from `studio.recording.start_recording`)."""
    os.umask(0o077)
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


def _record(reader: RingReader, folder: Path, config: dict, stop: dict) -> str:
    specs = [SignalSpec.from_json(s) for s in config["signals"]]  # checked by the owner
    metadata = json.loads((folder / files.METADATA).read_text())
    sink = McapSink(folder / files.SIGNALS, specs, metadata, config["chunk_seconds"], config["compression"])
    events = EventSink(folder / files.EVENTS)
    parent = os.getppid()
    dropped_seen = 0
    reader.set_state(RecorderState.READY)
    while True:
        block = reader.take_rows()
        sink.add(block)
        batch = reader.take_events()
        if reader.dropped != dropped_seen:  # say when the ring overflowed, at the time it did
            dropped_seen = reader.dropped
            batch.append((sink.last_t if sink.last_t is not None else 0.0, "recording.dropped",
                          {"rows_dropped_total": dropped_seen}))
        events.add(batch)
        sink.end_chunk_if_old()
        status = stop["status"] or reader.close_request()
        if status is None and os.getppid() != parent:
            status = "interrupted"  # the owner was killed: keep what we have
        if status is not None and reader.pending_rows() == 0:
            break
        if not len(block):
            time.sleep(POLL_S)
    events.add(reader.take_events())
    sink.finish()
    events.close()
    summary = {
        "status": status, "closed_cleanly": True, "ended_at": datetime.now(timezone.utc).isoformat(),
        "ticks": sink.ticks, "dropped": reader.dropped, "events": events.count,
        "events_dropped": reader.events_dropped, "recorder_cpu_s": time.process_time(), "first_t": sink.first_t, "last_t": sink.last_t,
        "bytes": {name: (folder / name).stat().st_size for name in (files.SIGNALS, files.EVENTS, files.METADATA)},
    }
    files.write_private_json(folder / files.SUMMARY, summary)
    reader.set_state(RecorderState.FINISHED)
    return status


if __name__ == "__main__":
    import sys

    main(json.loads(sys.argv[1]))
