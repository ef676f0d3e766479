"""The driver interface every robot backend implements, and the state/command records it trades.

A driver is stepped by the session on one clock: `advance_to(t)` (the sim integrates physics up
to t; a network driver takes in what has arrived), `read()` the newest `RobotState`, `send()` a
`Command`. Joint order is the arm's (S, L, E, U, R, B, T). Cartesian quantities are of the
flange, in the arm's base frame: twist = (linear m/s, angular rad/s).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

MODES = ("hold", "joint_velocity", "joint_position", "cartesian_velocity", "cartesian_position")
# cartesian_position: flange position (3, m) + orientation quaternion wxyz (4), base frame
MODE_SIZES = {"hold": 0, "joint_velocity": 7, "joint_position": 7, "cartesian_velocity": 6, "cartesian_position": 7}


class DriverLost(RuntimeError):
    """The robot stopped answering (no state for too long, or the link failed). The loop makes a
    safe stop: the safety monitor trips `driver_lost`, a last hold is sent if it can be, and the
    loop stops."""


@dataclass(frozen=True)
class Command:
    """What the robot should do until the next command. `hold`: stop and hold position."""

    mode: str
    values: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self):
        if self.mode not in MODE_SIZES:
            raise ValueError(f"command.mode: must be one of {', '.join(MODES)}")
        values = np.asarray(self.values, dtype=float).reshape(-1)
        if values.shape != (MODE_SIZES[self.mode],):
            raise ValueError(f"command.values: {self.mode} needs {MODE_SIZES[self.mode]} numbers, got {values.size}")
        object.__setattr__(self, "values", values)

    @classmethod
    def _trusted(cls, mode: str, values: np.ndarray) -> "Command":
        """A command without the checks of `__post_init__`, for values the caller already knows
        are a float64 vector of MODE_SIZES[mode] entries (the haptic loop's own velocity command).
        `values` is kept as given (the checked path keeps a view of it: the same memory)."""
        command = object.__new__(cls)
        fields = command.__dict__  # frozen: straight into the instance dict (as object.__setattr__, faster)
        fields["mode"], fields["values"] = mode, values
        return command

    @classmethod
    def hold(cls) -> "Command":
        return cls._trusted("hold", np.zeros(0))

    @classmethod
    def cartesian_velocity(cls, twist) -> "Command":
        return cls("cartesian_velocity", twist)

    @classmethod
    def joint_velocity(cls, dq) -> "Command":
        return cls("joint_velocity", dq)

    @classmethod
    def joint_position(cls, q) -> "Command":
        return cls("joint_position", q)

    @classmethod
    def cartesian_position(cls, position, quat_wxyz) -> "Command":
        return cls("cartesian_position", [*position, *quat_wxyz])


@dataclass(frozen=True)
class RobotState:
    """One sample of the robot. `wrench_sensor`: the load on the wrist F/T sensor, force (N) and
    torque (N m) in the sensor frame, the ATI convention `haptics.forces` takes (a hanging tool of
    mass m reads m g along gravity; the sim driver converts MuJoCo's opposite sign).
    `stamp` increases with every new sample (a watchdog sees a repeated stamp as a missed tick)."""

    time: float
    q: np.ndarray
    dq: np.ndarray
    wrench_sensor: np.ndarray
    flange_pos: np.ndarray
    flange_quat: np.ndarray
    flange_twist: np.ndarray
    stamp: int = 0
    status: int = 0

    @classmethod
    def _trusted(cls, time, q, dq, wrench_sensor, flange_pos, flange_quat, flange_twist, stamp, status=0) -> "RobotState":
        """The same record, built without the frozen dataclass's per-field `object.__setattr__`
        (a driver's read, 1 kHz: about 2 us less a tick). RobotState checks nothing: it is equal to
        `RobotState(...)` of the same values."""
        state = object.__new__(cls)
        fields = state.__dict__
        fields["time"], fields["q"], fields["dq"], fields["wrench_sensor"] = time, q, dq, wrench_sensor
        fields["flange_pos"], fields["flange_quat"], fields["flange_twist"] = flange_pos, flange_quat, flange_twist
        fields["stamp"], fields["status"] = stamp, status
        return state


class Driver(Protocol):
    def advance_to(self, t: float) -> None: ...
    def read(self) -> RobotState: ...
    def send(self, command: Command) -> None: ...
    @property
    def time(self) -> float: ...
    def close(self) -> None: ...
