"""The shared-memory rings between the 1 kHz loop and the recorder process.

One `multiprocessing.shared_memory` segment holds, after a header of counters:
- the signal ring: `capacity` rows of `1 + width` float64 (time, then the row), and
- two event rings of fixed-size byte slots: one for the loop (`RingWriter.event`) and one for the
  process that owns the recording (`Recording.event`), so each ring keeps exactly one producer.

Every ring is single-producer/single-consumer and lock-free: the producer alone writes `head` (rows
written so far), the consumer alone writes `tail`. The producer fills a slot, then publishes it by
storing the new `head`; the consumer copies slots below `head` and stores `tail` only once they are
safe (`commit_rows`: in a chunk written to the file; `commit_events`: in a committed transaction).
So a recorder killed at any moment leaves every row it had not yet written in the ring, and the
one started after it (`studio.recording.record.Recording.supervise`) begins again at `tail`.
Aligned 8-byte stores are atomic and stay in program order on x86-64 (TSO), which is what this
relies on. A full ring never blocks the producer: the row is dropped and counted.

Event slot: float64 time, uint32 length, then UTF-8 JSON `{"kind": ..., "payload": {...}}`.
"""

from __future__ import annotations

import contextlib
import json
import math
import mmap
import struct
import sys
from dataclasses import dataclass
from multiprocessing import resource_tracker, shared_memory

import numpy as np

LINE = 64  # one counter per cache line, so producer and consumer do not share a line
HEADER_LINES = 16
HEADER_BYTES = LINE * HEADER_LINES

# header lines (uint64 unless said)
SIG_HEAD, SIG_TAIL, SIG_DROPPED = 0, 1, 2
LOOP_EV_HEAD, LOOP_EV_TAIL, LOOP_EV_DROPPED = 3, 4, 5
OWNER_EV_HEAD, OWNER_EV_TAIL, OWNER_EV_DROPPED = 6, 7, 8
CLOSE_REQUEST = 9      # 0 = keep recording, else 1 + index of the status in STATUSES
RECORDER_STATE = 10    # see RecorderState

STATUSES = ("completed", "interrupted", "faulted")
EVENT_PREFIX = struct.Struct("<dI")
# one encoder for every event: json.dumps with non-default options builds a new one per call
_EVENT_JSON = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


class RecorderState:
    STARTING, READY, FINISHED, FAILED = 0, 1, 2, 3


@dataclass(frozen=True)
class RingLayout:
    """Where everything lies in the segment `name`; small and picklable."""

    name: str
    width: int                 # float64 values per row (without the time)
    capacity: int              # rows in the signal ring
    event_slots: int = 256     # slots in each event ring
    event_slot_bytes: int = 2048

    @property
    def row_floats(self) -> int:
        return 1 + self.width

    @property
    def signal_offset(self) -> int:
        return HEADER_BYTES

    @property
    def loop_events_offset(self) -> int:
        return self.signal_offset + 8 * self.capacity * self.row_floats

    @property
    def owner_events_offset(self) -> int:
        return self.loop_events_offset + self.event_slots * self.event_slot_bytes

    @property
    def size(self) -> int:
        return self.owner_events_offset + self.event_slots * self.event_slot_bytes

    @property
    def max_event_bytes(self) -> int:
        return self.event_slot_bytes - EVENT_PREFIX.size


def create_segment(width: int, capacity: int, **events) -> tuple[shared_memory.SharedMemory, RingLayout]:
    """A new zeroed segment (mode 0600) and its layout; the caller owns it and unlinks it."""
    if width < 1 or capacity < 2:
        raise ValueError(f"ring: needs width >= 1 and capacity >= 2, got width {width}, capacity {capacity}")
    probe = RingLayout("", width, capacity, **events)
    shm = shared_memory.SharedMemory(create=True, size=probe.size)
    shm.buf[:HEADER_BYTES] = bytes(HEADER_BYTES)
    return shm, RingLayout(shm.name, width, capacity, **events)


def attach_segment(name: str) -> shared_memory.SharedMemory:
    """Attach to a segment created elsewhere without claiming it.

    Before Python 3.13 every attachment registers with the resource tracker, which then unlinks the
    segment when the attaching process ends (bpo-39959); only the creator may own it."""
    if sys.version_info >= (3, 13):
        return shared_memory.SharedMemory(name, track=False)
    with _untracked():
        return shared_memory.SharedMemory(name)


