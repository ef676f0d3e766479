"""The `udp` wire format (version 2: authenticated) and the receive-side filter. See PROTOCOL.md.

Every packet: header (28 bytes) + payload + HMAC-SHA256 tag (32 bytes), little-endian.
  header = magic b"RSHP", version u8, type u8, payload length u16, sequence u32, session u32,
           peer u32, timestamp f64 (s)
  tag    = HMAC-SHA256(key, header + payload), the key read from a file only its owner can read

Replays are refused three ways: a stream's sequence numbers only go forward; each side picks a
random `session` id when it starts and echoes the other side's in `peer`, so a packet recorded in
another session never matches; a stream that was replaced is never accepted again.
"""
from __future__ import annotations

import hashlib
import hmac
import math
import os
import secrets
import stat
import struct
from collections import deque
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .base import MODE_SIZES, Command, RobotState

MAGIC = b"RSHP"
VERSION = 2
TYPE_STATE = 1
TYPE_COMMAND = 2

HEADER = struct.Struct("<4sBBHIIId")
TAG_SIZE = 32  # HMAC-SHA256
MIN_KEY_BYTES = 32
# q(7) dq(7) wrench_sensor(6) flange_pos(3) flange_quat(4) flange_twist(6), status, rejected count,
# ack (sequence number of the newest accepted command)
STATE = struct.Struct("<33dIII")
# mode code, 3 pad bytes, 7 values (joint: all 7; cartesian: first 6, the 7th is 0; hold: zeros)
COMMAND = struct.Struct("<B3x7d")
PAYLOAD = {TYPE_STATE: STATE, TYPE_COMMAND: COMMAND}
MODE_CODES = {"hold": 0, "joint_velocity": 1, "joint_position": 2, "cartesian_velocity": 3, "cartesian_position": 4}
MODES_BY_CODE = {v: k for k, v in MODE_CODES.items()}

STATUS_COMMAND_STALE = 1  # the controller is holding: no fresh command within its timeout

# forged: the tag does not verify (a corrupted packet, or one made without the key)
# replayed: authentic, but echoing another session, or from a stream that was replaced
REJECTIONS = ("malformed", "forged", "bad_version", "replayed", "duplicate", "out_of_order", "stale")


class KeyFileError(ValueError):
    """A key file that is missing, unsafe (readable by others) or not a key."""


class LinkKey:
    """The shared secret of one robot link: `sign(data)` is its HMAC-SHA256 tag."""

    def __init__(self, secret: bytes):
        if len(secret) < MIN_KEY_BYTES:
            raise KeyFileError(f"key: must be at least {MIN_KEY_BYTES} bytes, got {len(secret)}")
        self._secret = bytes(secret)
        # keyed once: each tag copies this state (3.8 us here) instead of keying again (5.2 us)
        self._keyed = hmac.new(self._secret, digestmod=hashlib.sha256)

    @classmethod
    def from_file(cls, path) -> "LinkKey":
        """Read a key file: hexadecimal text (at least 64 digits). Refused, with the reason, unless
        it is a regular file owned by this user that nobody else can read or write (mode 0600 or 0400)."""
        path = Path(path)
        try:
            info = path.stat()
        except OSError as err:
            raise KeyFileError(f"key file {path}: cannot be read ({err.strerror})") from None
        if not stat.S_ISREG(info.st_mode):
            raise KeyFileError(f"key file {path}: is not a regular file")
        if info.st_uid != os.getuid():
            raise KeyFileError(f"key file {path}: belongs to uid {info.st_uid}, not to you (uid {os.getuid()})")
        if info.st_mode & 0o077:
            raise KeyFileError(f"key file {path}: group or others may access it (mode {stat.S_IMODE(info.st_mode):04o}); "
                               f"only you may: chmod 600 {path}")
        text = path.read_text(encoding="ascii", errors="replace").strip()
        try:
            secret = bytes.fromhex(text)
        except ValueError:
            raise KeyFileError(f"key file {path}: must hold the key as hexadecimal digits") from None
        if len(secret) < MIN_KEY_BYTES:
            raise KeyFileError(f"key file {path}: the key must be at least {MIN_KEY_BYTES} bytes "
                               f"({2 * MIN_KEY_BYTES} hex digits), it has {len(secret)}")
        return cls(secret)

    def sign(self, data: bytes) -> bytes:
        mac = self._keyed.copy()
        mac.update(data)
        return mac.digest()

    def verify(self, data: bytes, tag: bytes) -> bool:
        return hmac.compare_digest(self.sign(data), tag)

    def __repr__(self) -> str:  # never print the secret
        return "LinkKey(<secret>)"


