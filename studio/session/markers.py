"""Arm markers into a session: hand, elbow and shoulder (world frame, m) from one feed, recorded.

    session = studio.session.build(task, markers="udp://127.0.0.1:30001")   # or a CSV file,
                                                                             # "virtual", "none"

Feeds: `UdpMarkers` (the thesis's Appendix D stream, `studio.ar.markers`), `ReplayMarkers` (a
marker CSV at its own timing from the session's start) and `VirtualArmMarkers` (in `sim`, the
virtual patient's arm, `studio.session.arm`, sampled at the tracker's 20 Hz). A `MarkerChannel`
polls the feed off the 1 kHz hot path: a scheduler task at `POLL_HZ` (a non-blocking socket read,
a few microseconds) that queues what arrived and hands one sample per poll to the recording, so
every sample of a 20 Hz stream is kept at its own time. The recorder writes `MARKER_SIGNALS`:
`markers.position` (9: hand, elbow, shoulder x y z), `markers.visible` (3), `markers.time`
(the session time the sample was taken, NaN before the first) and `markers.rejected` (malformed
datagrams so far); `studio.recording.exports.to_markers.session_markers` reads the samples back at their own rate.
"""
from __future__ import annotations

import abc
from collections import deque
from pathlib import Path

import numpy as np

from .arm import MARKERS as MARKER_NAMES

TRACKER_RATE_HZ = 20.0  # the Appendix D stream's rate (studio.ar.markers.RATE_HZ)

POLL_HZ = 100.0  # 5x the stream: a sample waits at most 10 ms, and a burst drains within a few polls
MARKER_SIGNALS = (("markers.position", 3 * len(MARKER_NAMES), "m"), ("markers.visible", len(MARKER_NAMES), ""),
                  ("markers.time", 1, "s"), ("markers.rejected", 1, ""))
MARKER_WIDTH = sum(size for _, size, _ in MARKER_SIGNALS)


