"""The `udp` driver in lockstep with a simulated controller (`python -m haptics.drivers.loopback
--lockstep`): the link runs on the session's simulated clock, not the wall clock.

Each command the host sends makes the controller step its physics by one control period and answer
with one state (whose `ack` is that command's sequence number); `advance_to(t)` waits for that
answer before the tick goes on. Timestamps on both ends are simulated time, so freshness (the
receive filter's `stale` rule) is judged on it, and a host or controller starved of CPU stays in
step instead of seeing stale or repeated samples. Everything else is the udp driver's: the same
packets, HMAC key, sequence numbers and replay refusal. The link is lost (`DriverLost`, the loop's
safe stop) when no answer comes within `lost_after_s` of wall time, or the socket fails.

For tests and simulators; a real controller keeps its own time (`UdpDriver`).
"""
from __future__ import annotations

import select
import time
from pathlib import Path

from .base import Command, DriverLost, RobotState
from .protocol import LinkKey
from .udp import UdpDriver


class LockstepUdpDriver(UdpDriver):
    def __init__(self, controller: tuple[str, int], key: LinkKey | str | Path, bind: tuple[str, int] = ("127.0.0.1", 0),
                 lost_after_s: float = 2.0):
        self._sim_time = self._epoch = 0.0
        super().__init__(controller, key, bind, clock=lambda: self._sim_time, lost_after_s=lost_after_s)
        self._awaiting: int | None = None  # sequence number of the command whose answer is due

    def wait_for_state(self, timeout_s: float = 5.0) -> RobotState:
        state = super().wait_for_state(timeout_s)
        self._awaiting = None  # the hellos are answered, never stepped
        return state

    def send(self, command: Command) -> None:
        super().send(command)
        self._awaiting = self._sequence

    def resume(self) -> None:
        """Nothing to ask afresh: on simulated time a silence of the host's is none of the link's
        (and a hold sent now would step the controller's physics out of step)."""

    def restart_clock(self) -> None:
        """Times given from now on count from the simulated time reached (a session after the
        approach that brought its arm to the start, each on a clock from 0): the controller's
        clock runs on, so freshness is judged on one timeline."""
        self._epoch = self._sim_time

    def advance_to(self, t: float) -> None:
        """Take the simulated clock to `t` (from the epoch), then wait for the controller's answer
        to the last command."""
        self._sim_time = self._epoch + float(t)
        deadline = time.monotonic() + self.lost_after_s
        self.poll()
        while self._awaiting is not None and self.controller_ack < self._awaiting:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise DriverLost(f"udp: no answer from {self.controller} to command {self._awaiting} "
                                 f"within {self.lost_after_s:g} s (lockstep)")
            select.select([self.sock], [], [], remaining)
            self.poll()