@contextlib.contextmanager
def _untracked():
    register = resource_tracker.register
    resource_tracker.register = lambda *args, **kwargs: None
    try:
        yield
    finally:
        resource_tracker.register = register


class _Views:
    """numpy views on a segment: counters, the rows, the event slots."""

    def __init__(self, shm: shared_memory.SharedMemory, layout: RingLayout):
        self.shm, self.layout = shm, layout
        buf = shm.buf
        self.counters = np.ndarray((HEADER_LINES,), np.uint64, buf, 0, (LINE,))
        self.rows = np.ndarray((layout.capacity, layout.row_floats), np.float64, buf, layout.signal_offset)
        self.loop_events = buf[layout.loop_events_offset:layout.owner_events_offset]
        self.owner_events = buf[layout.owner_events_offset:layout.size]
        # Map every page of the rows and the event slots now (one read per page), not as page faults
        # inside the loop's ticks (~20 us each on this class of VM). A read maps a shared page
        # writable too; this costs ~1 ms once.
        per_page = max(1, mmap.PAGESIZE // (8 * layout.row_floats))
        float(self.rows[::per_page, 0].sum())
        events = np.ndarray((layout.size - layout.loop_events_offset,), np.uint8, buf, layout.loop_events_offset)
        int(events[::mmap.PAGESIZE].sum())

    def release(self) -> None:
        # numpy views and memoryview slices pin the mmap; drop them before closing it
        self.counters = self.rows = None
        self.loop_events.release()
        self.owner_events.release()
        self.shm.close()


class EventWriter:
    """Producer side of one event ring (head/tail/dropped at the given header lines)."""

    def __init__(self, views: _Views, slots: memoryview, head: int):
        self._views, self._slots, self._line = views, slots, head
        self._n = views.layout.event_slots
        self._slot_bytes = views.layout.event_slot_bytes
        self._limit = views.layout.max_event_bytes
        self._head = int(views.counters[head])
        self._tail = int(views.counters[head + 1])  # the consumer's, as last read

    def put(self, t: float, kind: str, payload: dict | None = None) -> bool:
        """Queue one event; False (and counted) if the ring is full. Never blocks.

        Raises ValueError for an event that is not JSON or does not fit a slot (a programming
        error, caught by the tests rather than lost at run time)."""
        data = encode_event(kind, payload, self._limit)
        counters = self._views.counters
        if self._head - self._tail >= self._n:  # looks full: see how far the consumer has got
            self._tail = int(counters[self._line + 1])
            if self._head - self._tail >= self._n:
                counters[self._line + 2] += 1
                return False
        offset = (self._head % self._n) * self._slot_bytes
        EVENT_PREFIX.pack_into(self._slots, offset, float(t), len(data))
        start = offset + EVENT_PREFIX.size
        self._slots[start:start + len(data)] = data
        self._head += 1
        counters[self._line] = self._head
        return True


def encode_event(kind: str, payload: dict | None, limit: int) -> bytes:
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"event kind: must be a non-empty string, got {kind!r}")
    if payload is not None and not isinstance(payload, dict):
        raise ValueError(f"event {kind!r}: payload must be a dict, got {type(payload).__name__}")
    try:
        data = _EVENT_JSON.encode({"kind": kind, "payload": payload or {}}).encode()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"event {kind!r}: payload must be JSON with finite numbers ({exc})") from None
    if len(data) > limit:
        raise ValueError(f"event {kind!r}: encodes to {len(data)} bytes, the ring's slots hold {limit}")
    return data


def claim_slot(ring, counters):
    """`RingWriter.claim` on the writer's own state `ring` (int64: rows written, the consumer's tail
    as last read, capacity) and the segment's `counters`: the slot's index, or -1 (counted as
    dropped) when the ring is full. Plain array code, the one definition: `RingWriter` runs it on
    memoryviews of those arrays, the session recorder's row kernel
    (`studio.session._kernels.record_row`) compiled on the arrays."""
    head = ring[0]
    if head - ring[1] >= ring[2]:  # looks full: see how far the recorder has got
        ring[1] = counters[SIG_TAIL]
        if head - ring[1] >= ring[2]:
            counters[SIG_DROPPED] = counters[SIG_DROPPED] + np.uint64(1)
            return -1
    return head % ring[2]