def new_key_file(path) -> Path:
    """Write a new random key to `path` (which must not exist), readable by its owner only."""
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as out:
        out.write(secrets.token_hex(MIN_KEY_BYTES) + "\n")
    return path


def new_session_id() -> int:
    """A random non-zero 32-bit session id (0 means "not known yet" in `peer`)."""
    return secrets.randbits(32) | 1


class ProtocolError(ValueError):
    """A packet that is not a valid, authentic version-2 packet; `kind` is one of REJECTIONS."""

    def __init__(self, kind: str, detail: str):
        super().__init__(f"packet: {kind}: {detail}")
        self.kind = kind


class Packet(NamedTuple):  # (a named tuple: built for every datagram, 1 kHz each way)
    type: int
    sequence: int
    timestamp: float
    fields: tuple
    session: int = 0  # the sender's session id
    peer: int = 0  # the receiver's session id as the sender last saw it (0: not yet)


def encode(kind: int, sequence: int, timestamp: float, fields, key: LinkKey, session: int = 0, peer: int = 0) -> bytes:
    body = PAYLOAD[kind].pack(*fields)
    head = HEADER.pack(MAGIC, VERSION, kind, len(body), sequence & 0xFFFFFFFF, session & 0xFFFFFFFF,
                       peer & 0xFFFFFFFF, timestamp)
    return head + body + key.sign(head + body)


def decode(raw: bytes, key: LinkKey) -> Packet:
    """Parse and authenticate one datagram, or raise `ProtocolError`."""
    if len(raw) < HEADER.size + TAG_SIZE:
        raise ProtocolError("malformed", f"{len(raw)} bytes is shorter than a header and tag")
    magic, version, kind, length, sequence, session, peer, timestamp = HEADER.unpack_from(raw)
    if magic != MAGIC:
        raise ProtocolError("malformed", "bad magic")
    if not key.verify(raw[:-TAG_SIZE], raw[-TAG_SIZE:]):
        raise ProtocolError("forged", "HMAC-SHA256 tag does not verify")
    if version != VERSION:
        raise ProtocolError("bad_version", f"version {version}, this end speaks {VERSION}")
    if kind not in PAYLOAD:
        raise ProtocolError("malformed", f"unknown type {kind}")
    body = raw[HEADER.size:-TAG_SIZE]
    if length != len(body) or length != PAYLOAD[kind].size:
        raise ProtocolError("malformed", f"payload of {len(body)} bytes (header says {length}) for type {kind}")
    if not math.isfinite(timestamp):
        raise ProtocolError("malformed", "timestamp is not finite")
    return Packet(kind, sequence, timestamp, PAYLOAD[kind].unpack(body), session, peer)


def state_fields(state: RobotState, rejected: int = 0, ack: int = 0) -> tuple:
    return (*state.q, *state.dq, *state.wrench_sensor, *state.flange_pos, *state.flange_quat, *state.flange_twist,
            int(state.status), int(rejected), int(ack) & 0xFFFFFFFF)


def state_from(packet: Packet) -> RobotState:
    v = np.asarray(packet.fields[:33], dtype=float)
    return RobotState._trusted(packet.timestamp, v[0:7], v[7:14], v[14:20], v[20:23], v[23:27], v[27:33],
                               packet.sequence, packet.fields[33])


def command_fields(command: Command) -> tuple:
    values = np.zeros(7)
    values[:command.values.size] = command.values
    return (MODE_CODES[command.mode], *values)


