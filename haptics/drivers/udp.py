"""The `udp` driver: talks to a robot controller over UDP with the packet format of PROTOCOL.md.

Every packet is authenticated with HMAC-SHA256 under the link's key (`key`: a `LinkKey`, or the
path of a key file only its owner can read). State packets from the controller are filtered
(malformed, forged, other versions, replayed, duplicated, out-of-order and stale packets are
rejected and counted in `counts`); `read()` returns the newest
accepted state, whose `stamp` is its sequence number, so a silent or garbled link shows up to the
safety monitor's watchdog as a repeated stamp. `send()` sends one command packet. A link that
fails (a socket error) or brings no valid state for `lost_after_s` raises `DriverLost`: the loop
then makes a safe stop. A host that has not listened for that long (a session being built, a
pause) has not lost the link: `resume()` (called by `advance_to` after such a silence, or by the
host before it starts pacing ticks) drops the backlog, stale and on a long silence overflowing the
socket's buffer (the kernel then drops the fresh states), and waits for a fresh state.
"""
from __future__ import annotations

import math
import socket
import time
from pathlib import Path
from typing import Callable

from .base import Command, DriverLost, RobotState
from .protocol import (TYPE_COMMAND, TYPE_STATE, LinkKey, ReceiveFilter, command_fields, encode, new_session_id,
                       state_from)


class UdpDriver:
    # a real controller samples on its own clock: after a stall of ours, the ticks owed are let go
    # (`studio.session.realtime.realtime_clock(skip_missed=True)`), not run back to back on one state
    samples_on_its_own_clock = True

    def __init__(self, controller: tuple[str, int], key: LinkKey | str | Path, bind: tuple[str, int] = ("127.0.0.1", 0),
                 max_age_s: float = 0.05, clock: Callable[[], float] = time.monotonic, lost_after_s: float = 0.25):
        self.controller = (controller[0], int(controller[1]))
        self.key = key if isinstance(key, LinkKey) else LinkKey.from_file(key)
        self.session = new_session_id()
        self.clock = clock
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind)
        self.sock.setblocking(False)
        self.filter = ReceiveFilter(self.key, self.session, max_age_s)
        self._state: RobotState | None = None
        self._sequence = 0
        self.controller_rejected = 0  # bad command packets the controller has counted
        self.controller_ack = 0  # sequence number of the newest command the controller accepted
        self.rejected_commands = 0  # non-finite commands replaced by hold before sending
        self._t0 = clock()
        self.lost_after_s = float(lost_after_s)
        self._last_accepted = None  # receiver clock when the newest state was accepted
        self._last_polled = clock()  # receiver clock when the socket was last read
        self.backlog_dropped = 0  # datagrams left unread over a silence of ours, dropped unchecked

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    @property
    def counts(self) -> dict:
        return self.filter.counts

    @property
    def time(self) -> float:
        return self.clock() - self._t0

    def poll(self) -> int:
        """Take in every datagram waiting on the socket; return how many were accepted."""
        accepted = 0
        self._last_polled = self.clock()
        while (raw := self._recv()) is not None:
            now = self.clock()
            packet = self.filter.admit(raw, now, TYPE_STATE)
            if packet is not None:
                self._state, self._last_accepted = state_from(packet), now
                self.controller_rejected, self.controller_ack = packet.fields[34], packet.fields[35]
                accepted += 1
        return accepted

    def _recv(self) -> bytes | None:
        """One datagram waiting on the socket, or None; a socket error is a lost link."""
        try:
            return self.sock.recv(2048)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as err:  # e.g. the controller's port closed (ICMP port unreachable)
            raise DriverLost(f"udp: link to {self.controller} failed: {err}") from err

    def _ask_for_state(self, timeout_s: float) -> bool:
        """Send holds (hellos until the controller knows us) until a valid state is accepted;
        False if none is within `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        while not self.poll():
            if time.monotonic() > deadline:
                return False
            self.send(Command.hold())
            time.sleep(0.001)
        return True

    def advance_to(self, t: float) -> None:
        """Real hardware keeps its own time: take in what has arrived. Raises `DriverLost` when no
        valid state has come for `lost_after_s` since the last one (after a silence of ours that
        long, since a fresh one was asked for: `resume`)."""
        if self.clock() - self._last_polled > self.lost_after_s:
            self.resume()
        self.poll()
        if self._last_accepted is not None and self.clock() - self._last_accepted > self.lost_after_s:
            raise DriverLost(f"udp: no valid state from {self.controller} for "
                             f"{self.clock() - self._last_accepted:.3f} s (limit {self.lost_after_s:g} s)")

    def wait_for_state(self, timeout_s: float = 5.0) -> RobotState:
        """Block until a first valid state arrives (sending hold commands so the controller knows us)."""
        if self._state is None and not self._ask_for_state(timeout_s):
            raise TimeoutError(f"udp: no valid state from {self.controller} within {timeout_s:g} s")
        return self._state

    def resume(self) -> None:
        """After a silence of ours: drop what queued meanwhile unchecked (stale but for its last
        50 ms, or all of it where the buffer filled), then ask for a fresh state within
        `lost_after_s`, or `DriverLost`."""
        silence = self.clock() - self._last_polled
        while self._recv() is not None:
            self.backlog_dropped += 1
        if not self._ask_for_state(self.lost_after_s):
            raise DriverLost(f"udp: no valid state from {self.controller} within {self.lost_after_s:g} s "
                             f"of resuming after {silence:.3f} s without listening")

    def read(self) -> RobotState:
        if self._state is None:
            raise RuntimeError("udp: no state received yet (call wait_for_state first)")
        return self._state

    def send(self, command: Command) -> None:
        """Send one command packet. A command with NaN/inf values is never put on the wire: a hold
        goes out instead, and `rejected_commands` counts it."""
        if not all(map(math.isfinite, command.values.tolist())):
            self.rejected_commands += 1
            command = Command.hold()
        self._sequence = (self._sequence + 1) & 0xFFFFFFFF
        try:
            packet = encode(TYPE_COMMAND, self._sequence, self.clock(), command_fields(command), self.key, self.session,
                            self.filter.stream or 0)
            self.sock.sendto(packet, self.controller)
        except OSError as err:
            raise DriverLost(f"udp: cannot send to {self.controller}: {err}") from err

    def close(self) -> None:
        self.sock.close()