def publish_slot(ring, counters) -> None:
    """`RingWriter.publish`: one store of the new head hands the claimed slot to the recorder."""
    head = ring[0] + 1
    ring[0] = head
    counters[SIG_HEAD] = head


class RingWriter:
    """The loop's end of a recording: `write(t, row)` each tick, `event(t, kind, payload)`.

    Picklable: it pickles as its `RingLayout` and attaches to the segment by name when unpickled,
    so it can be handed to a `multiprocessing` child. Only one process may write through it.
    `columns` maps each signal name to its slice of the row."""

    def __init__(self, layout: RingLayout, columns: dict[str, slice] | None = None):
        self.layout = layout
        self.columns = dict(columns or {})
        self._views = _Views(attach_segment(layout.name), layout)
        self._rows = self.rows = self._views.rows  # (capacity, 1 + width): time, then the row
        self._counters = self.counters = self._views.counters  # the segment's header counters
        # the producer's own state: rows written (head), the consumer's tail as last read, capacity
        self.slot_state = np.array([int(self._counters[SIG_HEAD]), int(self._counters[SIG_TAIL]), layout.capacity],
                                   dtype=np.int64)
        # the same memory as memoryviews, for claim and publish run as Python: their items are Python
        # ints (numpy's scalars would make a Python claim and publish twice as slow)
        self._slot_view, self._counters_view = memoryview(self.slot_state), memoryview(self._counters)
        self._events = EventWriter(self._views, self._views.loop_events, LOOP_EV_HEAD)
        self._deferred: list = []  # events of `defer`, not yet written

    def __getstate__(self):
        return {"layout": self.layout, "columns": self.columns}

    def __setstate__(self, state):
        self.__init__(state["layout"], state["columns"])

    @property
    def width(self) -> int:
        return self.layout.width

    def write(self, t: float, row) -> bool:
        """Record one tick: time t (s) and `row` (width,) float64 in the signals' order.

        Returns False, and counts the row as dropped, if the recorder is behind and the ring full."""
        state, counters = self._slot_view, self._counters_view
        i = claim_slot(state, counters)  # `claim`
        if i < 0:
            return False
        slot = self._rows[i]
        slot[0] = t
        slot[1:] = row
        publish_slot(state, counters)  # `publish`
        return True

    def claim(self) -> int:
        """For a producer that fills the next row in place: the index in `rows` of its slot (time,
        then the row), to fill and then `publish`; -1, and the row counted as dropped, if the
        recorder is behind and the ring full (as `write`)."""
        return int(claim_slot(self._slot_view, self._counters_view))

    def publish(self) -> None:
        """Hand the slot `claim` gave, now filled, to the recorder (one store of the new head)."""
        publish_slot(self._slot_view, self._counters_view)

    def event(self, t: float, kind: str, payload: dict | None = None) -> bool:
        """Record an event (mode change, goal progress, fault, command) at time t; never blocks.
        Events deferred before it are written first (they keep their order)."""
        if self._deferred:
            self.flush()
        return self._events.put(t, kind, payload)

    def defer(self, t: float, kind: str, payload: dict | None = None) -> None:
        """`event`, encoded and written at the next `flush` or before the next `event` (for a tick
        with more to do than a later one): the same events, in the same order, at the same times."""
        self._deferred.append((t, kind, payload))

    def flush(self) -> None:
        """Write the deferred events (as `event` would have)."""
        deferred, self._deferred = self._deferred, []
        for t, kind, payload in deferred:
            self._events.put(t, kind, payload)

    @property
    def dropped(self) -> int:
        return int(self._counters[SIG_DROPPED])

    @property
    def written(self) -> int:
        return int(self.slot_state[0])

    def close(self) -> None:
        """Detach from the segment (the recording goes on; the owner ends it)."""
        if getattr(self, "_views", None) is not None:
            if self._deferred:
                self.flush()
            self._slot_view.release()
            self._counters_view.release()  # (a view pins the segment's mmap)
            self._rows = self.rows = self._counters = self.counters = None
            self._events = None
            self._views.release()
            self._views = None


    __del__ = close