def command_from(packet: Packet) -> Command:
    code, *values = packet.fields
    if code not in MODES_BY_CODE:
        raise ProtocolError("malformed", f"unknown command mode {code}")
    if not all(math.isfinite(v) for v in values):
        raise ProtocolError("malformed", "command values are not finite")
    mode = MODES_BY_CODE[code]
    return Command(mode, values[:MODE_SIZES[mode]])


class ReceiveFilter:
    """Accepts authentic packets of the current stream once, in order and fresh; counts every
    rejection by kind (REJECTIONS).

    `session` is this end's session id. A packet is bound to it when its `peer` echoes it; only
    bound packets make a stream. With `hello_ok` (the controller's side), an authentic packet with
    peer 0 (a sender that has not heard from us yet) is returned as a hello: it does not touch the
    stream and must not be obeyed. Any other unbound packet is `replayed`.

    - replayed: echoes another session, or belongs to a stream that was replaced (a new stream,
      e.g. after the other end restarted, replaces the current one only when it is bound and fresh)
    - duplicate: a sequence number already accepted (within the last `window`)
    - out_of_order: older than the newest accepted (serial-number arithmetic, RFC 1982, so the
      32-bit counter may wrap)
    - stale: older than `max_age_s` by the receiver's clock; the sender's clock offset is taken as
      the smallest (receive time - timestamp) seen, i.e. the fastest path observed (kept across
      streams: a restarted sender keeps its machine's clock)
    """

    def __init__(self, key: LinkKey, session: int, max_age_s: float = 0.05, window: int = 64, hello_ok: bool = False):
        self.key, self.session, self.hello_ok = key, int(session), bool(hello_ok)
        self.max_age_s, self.window = float(max_age_s), int(window)
        self.counts = {kind: 0 for kind in REJECTIONS}
        self.accepted = 0
        self.hellos = 0
        self.stream: int | None = None  # the session id of the stream being accepted
        self._retired: set[int] = set()
        self._newest: int | None = None
        self._recent: deque[int] = deque(maxlen=self.window)  # the stream's last accepted sequence numbers
        self._offset: float | None = None

    @property
    def rejected(self) -> int:
        return sum(self.counts.values())

    def admit(self, raw: bytes, now: float, expect_type: int, validate=None) -> Packet | None:
        """The packet if it is authentic, bound, new, in order and fresh (or, with `hello_ok`, a
        hello: `packet.peer == 0`); else None (and counted). `validate(packet)` may raise
        `ProtocolError` for a payload that parses but is unusable; such a packet is counted and does
        not advance the sequence."""
        try:
            packet = decode(raw, self.key)
            if packet.type != expect_type:
                raise ProtocolError("malformed", f"type {packet.type} where {expect_type} was expected")
            if validate is not None:
                validate(packet)
        except ProtocolError as err:
            self.counts[err.kind] += 1
            return None
        if packet.peer != self.session:
            if self.hello_ok and packet.peer == 0 and packet.session not in self._retired:
                self.hellos += 1
                return packet
            return self._reject("replayed")
        if packet.session in self._retired:
            return self._reject("replayed")
        new_stream = packet.session != self.stream
        reason = (None if new_stream else self._order(packet.sequence)) or self._age(packet.timestamp, now)
        if reason:
            return self._reject(reason)
        if new_stream:
            if self.stream is not None:
                self._retired.add(self.stream)
            self.stream = packet.session
            self._recent.clear()
        self._newest = packet.sequence
        self._recent.append(packet.sequence)
        self.accepted += 1
        return packet

    def _reject(self, kind: str) -> None:
        self.counts[kind] += 1
        return None

    def _order(self, seq: int) -> str | None:
        if self._newest is None:
            return None
        ahead = (seq - self._newest) & 0xFFFFFFFF
        if ahead == 0:
            return "duplicate"
        if ahead >= 0x80000000:  # behind the newest: one seen again, or one overtaken
            return "duplicate" if seq in self._recent else "out_of_order"
        return None

    def _age(self, timestamp: float, now: float) -> str | None:
        lag = now - timestamp
        self._offset = lag if self._offset is None else min(self._offset, lag)
        return "stale" if lag - self._offset > self.max_age_s else None
