"""A loopback robot controller: the simulated arm (MuJoCo, `SimDriver`) behind a UDP socket.

    python -m haptics.drivers.loopback --key FILE --port N [--rate 1000] [--command-timeout 0.02]
                                       [--lockstep] [--hand-reach DX,DY,DZ [--hand-seconds 2]]
                                       [--tool-mass KG [--tool-com X,Y,Z]] [--missed-log FILE]

Binds 127.0.0.1:N (N = 0 picks a free port) and prints `loopback: listening on 127.0.0.1:PORT`.
Runs in real time at `--rate`: takes in command packets authenticated with the key in FILE
(rejecting and counting malformed, forged, replayed, stale, duplicated and out-of-order ones),
holds the arm when no fresh command arrived within `--command-timeout` s (status bit
STATUS_COMMAND_STALE), steps the arm, and sends a state packet to whoever sent the newest accepted
command. A hello (an authentic command that does not yet echo this controller's session) is
answered with states but never obeyed. SIGTERM/SIGINT stop it cleanly; a bad key file exits 2.

`--lockstep` (for tests and simulation, with `haptics.drivers.lockstep.LockstepUdpDriver`): no wall
clock; each obeyed command steps the arm by one period (1/`--rate`) and is answered by one state;
timestamps and freshness are on that simulated clock, so CPU starvation on either side slows the
session down instead of making its samples stale.

`--hand-reach DX,DY,DZ`: a person's hand holds the flange (`Hand`) and reaches from where it
starts by (DX, DY, DZ) m, base axes, over `--hand-seconds` along a minimum-jerk path; its force is
what the wrist F/T sensor measures. `--tool-mass KG` mounts a tool of that mass on the flange, its
centre of mass at `--tool-com` (m, flange frame): the sensor weighs it as it turns.

`--missed-log FILE`: on the wall clock, every cycle this controller misses (its state went out
more than one period late, as it does on a machine that is not its own hardware) is appended to
FILE as a line `SENT_S LATE_S` (`time.monotonic()`, which every process here shares;
`missed_cycles` reads it).
A session's watchdog sees such a silence as a stale sensor, and rightly: this tells whose it was.
"""
from __future__ import annotations

import argparse
import math
import select
import signal
import socket
import sys
import time
from pathlib import Path
from typing import TextIO

import numpy as np

from ..loop import wait_until
from .base import Command
from .protocol import (STATUS_COMMAND_STALE, TYPE_COMMAND, TYPE_STATE, KeyFileError, LinkKey, ReceiveFilter, command_from,
                       encode, new_session_id, state_fields)

HOME = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
MAX_TOOL_MASS_KG = 5.0  # an SIA5's payload


class Hand:
    """A person's hand on the flange: a spring-damper (`stiffness_n_per_m`, `damping_n_s_per_m`)
    pulling towards a minimum-jerk reach from `start` to `start + offset` (m, base axes) over
    `seconds`, its force capped at `max_force_n`. `force(t, position, velocity)` -> (3,) N."""

    def __init__(self, start, offset, seconds: float = 2.0, stiffness_n_per_m: float = 500.0,
                 damping_n_s_per_m: float = 20.0, max_force_n: float = 40.0):
        self.start, self.offset = np.asarray(start, float), np.asarray(offset, float)
        self.seconds, self.k, self.d, self.max_force_n = float(seconds), stiffness_n_per_m, damping_n_s_per_m, max_force_n

    def force(self, t: float, position, velocity) -> np.ndarray:
        s = min(1.0, max(0.0, t / self.seconds))
        ref = self.start + self.offset * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
        ref_v = self.offset * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / self.seconds if s < 1 else 0.0 * self.offset
        f = self.k * (ref - np.asarray(position)) + self.d * (ref_v - np.asarray(velocity)[:3])
        norm = float(np.linalg.norm(f))
        return f * (self.max_force_n / norm) if norm > self.max_force_n else f


