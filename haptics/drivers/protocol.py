"""The `udp` wire format (version 1) and the receive-side filter. See PROTOCOL.md next to this file.

Every packet: header (20 bytes) + payload + CRC32 (4 bytes), little-endian.
  header  = magic b"RSHP", version u8, type u8, payload length u16, sequence u32, timestamp f64 (s)
  crc32   = zlib.crc32 of header + payload
"""
from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from .base import MODE_SIZES, Command, RobotState

MAGIC = b"RSHP"
VERSION = 1
TYPE_STATE = 1
TYPE_COMMAND = 2

HEADER = struct.Struct("<4sBBHId")
CRC = struct.Struct("<I")
# q(7) dq(7) wrench_sensor(6) flange_pos(3) flange_quat(4) flange_twist(6), status, rejected count,
# ack (sequence number of the newest accepted command)
STATE = struct.Struct("<33dIII")
# mode code, 3 pad bytes, 7 values (joint: all 7; cartesian: first 6, the 7th is 0; hold: zeros)
COMMAND = struct.Struct("<B3x7d")
PAYLOAD = {TYPE_STATE: STATE, TYPE_COMMAND: COMMAND}
MODE_CODES = {"hold": 0, "joint_velocity": 1, "joint_position": 2, "cartesian_velocity": 3, "cartesian_position": 4}
MODES_BY_CODE = {v: k for k, v in MODE_CODES.items()}

STATUS_COMMAND_STALE = 1  # the controller is holding: no fresh command within its timeout

REJECTIONS = ("malformed", "bad_checksum", "bad_version", "duplicate", "out_of_order", "stale")


class ProtocolError(ValueError):
    """A packet that is not a valid version-1 packet; `kind` is one of REJECTIONS."""

    def __init__(self, kind: str, detail: str):
        super().__init__(f"packet: {kind}: {detail}")
        self.kind = kind


@dataclass(frozen=True)
class Packet:
    type: int
    sequence: int
    timestamp: float
    fields: tuple


def encode(kind: int, sequence: int, timestamp: float, fields) -> bytes:
    body = PAYLOAD[kind].pack(*fields)
    head = HEADER.pack(MAGIC, VERSION, kind, len(body), sequence & 0xFFFFFFFF, timestamp)
    return head + body + CRC.pack(zlib.crc32(head + body))


def decode(raw: bytes) -> Packet:
    """Parse and verify one datagram, or raise `ProtocolError`."""
    if len(raw) < HEADER.size + CRC.size:
        raise ProtocolError("malformed", f"{len(raw)} bytes is shorter than a header and checksum")
    magic, version, kind, length, sequence, timestamp = HEADER.unpack_from(raw)
    if magic != MAGIC:
        raise ProtocolError("malformed", "bad magic")
    if CRC.unpack_from(raw, len(raw) - CRC.size)[0] != zlib.crc32(raw[:-CRC.size]):
        raise ProtocolError("bad_checksum", "CRC32 mismatch")
    if version != VERSION:
        raise ProtocolError("bad_version", f"version {version}, this end speaks {VERSION}")
    if kind not in PAYLOAD:
        raise ProtocolError("malformed", f"unknown type {kind}")
    body = raw[HEADER.size:-CRC.size]
    if length != len(body) or length != PAYLOAD[kind].size:
        raise ProtocolError("malformed", f"payload of {len(body)} bytes (header says {length}) for type {kind}")
    if not math.isfinite(timestamp):
        raise ProtocolError("malformed", "timestamp is not finite")
    return Packet(kind, sequence, timestamp, PAYLOAD[kind].unpack(body))


def state_fields(state: RobotState, rejected: int = 0, ack: int = 0) -> tuple:
    return (*state.q, *state.dq, *state.wrench_sensor, *state.flange_pos, *state.flange_quat, *state.flange_twist,
            int(state.status), int(rejected), int(ack) & 0xFFFFFFFF)


def state_from(packet: Packet) -> RobotState:
    v = np.asarray(packet.fields[:33], dtype=float)
    return RobotState(time=packet.timestamp, q=v[0:7], dq=v[7:14], wrench_sensor=v[14:20], flange_pos=v[20:23],
                      flange_quat=v[23:27], flange_twist=v[27:33], stamp=packet.sequence, status=packet.fields[33])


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
    """Accepts a stream's packets once, in order and fresh; counts every rejection by kind.

    - duplicate: a sequence number already accepted (within the last `window`)
    - out_of_order: older than the newest accepted (serial-number arithmetic, RFC 1982, so the
      32-bit counter may wrap)
    - stale: older than `max_age_s` by the receiver's clock; the sender's clock offset is taken as
      the smallest (receive time - timestamp) seen, i.e. the fastest path observed
    """

    def __init__(self, max_age_s: float = 0.05, window: int = 64):
        self.max_age_s, self.window = float(max_age_s), int(window)
        self.counts = {kind: 0 for kind in REJECTIONS}
        self.accepted = 0
        self._newest: int | None = None
        self._recent: list[int] = []
        self._offset: float | None = None

    @property
    def rejected(self) -> int:
        return sum(self.counts.values())

    def admit(self, raw: bytes, now: float, expect_type: int, validate=None) -> Packet | None:
        """The packet if it is valid, new, in order and fresh; else None (and counted).
        `validate(packet)` may raise `ProtocolError` for a payload that parses but is unusable; such
        a packet is counted and does not advance the sequence."""
        try:
            packet = decode(raw)
            if packet.type != expect_type:
                raise ProtocolError("malformed", f"type {packet.type} where {expect_type} was expected")
            if validate is not None:
                validate(packet)
        except ProtocolError as err:
            self.counts[err.kind] += 1
            return None
        reason = self._order(packet.sequence) or self._age(packet.timestamp, now)
        if reason:
            self.counts[reason] += 1
            return None
        self._newest = packet.sequence
        self._recent = (self._recent + [packet.sequence])[-self.window:]
        self.accepted += 1
        return packet

    def _order(self, seq: int) -> str | None:
        if self._newest is None:
            return None
        ahead = (seq - self._newest) & 0xFFFFFFFF
        if ahead == 0 or seq in self._recent:
            return "duplicate"
        if ahead >= 0x80000000:
            return "out_of_order"
        return None

    def _age(self, timestamp: float, now: float) -> str | None:
        lag = now - timestamp
        self._offset = lag if self._offset is None else min(self._offset, lag)
        return "stale" if lag - self._offset > self.max_age_s else None
