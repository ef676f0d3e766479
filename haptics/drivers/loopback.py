"""A loopback robot controller: the simulated arm (MuJoCo, `SimDriver`) behind a UDP socket.

    python -m haptics.drivers.loopback --key FILE --port N [--rate 1000] [--command-timeout 0.02]

Binds 127.0.0.1:N (N = 0 picks a free port) and prints `loopback: listening on 127.0.0.1:PORT`.
Runs in real time at `--rate`: takes in command packets authenticated with the key in FILE
(rejecting and counting malformed, forged, replayed, stale, duplicated and out-of-order ones),
holds the arm when no fresh command arrived within `--command-timeout` s (status bit
STATUS_COMMAND_STALE), steps the arm, and sends a state packet to whoever sent the newest accepted
command. A hello (an authentic command that does not yet echo this controller's session) is
answered with states but never obeyed. SIGTERM/SIGINT stop it cleanly; a bad key file exits 2.
"""
from __future__ import annotations

import argparse
import signal
import socket
import sys
import time

import numpy as np

from ..loop import wait_until
from .base import Command
from .protocol import (STATUS_COMMAND_STALE, TYPE_COMMAND, TYPE_STATE, KeyFileError, LinkKey, ReceiveFilter, command_from,
                       encode, new_session_id, state_fields)

HOME = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])


def arm_alone():
    """The arm on the floor, nothing else: what a controller knows of itself."""
    import mujoco

    from ..robot import add_arm

    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    add_arm(spec, spec.worldbody)
    return spec.compile()


class LoopbackController:
    def __init__(self, key: LinkKey, port: int = 0, rate_hz: float = 1000.0, command_timeout_s: float = 0.02):
        from .sim import SimDriver

        self.sim = SimDriver(arm_alone())
        self.sim.set_joint_positions(HOME)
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
            packet = self.filter.admit(raw, now, TYPE_COMMAND, validate=command_from)
            if packet is None:
                continue
            if packet.peer == 0:  # a hello: answer it unless a client is being obeyed, never obey it
                if now - self.last_command_time > self.command_timeout_s:
                    self.client = (sender, packet.session)
                continue
            self.sim.send(command_from(packet))
            self.ack = packet.sequence
            self.client, self.last_command_time = (sender, packet.session), now

    def tick(self, now: float, sim_time: float) -> None:
        self.take_commands(now)
        stale = now - self.last_command_time > self.command_timeout_s
        if stale:
            self.sim.send(Command.hold())
        self.sim.advance_to(sim_time)
        if self.client is not None:
            state = self.sim.read()
            status = STATUS_COMMAND_STALE if stale else 0
            fields = state_fields(state, self.filter.rejected, self.ack)
            fields = (*fields[:33], status, *fields[34:])
            self.sequence += 1
            address, peer = self.client
            self.sock.sendto(encode(TYPE_STATE, self.sequence, now, fields, self.key, self.session, peer), address)

    def serve(self) -> None:
        dt = 1.0 / self.rate_hz
        start = time.monotonic()
        n = 0
        while self.running:
            n += 1
            wait_until(start + n * dt, time.monotonic)
            now = time.monotonic()
            self.tick(now, n * dt)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m haptics.drivers.loopback", description=__doc__.splitlines()[0])
    parser.add_argument("--key", required=True, help="the link's key file (hex; readable by you only)")
    parser.add_argument("--port", type=int, default=0, help="UDP port on 127.0.0.1 (0: any free port)")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate in Hz")
    parser.add_argument("--command-timeout", type=float, default=0.02, help="hold after this many s without a command")
    args = parser.parse_args(argv)
    try:
        key = LinkKey.from_file(args.key)
    except KeyFileError as err:
        print(f"loopback: {err}", file=sys.stderr)
        return 2
    controller = LoopbackController(key, args.port, args.rate, args.command_timeout)

    def stop(signum, frame):
        controller.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(f"loopback: listening on 127.0.0.1:{controller.port}", flush=True)
    controller.serve()
    controller.sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