def arm_alone(tool_mass_kg: float = 0.0, tool_com_m=(0.0, 0.0, 0.0)):
    """The arm on the floor, nothing else (what a controller knows of itself), with a tool of
    `tool_mass_kg` mounted on its flange, its centre of mass at `tool_com_m` (flange frame, m): the
    wrist sensor weighs it as a real arm's weighs its tool."""
    import mujoco

    from ..robot import add_arm
    from ..robot.mujoco_model import add_handle

    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    flange = add_arm(spec, spec.worldbody)
    if tool_mass_kg > 0:
        add_handle(flange, tool_com_m, tool_mass_kg, name="tool")
    return spec.compile()


class LoopbackController:
    def __init__(self, key: LinkKey, port: int = 0, rate_hz: float = 1000.0, command_timeout_s: float = 0.02,
                 hand_reach=None, hand_seconds: float = 2.0, tool_mass_kg: float = 0.0, tool_com_m=(0.0, 0.0, 0.0)):
        from .sim import SimDriver

        # the arm's base is the world's origin: base axes = world axes
        self.sim = SimDriver(arm_alone(tool_mass_kg, tool_com_m))
        self.sim.set_joint_positions(HOME)
        self.hand = None if hand_reach is None else Hand(self.sim.read().flange_pos, hand_reach, hand_seconds)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.rate_hz, self.command_timeout_s = float(rate_hz), float(command_timeout_s)
        self.key, self.session = key, new_session_id()
        self.filter = ReceiveFilter(key, self.session, max_age_s=0.05, hello_ok=True)
        self.client = None  # (address, session) states go to: the obeyed client, or a hello while none is
        self.last_command_time = -np.inf
        self.sequence = 0
        self.ack = 0
        self.running = True

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def take_commands(self, now: float) -> None:
        while True:
            try:
                raw, sender = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                return
            self.take(raw, sender, now)

    def take(self, raw: bytes, sender, now: float) -> bool:
        """Admit one datagram; True if it was a command now obeyed."""
        packet = self.filter.admit(raw, now, TYPE_COMMAND, validate=command_from)
        if packet is None:
            return False
        if packet.peer == 0:  # a hello: answer it unless a client is being obeyed, never obey it
            if now - self.last_command_time > self.command_timeout_s:
                self.client = (sender, packet.session)
            return False
        self.sim.send(command_from(packet))
        self.ack = packet.sequence
        self.client, self.last_command_time = (sender, packet.session), now
        return True

    def tick(self, now: float, sim_time: float) -> None:
        self.take_commands(now)
        stale = now - self.last_command_time > self.command_timeout_s
        if stale:
            self.sim.send(Command.hold())
        self.step_to(sim_time)
        self.send_state(now, stale)

    def step_to(self, sim_time: float) -> None:
        if self.hand is not None:
            state = self.sim.read()
            self.sim.set_patient_wrench(np.r_[self.hand.force(self.sim.time, state.flange_pos, state.flange_twist),
                                              np.zeros(3)])
        self.sim.advance_to(sim_time)

    def send_state(self, now: float, stale: bool = False) -> None:
        if self.client is not None:
            state = self.sim.read()
            status = STATUS_COMMAND_STALE if stale else 0
            fields = state_fields(state, self.filter.rejected, self.ack)
            fields = (*fields[:33], status, *fields[34:])
            self.sequence += 1
            address, peer = self.client
            self.sock.sendto(encode(TYPE_STATE, self.sequence, now, fields, self.key, self.session, peer), address)

    def serve_lockstep(self) -> None:
        """One period of physics per obeyed command, each answered by one state; time is simulated."""
        dt, n = 1.0 / self.rate_hz, 0
        while self.running:
            try:
                raw, sender = self.sock.recvfrom(2048)
            except (BlockingIOError, InterruptedError):
                select.select([self.sock], [], [], 0.1)  # (wakes for SIGTERM too)
                continue
            if self.take(raw, sender, n * dt):
                n += 1
                self.step_to(n * dt)
            self.send_state(n * dt)

    def serve(self, missed_log: TextIO | None = None) -> None:
        """On the wall clock, as a robot's controller runs: at SCHED_FIFO on the first CPU where
        allowed (a session's loop takes the last), so that a busy machine does not starve it into
        stale states; elsewhere at normal priority, as it was. Each cycle missed is written to
        `missed_log`, an open text file (see the module's docstring)."""
        from ..loop import realtime_scheduling

        realtime_scheduling(0)
        dt = 1.0 / self.rate_hz
        start = time.monotonic()
        n = 0
        while self.running:
            n += 1
            due = start + n * dt
            wait_until(due, time.monotonic)
            self.tick(time.monotonic(), n * dt)
            sent = time.monotonic()
            if missed_log is not None and sent - due > dt:
                missed_log.write(f"{sent:.6f} {sent - due:.6f}\n")