class RingReader:
    """The recorder's end: take new rows and events."""

    def __init__(self, layout: RingLayout):
        self.layout = layout
        self._views = _Views(attach_segment(layout.name), layout)
        self.counters = self._views.counters
        self._tail = int(self.counters[SIG_TAIL])
        self._event_tails = {LOOP_EV_HEAD: int(self.counters[LOOP_EV_TAIL]),
                             OWNER_EV_HEAD: int(self.counters[OWNER_EV_TAIL])}

    @property
    def taken(self) -> int:
        """Rows taken so far, counted from the session's first row (the ring index of the next)."""
        return self._tail

    def take_rows(self, limit: int | None = None) -> np.ndarray:
        """Copy of the rows written since the last call, (n, 1 + width), time first. Their slots stay
        the producer's until `commit_rows`."""
        head = int(self.counters[SIG_HEAD])
        n = head - self._tail
        if limit is not None:
            n = min(n, limit)
        if n <= 0:
            return self._views.rows[:0].copy()
        cap = self.layout.capacity
        i0 = self._tail % cap
        if i0 + n <= cap:
            block = self._views.rows[i0:i0 + n].copy()
        else:
            block = np.concatenate([self._views.rows[i0:], self._views.rows[:i0 + n - cap]])
        self._tail += n
        return block

    def commit_rows(self, upto: int) -> None:
        """Give the slots of rows before ring index `upto` back to the producer (they are on disk)."""
        self.counters[SIG_TAIL] = min(int(upto), self._tail)

    def pending_rows(self) -> int:
        return int(self.counters[SIG_HEAD]) - self._tail

    def take_events(self) -> list[tuple[float, str, dict]]:
        """Events of both rings since the last call, in time order; their slots stay taken until
        `commit_events`."""
        events = []
        for line, slots in ((LOOP_EV_HEAD, self._views.loop_events), (OWNER_EV_HEAD, self._views.owner_events)):
            head, tail = int(self.counters[line]), self._event_tails[line]
            n, size = self.layout.event_slots, self.layout.event_slot_bytes
            for i in range(tail, head):
                offset = (i % n) * size
                t, length = EVENT_PREFIX.unpack_from(slots, offset)
                start = offset + EVENT_PREFIX.size
                record = json.loads(bytes(slots[start:start + length]))
                events.append((t, record["kind"], record["payload"]))
            self._event_tails[line] = head
        events.sort(key=lambda e: e[0] if math.isfinite(e[0]) else math.inf)
        return events

    @property
    def event_positions(self) -> dict[str, int]:
        """Events taken so far from each ring (kept with them in the events database)."""
        return {"loop": self._event_tails[LOOP_EV_HEAD], "owner": self._event_tails[OWNER_EV_HEAD]}

    def skip_events(self, positions: dict[str, int]) -> None:
        """Start after events already stored (by a recorder killed before it could commit them)."""
        for name, line in (("loop", LOOP_EV_HEAD), ("owner", OWNER_EV_HEAD)):
            at = int(positions.get(name, 0))
            if at > self._event_tails[line]:
                self._event_tails[line] = min(at, int(self.counters[line]))
        self.commit_events()

    def commit_events(self) -> None:
        """Give the taken events' slots back to their producers (they are in the database)."""
        for line, tail in self._event_tails.items():
            self.counters[line + 1] = tail

    @property
    def dropped(self) -> int:
        return int(self.counters[SIG_DROPPED])

    @property
    def events_dropped(self) -> int:
        return int(self.counters[LOOP_EV_DROPPED]) + int(self.counters[OWNER_EV_DROPPED])

    def close_request(self) -> str | None:
        code = int(self.counters[CLOSE_REQUEST])
        return STATUSES[code - 1] if 0 < code <= len(STATUSES) else None

    def set_state(self, state: int) -> None:
        self.counters[RECORDER_STATE] = state

    def close(self) -> None:
        self.counters = None
        self._views.release()


def owner_event_writer(views: _Views) -> EventWriter:
    return EventWriter(views, views.owner_events, OWNER_EV_HEAD)