class MarkerFeed(abc.ABC):
    """Where samples come from. `poll(t)` returns the samples that arrived by session time t, each
    ((M, 3) world metres, (M,) visible); `rejected` counts malformed input."""

    names = MARKER_NAMES
    source = ""
    rejected = 0
    last_error = ""

    @abc.abstractmethod
    def poll(self, t: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """The samples that arrived by session time t."""

    def close(self) -> None:
        pass


class UdpMarkers(MarkerFeed):
    """The Appendix D stream on HOST:PORT (positions in the world frame: the tracker's
    registration is the sender's job); malformed datagrams are counted, never raised."""

    def __init__(self, host: str, port: int):
        from studio.ar.markers import MarkerReceiver

        self.receiver = MarkerReceiver(len(MARKER_NAMES), host, port)
        self.source = f"udp://{host}:{self.receiver.port}"

    @property
    def rejected(self) -> int:
        return self.receiver.rejected

    @property
    def last_error(self) -> str:
        return self.receiver.last_error

    def poll(self, t):
        got = self.receiver.poll(0.0)
        self.receiver.samples.clear()  # the channel keeps them; the receiver need not
        return [(s.positions_m, s.visible) for s in got]

    def close(self):
        self.receiver.close()


class ReplayMarkers(MarkerFeed):
    """A marker CSV (`studio.recording.exports.to_markers.write_marker_csv`), its first sample at session time 0."""

    def __init__(self, path):
        from studio.ar.markers import read_marker_csv

        times, self.positions, self.visible = read_marker_csv(path)
        if not len(times):
            raise ValueError(f"--markers: {path}: no samples")
        self.times = times - times[0]
        self.next = 0
        self.source = f"replay {path}"

    def poll(self, t):
        out = []
        while self.next < len(self.times) and self.times[self.next] <= t + 1e-9:
            out.append((self.positions[self.next], self.visible[self.next]))
            self.next += 1
        return out


class VirtualArmMarkers(MarkerFeed):
    """The virtual patient's arm (`studio.session.arm.ArmModel`) from the tool's position and the
    patient's force, sampled every 1/`rate_hz` of session time, always visible."""

    source = "virtual"

    def __init__(self, session, rate_hz: float = TRACKER_RATE_HZ):
        from .arm import ArmModel, session_geometry

        up, rest = session_geometry(session)
        seed = getattr(getattr(session.primary, "place", None), "seed", 0)
        self.arm = ArmModel(rest, up, np.random.default_rng(seed))
        self.session, self.period = session, 1.0 / rate_hz
        self.next_t = 0.0
        self._visible = np.ones(len(MARKER_NAMES), bool)

    def poll(self, t):
        if t + 1e-9 < self.next_t:
            return []
        self.next_t += self.period
        s = self.session
        base = self.arm.markers(s.sample.tool_position, s.sample.patient_force, self.period).reshape(-1, 3)
        return [(s.base_pos + base @ s.base_rot.T, self._visible)]


class MarkerChannel:
    """A feed on the session's scheduler; `row` is what the recorder copies into every tick."""

    def __init__(self, session, feed: MarkerFeed):
        self.feed = feed
        self.row = np.full(MARKER_WIDTH, np.nan)
        self.row[-1] = 0.0
        self.queue: deque = deque()
        self.samples = 0
        session.loop.scheduler.add("markers", POLL_HZ, self.poll, offset_ticks=3)  # off the goals' ticks

    def poll(self, t: float) -> None:
        self.queue.extend(self.feed.poll(t))
        if self.queue:
            positions, visible = self.queue.popleft()
            n = 3 * len(MARKER_NAMES)
            self.row[:n] = np.asarray(positions, float).reshape(-1)
            self.row[n:n + len(MARKER_NAMES)] = visible
            self.row[-2] = t
            self.samples += 1
        self.row[-1] = self.feed.rejected

    def describe(self) -> dict:
        """For the session's metadata: what the signals hold."""
        return {"names": list(MARKER_NAMES), "source": self.feed.source, "frame": "world", "unit": "m",
                "signals": [name for name, _, _ in MARKER_SIGNALS], "poll_hz": POLL_HZ,
                "time": "markers.time: the session time the sample was taken; the signals hold it until the next"}

    def summary(self) -> dict:
        return {"samples": self.samples, "rejected": int(self.feed.rejected), "last_error": self.feed.last_error}

    def close(self) -> None:
        self.feed.close()


def feed_from(text: str, session) -> MarkerFeed | None:
    """--markers: udp://HOST:PORT, a marker CSV file, "virtual" (sim with the virtual patient), or
    "none"."""
    if text in (None, "none"):
        return None
    if text == "virtual":
        if not session.humans or session.primary is None:
            raise ValueError("--markers: 'virtual' needs the sim robot with its virtual patient")
        return VirtualArmMarkers(session)
    if text.startswith("udp://"):
        host, _, port = text[len("udp://"):].rpartition(":")
        if not host or not port.isdigit() or not 0 <= int(port) < 65536:
            raise ValueError(f"--markers: give the stream as udp://HOST:PORT (port 0..65535), got {text!r}")
        try:
            return UdpMarkers(host, int(port))
        except OSError as exc:
            raise ValueError(f"--markers: cannot listen on {host}:{port} ({exc.strerror or exc})") from None
    if Path(text).is_file():
        return ReplayMarkers(text)
    raise ValueError(f"--markers: must be udp://HOST:PORT, a marker CSV file, 'virtual' or 'none', got {text!r}")


def attach(session, markers="auto") -> MarkerChannel | None:
    """Give `session` its marker feed ("auto": the virtual arm when the virtual patient acts, else
    none; or any `feed_from` text, or a `MarkerFeed`)."""
    if markers == "auto":
        markers = "virtual" if session.humans and session.primary is not None else "none"
    feed = markers if isinstance(markers, MarkerFeed) else feed_from(markers, session)
    if feed is None:
        return None
    session.markers = MarkerChannel(session, feed)
    return session.markers