def missed_cycles(missed_log: Path, since: float = -math.inf) -> list[tuple[float, float]]:
    """The cycles a loopback missed (`--missed-log`) from `since` (`time.monotonic()`) on: (when its
    state went out, how late) in s; none if it has not written the file."""
    try:
        lines = Path(missed_log).read_text().splitlines()
    except FileNotFoundError:
        return []
    # (a last line half written has one field, or none: left out)
    missed = [tuple(map(float, fields)) for fields in map(str.split, lines) if len(fields) == 2]
    return [(sent, late) for sent, late in missed if sent >= since]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haptics.drivers.loopback", description=__doc__.splitlines()[0])
    parser.add_argument("--key", required=True, help="the link's key file (hex; readable by you only)")
    parser.add_argument("--port", type=int, default=0, help="UDP port on 127.0.0.1 (0: any free port)")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate in Hz")
    parser.add_argument("--command-timeout", type=float, default=0.02, help="hold after this many s without a command")
    parser.add_argument("--lockstep", action="store_true",
                        help="step one period per command, on simulated time (tests, simulation)")
    parser.add_argument("--hand-reach", help="DX,DY,DZ: a hand on the flange reaches this far (m, base axes)")
    parser.add_argument("--hand-seconds", type=float, default=2.0, help="how long the hand's reach takes (s)")
    parser.add_argument("--tool-mass", type=float, default=0.0, help="a tool of this mass (kg) on the flange")
    parser.add_argument("--tool-com", default="0,0,0", help="X,Y,Z: the tool's centre of mass (m, flange frame)")
    parser.add_argument("--missed-log", type=Path, help="append each cycle missed on the wall clock to this file")
    args = parser.parse_args(_vectors_joined(sys.argv[1:] if argv is None else list(argv)))
    try:
        key = LinkKey.from_file(args.key)
        reach = None if args.hand_reach is None else _vector(args.hand_reach, "--hand-reach")
        com = _vector(args.tool_com, "--tool-com")
        if not (math.isfinite(args.tool_mass) and 0.0 <= args.tool_mass <= MAX_TOOL_MASS_KG):
            raise ValueError(f"--tool-mass: must be a mass between 0 and {MAX_TOOL_MASS_KG:g} kg (the arm's payload), "
                             f"got {args.tool_mass!r}")
    except (KeyFileError, ValueError) as err:
        print(f"loopback: {err}", file=sys.stderr)
        return 2
    try:  # a line each, as it happens
        missed_log = None if args.missed_log is None else open(args.missed_log, "a", buffering=1)
    except OSError as err:
        print(f"loopback: --missed-log: cannot write {args.missed_log}: {err.strerror}", file=sys.stderr)
        return 2
    controller = LoopbackController(key, args.port, args.rate, args.command_timeout, reach, args.hand_seconds,
                                    args.tool_mass, com)

    def stop(signum, frame):
        controller.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(f"loopback: listening on 127.0.0.1:{controller.port}", flush=True)
    try:
        controller.serve_lockstep() if args.lockstep else controller.serve(missed_log)
    finally:
        controller.sock.close()
        if missed_log is not None:
            missed_log.close()
    return 0


_VECTOR_OPTIONS = ("--hand-reach", "--tool-com")


def _vectors_joined(argv: list) -> list:
    """`--hand-reach -0.1,0,0` as `--hand-reach=-0.1,0,0`: argparse takes a value that starts with
    "-" and is not a plain number for an option of its own."""
    out, i = [], 0
    while i < len(argv):
        if argv[i] in _VECTOR_OPTIONS and i + 1 < len(argv):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def _vector(text: str, option: str) -> np.ndarray:
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        values = np.zeros(0)
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise ValueError(f"{option}: must be three finite numbers X,Y,Z (m), got {text!r}")
    return values


if __name__ == "__main__":
    sys.exit(main())
