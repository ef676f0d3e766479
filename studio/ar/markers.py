"""Arm markers in the thesis's stream format (Appendix D, the MicronTracker UDP server):
one datagram per sample, `num_markers × [x, y, z, visible]` float64 (little-endian), 20 Hz.
Positions on the wire are millimetres (the tracker's unit); inside the code metres. An invisible
marker keeps its last position with visible = 0, as the C++ server does.

`MarkerSender` (the server side: sends samples), `MarkerReceiver` (the client: parses, rejects and
counts malformed datagrams), replay from a CSV file (`time_s`, then NAME_x, NAME_y, NAME_z in metres,
NAME_visible: the columns `compare arm` reads). Sessions record the stream (`studio.session.markers`);
`session_markers` reads a session's samples back, `export_session_markers` writes them as that CSV.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass, field

import numpy as np

# the marker CSV (what `compare arm` and `markers replay` read) and a recorded session's markers
from studio.recording.exports.to_markers import (MARKER_NAMES, export_session_markers,  # noqa: F401
                                                 read_marker_csv, session_markers, write_marker_csv)

RATE_HZ = 20.0
FIELDS = 4
WIRE_SCALE = 1000.0  # m → mm


def encode(positions_m: np.ndarray, visible: np.ndarray) -> bytes:
    """(num_markers, 3) metres and (num_markers,) flags → one datagram."""
    p = np.asarray(positions_m, float).reshape(-1, 3)
    v = np.asarray(visible, bool).reshape(-1)
    if len(v) != len(p):
        raise ValueError(f"visible: {len(v)} flags for {len(p)} markers")
    return np.c_[p * WIRE_SCALE, v.astype(float)].astype("<f8").tobytes()


class MalformedPacket(ValueError):
    pass


def decode(packet: bytes, num_markers: int) -> tuple[np.ndarray, np.ndarray]:
    """One datagram → ((num_markers, 3) metres, (num_markers,) visible). Raises MalformedPacket."""
    expected = num_markers * FIELDS * 8
    if len(packet) != expected:
        raise MalformedPacket(f"packet: {len(packet)} bytes, a {num_markers}-marker sample is {expected}")
    a = np.frombuffer(packet, "<f8").reshape(num_markers, FIELDS)
    if not np.all(np.isfinite(a)):
        raise MalformedPacket("packet: non-finite numbers")
    if not np.all(np.isin(a[:, 3], (0.0, 1.0))):
        raise MalformedPacket("packet: visible flags must be 0 or 1")
    return a[:, :3] / WIRE_SCALE, a[:, 3] == 1.0


class MarkerSender:
    """Sends samples to (host, port) over UDP."""

    def __init__(self, host: str = "127.0.0.1", port: int = 30001):
        self.address = (host, port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, positions_m, visible) -> None:
        self.sock.sendto(encode(positions_m, visible), self.address)

    def close(self) -> None:
        self.sock.close()


@dataclass
class MarkerSample:
    t: float
    positions_m: np.ndarray
    visible: np.ndarray


@dataclass
class MarkerReceiver:
    """Receives samples on (host, port); `poll()` drains what arrived, malformed datagrams counted in
    `rejected` (never raised)."""

    num_markers: int = len(MARKER_NAMES)
    host: str = "127.0.0.1"
    port: int = 0
    rejected: int = 0
    last_error: str = ""
    samples: list = field(default_factory=list)

    def __post_init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((self.host, self.port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]

    def poll(self, timeout_s: float = 0.0) -> list[MarkerSample]:
        import select

        got = []
        deadline = time.monotonic() + timeout_s
        while True:
            wait = max(0.0, deadline - time.monotonic()) if not got else 0.0
            ready, _, _ = select.select([self.sock], [], [], wait)
            if not ready:
                break
            packet = self.sock.recv(65536)
            try:
                pos, vis = decode(packet, self.num_markers)
            except MalformedPacket as exc:
                self.rejected += 1
                self.last_error = str(exc)
                continue
            got.append(MarkerSample(time.monotonic(), pos, vis))
        self.samples += got
        return got

    def close(self) -> None:
        self.sock.close()


def replay(path, sender: MarkerSender, rate_hz: float = RATE_HZ, realtime: bool = True) -> int:
    """Send a recorded marker file at its own timing (or as fast as possible); returns the count."""
    times, pos, vis = read_marker_csv(path)
    start = time.monotonic()
    for t, p, v in zip(times - times[0], pos, vis):
        if realtime:
            time.sleep(max(0.0, start + t - time.monotonic()))
        sender.send(p, v)
    return len(times)
