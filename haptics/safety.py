"""The safety monitor: the last thing between the controller and every robot command.

It fails safe: any tripped rule latches, and from then on every command becomes `hold` (zero
velocity, hold position) until `reset()` and a new `enable()`. Rules (all SI):

- force:        |F| at the hand above `max_force_n` (default 100 N, well below 140 N)
- torque:       |tau| at the hand above `max_torque_nm`
- tool_speed:   measured tool speed above `max_tool_speed_m_s * speed_trip_factor`
                (commands are also clamped to `max_tool_speed_m_s`, default 0.25 m/s)
- workspace:    tool position (or a Cartesian position target) outside [workspace_min, workspace_max]
- joint_limit:  a joint inside `joint_margin_rad` of a limit and still moving toward it, or a
                position command inside the margin
- command_rate: commands closer together than 1 / max_command_rate_hz
- stale_sensor: the sensor stamp unchanged for `watchdog_ticks` consecutive checks
- nan:          any NaN/inf in the state, wrench or command, or `SafetyInput.sensor_fault` (a sensor
                sample found unusable since the last check, e.g. flagged by the wrench processing)
- bad_input:    a wrench, tool position/twist or joint vector of the wrong length (a broken
                sensor or driver: nothing it says can be trusted)
- estop:        `estop()` was called
- late_ticks:   `max_late_ticks` ticks in a row started more than `late_tick_s` late (`note_lateness`,
                fed by the real-time scheduler): the loop cannot keep its rate, so the robot holds
- driver_lost:  the driver stopped answering (`driver_lost()`, called by the loop on `DriverLost`):
                the loop sends a last hold if it can and stops (a safe stop)
After `enable(t)` velocity commands ramp linearly from 0 to full over `ramp_time_s`.

Limits come from three sources (`SafetyLimits.combine`): the robot's hard limits, the task's (set by
the loads it renders: a 25 kg crate needs more than 100 N at the hand) and the patient's (set by the
therapist). The lower of task and patient wins, and neither goes above the robot's hard limits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .drivers.base import Command

RULES = ("force", "torque", "tool_speed", "workspace", "joint_limit", "command_rate", "stale_sensor", "nan", "bad_input",
         "estop", "late_ticks", "driver_lost")
# The limits a task or a patient may set (lower them, never raise them past the robot's).
SCALAR_LIMITS = ("max_force_n", "max_torque_nm", "max_tool_speed_m_s", "max_angular_speed_rad_s")
LIMIT_UNITS = {"max_force_n": "N", "max_torque_nm": "N m", "max_tool_speed_m_s": "m/s", "max_angular_speed_rad_s": "rad/s"}


@dataclass(frozen=True)
class LimitSet:
    """A partial set of limits from one source (a task or a patient); None: this source does not
    constrain that limit. The workspace is a box in the arm's base frame (m)."""

    max_force_n: float | None = None
    max_torque_nm: float | None = None
    max_tool_speed_m_s: float | None = None
    max_angular_speed_rad_s: float | None = None
    workspace_min: tuple[float, float, float] | None = None
    workspace_max: tuple[float, float, float] | None = None
    source: str = "limits"

    def __post_init__(self):
        for name in SCALAR_LIMITS:
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0):
                raise ValueError(f"{self.source}.{name}: must be a finite number > 0")
        for name in ("workspace_min", "workspace_max"):
            value = getattr(self, name)
            if value is not None and (len(value) != 3 or not all(map(math.isfinite, value))):
                raise ValueError(f"{self.source}.{name}: must be 3 finite numbers (m)")
        if (self.workspace_min is not None and self.workspace_max is not None
                and any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max))):
            raise ValueError(f"{self.source}.workspace_min: must be below workspace_max on every axis")

    @classmethod
    def for_loads(cls, loads_n, headroom: float = 1.5, source: str = "task") -> "LimitSet":
        """The force limit of a task that renders these loads at the hand (N: a crate's weight m g,
        a drawer's spring at full travel plus its friction, ...): `headroom` times the largest, so that
        rendering them never trips the monitor. Combine it with the robot's and the patient's."""
        loads = [float(v) for v in loads_n]
        if not loads or not all(math.isfinite(v) and v >= 0 for v in loads) or max(loads) == 0:
            raise ValueError(f"{source}.loads_n: must be finite numbers >= 0, at least one > 0")
        if not (math.isfinite(headroom) and headroom >= 1):
            raise ValueError(f"{source}.headroom: must be a finite number >= 1")
        return cls(max_force_n=headroom * max(loads), source=source)


def exceeded(needs: LimitSet, allowed, who: str = "patient") -> list[str]:
    """What `needs` (e.g. what a task's goal requires) asks beyond `allowed` (a `LimitSet` or
    `SafetyLimits`), one message per limit naming both numbers; empty when everything fits."""
    problems = []
    for name in SCALAR_LIMITS:
        need, limit = getattr(needs, name), getattr(allowed, name)
        if need is not None and limit is not None and need > limit:
            problems.append(f"{name}: {needs.source} needs {need:g} {LIMIT_UNITS[name]}, "
                            f"the {who}'s limit is {limit:g} {LIMIT_UNITS[name]}")
    for name, outside in (("workspace_min", lambda n, a: n < a), ("workspace_max", lambda n, a: n > a)):
        need, limit = getattr(needs, name), getattr(allowed, name)
        if need is not None and limit is not None and any(outside(n, a) for n, a in zip(need, limit)):
            problems.append(f"{name}: {needs.source} needs {_m(need)}, the {who}'s workspace allows {_m(limit)}")
    return problems


def _m(point) -> str:
    return "(" + ", ".join(f"{v:g}" for v in point) + ") m"


@dataclass(frozen=True)
class SafetyLimits:
    max_force_n: float = 100.0
    max_torque_nm: float = 15.0
    max_tool_speed_m_s: float = 0.25
    max_angular_speed_rad_s: float = 1.0
    speed_trip_factor: float = 1.2
    workspace_min: tuple[float, float, float] = (-1.0, -1.0, -0.2)
    workspace_max: tuple[float, float, float] = (1.0, 1.0, 1.6)
    joint_lower: tuple[float, ...] | None = None
    joint_upper: tuple[float, ...] | None = None
    joint_margin_rad: float = 0.05
    max_command_rate_hz: float = 1000.0
    watchdog_ticks: int = 3
    ramp_time_s: float = 0.5
    max_late_ticks: int = 20  # this many late ticks in a row trip `late_ticks`
    late_tick_s: float = 0.001  # a tick is late when it starts more than this after its time

    def __post_init__(self):
        for name in ("max_force_n", "max_torque_nm", "max_tool_speed_m_s", "max_angular_speed_rad_s",
                     "max_command_rate_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"safety.{name}: must be a finite number > 0")
        if self.speed_trip_factor < 1:
            raise ValueError("safety.speed_trip_factor: must be >= 1")
        if self.ramp_time_s < 0 or self.joint_margin_rad < 0:
            raise ValueError("safety.ramp_time_s and joint_margin_rad: must be >= 0")
        for name in ("watchdog_ticks", "max_late_ticks"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ValueError(f"safety.{name}: must be a whole number >= 1")
        if not (math.isfinite(self.late_tick_s) and self.late_tick_s > 0):
            raise ValueError("safety.late_tick_s: must be a finite number > 0")
        if np.any(np.asarray(self.workspace_min) >= np.asarray(self.workspace_max)):
            raise ValueError("safety.workspace_min: must be below workspace_max on every axis")
        if (self.joint_lower is None) != (self.joint_upper is None):
            raise ValueError("safety.joint_lower: give both joint_lower and joint_upper, or neither")

    @classmethod
    def for_arm(cls, arm, **overrides) -> "SafetyLimits":
        """Limits with the joint ranges of an `ArmDescription` (e.g. `haptics.robot.SIA5`)."""
        return cls(joint_lower=tuple(arm.lower), joint_upper=tuple(arm.upper), **overrides)

    def combine(self, task: LimitSet | None = None, patient: LimitSet | None = None) -> "SafetyLimits":
        """These limits (the robot's hard limits) lowered by a task's and a patient's: for force,
        torque and speeds the lowest of the three wins; the workspace is the intersection of the
        boxes. Everything else (joints, watchdog, rates) stays the robot's. A ValueError names the
        axis if the boxes do not overlap."""
        sources = [s for s in (task, patient) if s is not None]
        lowered = {name: min([getattr(self, name)] + [getattr(s, name) for s in sources if getattr(s, name) is not None])
                   for name in SCALAR_LIMITS}
        lo, hi = list(self.workspace_min), list(self.workspace_max)
        for s in sources:
            if s.workspace_min is not None:
                lo = [max(a, b) for a, b in zip(lo, s.workspace_min)]
            if s.workspace_max is not None:
                hi = [min(a, b) for a, b in zip(hi, s.workspace_max)]
        for axis, (a, b) in enumerate(zip(lo, hi)):
            if a >= b:
                names = " and ".join(["the robot's"] + [f"the {s.source}'s" for s in sources])
                raise ValueError(f"safety.workspace: {names} workspaces do not overlap along {'xyz'[axis]}")
        return replace(self, workspace_min=tuple(lo), workspace_max=tuple(hi), **lowered)


@dataclass(frozen=True)
class SafetyInput:
    """What the monitor looks at each tick (base frame): the hand wrench (6,), tool position (3,)
    and twist (6,), joint positions/velocities (7,), and the sensor sample's stamp. sensor_fault:
    a sample since the last check was unusable (its wrench may already have been replaced)."""

    wrench: np.ndarray
    tool_position: np.ndarray
    tool_twist: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    stamp: int
    sensor_fault: bool = False

    @classmethod
    def _trusted(cls, wrench, tool_position, tool_twist, q, dq, stamp, sensor_fault) -> "SafetyInput":
        """The same record without the frozen dataclass's per-field `object.__setattr__` (the loop's
        command tick builds one each tick); SafetyInput checks nothing, so it equals
        `SafetyInput(...)` of the same values."""
        inputs = object.__new__(cls)
        fields = inputs.__dict__
        fields["wrench"], fields["tool_position"], fields["tool_twist"] = wrench, tool_position, tool_twist
        fields["q"], fields["dq"], fields["stamp"], fields["sensor_fault"] = q, dq, stamp, sensor_fault
        return inputs


@dataclass
class SafetyStatus:
    enabled: bool = False
    tripped: str | None = None
    trip_time: float | None = None
    trip_detail: str = ""  # what the loop knew of the trip (e.g. the driver's error), for the record
    trips: dict = field(default_factory=lambda: {rule: 0 for rule in RULES})
    ramp: float = 0.0


class SafetyMonitor:
    """`check(t, command, inputs) -> Command`, the command to send (possibly clamped, ramped or hold).

    The numeric rules and the command shaping run in one compiled call (`haptics._safety_kernels`,
    numba) on the limits bound to a float64 array at construction and whenever `limits` is
    replaced; the stale-sensor counter, the latch and the trip record stay here."""

    def __init__(self, limits: SafetyLimits = SafetyLimits()):
        global _kernels
        if _kernels is None:
            from . import _safety_kernels as _kernels  # numba: loaded by a monitor, not by importing haptics
        self.limits = limits
        self.status = SafetyStatus()
        self._enable_time = None
        self._last_stamp = None
        self._missed = 0
        self._last_command_time = None
        self._late_run = 0
        # compile (or load numba's disk cache) here, not on the first haptic tick
        z3, z6, z7 = np.zeros(3), np.zeros(6), np.zeros(7)
        _kernels.check(self._params, z6, z3, z6, z7, z7, z6, _kernels.CARTESIAN_VELOCITY, 0.0, math.nan, 0.0,
                       np.empty(6))

    @property
    def limits(self) -> SafetyLimits:
        return self._limits

    @limits.setter
    def limits(self, limits: SafetyLimits) -> None:
        """Replacing the limits (e.g. a new difficulty level) rebinds every number the checks use."""
        self._params = _kernels.bind(limits)
        self._watchdog_ticks = limits.watchdog_ticks
        self._limits = limits

    # --- operator actions ----------------------------------------------------------------------
    def enable(self, t: float) -> None:
        """Allow motion from time t (ramping up). Refused while a trip is latched."""
        if self.status.tripped is not None:
            raise RuntimeError(f"safety: tripped by {self.status.tripped}; reset() before enable()")
        self.status.enabled, self._enable_time = True, float(t)

    def estop(self, t: float | None = None) -> None:
        self._trip("estop", t)

    def note_lateness(self, t: float, lateness_s: float, missed: int = 0, period_s: float = 0.0) -> None:
        """How late the tick at t started (s). A run of `max_late_ticks` late ticks trips `late_ticks`.
        `missed` periods (of `period_s`) a clock let go after the one it was late for, rather than run
        them back to back (a robot sampling on its own clock), count as the late ticks they would
        have been, each a period less late: a long stall holds either way."""
        for k in range(missed + 1):
            if lateness_s - k * period_s > self.limits.late_tick_s:
                self._late_run += 1
                if self._late_run == self.limits.max_late_ticks:
                    self._trip("late_ticks", t, f"{self._late_run} ticks in a row more than "
                                                f"{self.limits.late_tick_s * 1e3:g} ms late")
            else:
                self._late_run = 0

    def driver_lost(self, t: float, detail: str = "") -> None:
        """The driver stopped answering: trip `driver_lost` (the loop then stops)."""
        self._trip("driver_lost", t, detail)

    def reset(self) -> None:
        """Clear a latched trip (including the e-stop). Motion needs a new `enable()`."""
        self.status.tripped, self.status.trip_time, self.status.enabled = None, None, False
        self.status.trip_detail = ""
        self._enable_time, self._missed, self._last_stamp, self._last_command_time = None, 0, None, None
        self._late_run = 0

    @property
    def tripped(self) -> str | None:
        return self.status.tripped

    # --- the check -----------------------------------------------------------------------------
    def check(self, t: float, command: Command, inputs: SafetyInput) -> Command:
        return self.check_values(t, command.mode, command.values, inputs.wrench, inputs.tool_position,
                                 inputs.tool_twist, inputs.q, inputs.dq, inputs.stamp, inputs.sensor_fault, command)

    def check_values(self, t: float, mode: str, values, wrench, tool_position, tool_twist, q, dq, stamp,
                     sensor_fault: bool = False, command: Command | None = None) -> Command:
        """`check` of `Command._trusted(mode, values)` and `SafetyInput(wrench, ..., stamp,
        sensor_fault)` given as their parts (the haptic loop's command tick builds neither record).
        `command`, if given, is that command: a position target passes as it is."""
        status = self.status
        if status.tripped is None:
            reason, ramp, shaped = self._violation(t, mode, values, wrench, tool_position, tool_twist, q, dq, stamp,
                                                   sensor_fault)
            if reason is not None:
                self._trip(reason, t)
        self._last_command_time = t
        if status.tripped is not None or not status.enabled or mode == "hold":
            status.ramp = 0.0
            return Command.hold()
        # Not tripped now, so not tripped before: this tick's check ran and found nothing.
        status.ramp = ramp  # velocity commands are ramped after enable and clamped to the speed limits
        if mode == "cartesian_velocity":
            if shaped is None:  # fewer than 6 values: fail as indexing them always did
                raise IndexError("list index out of range")
            # shaped: a new float64 array of the command's 6 values, so the checked path would keep it as it is
            return Command._trusted(mode, shaped) if shaped.shape == (6,) else Command.cartesian_velocity(shaped)
        if mode == "joint_velocity":
            return Command._trusted(mode, shaped) if shaped.shape == (7,) else Command.joint_velocity(shaped)
        return command if command is not None else Command(mode, values)  # a position target: checked, not scaled

    def _violation(self, t, mode_name: str, values, wrench, tool_position, tool_twist, q, dq, stamp, sensor_fault):
        """(the rule that fires or None, the ramp, the shaped velocity command or None). The order of
        precedence: nan, bad_input, stale_sensor, command_rate, force, torque, tool_speed, workspace,
        joint_limit. The kernel decides all but stale_sensor, which is counted here, between
        bad_input and command_rate: only on checks that get that far, as when each rule was a test
        in turn."""
        if sensor_fault:
            return "nan", 0.0, None
        mode = _MODE_CODES.get(mode_name, -1)
        velocity = mode == _CARTESIAN_VELOCITY or mode == _JOINT_VELOCITY
        last, enabled_at = self._last_command_time, self._enable_time
        last = _NAN_F if last is None else last
        enabled_at = 0.0 if enabled_at is None else enabled_at
        try:  # as they are: the kernel's signature takes any 1-D float64 array, and nothing else
            shaped = np.empty(len(values)) if velocity else _NO_VALUES
            code, ramp = _kernels.check(self._params, wrench, tool_position, tool_twist, q, dq, values, mode, t, last,
                                        enabled_at, shaped)
        except TypeError:  # other sequences of numbers: as 1-D float64 arrays
            vectors = tuple(_vector(v) for v in (wrench, tool_position, tool_twist, q, dq, values))
            shaped = np.empty(vectors[5].size) if velocity else _NO_VALUES
            code, ramp = _kernels.check(self._params, *vectors, mode, t, last, enabled_at, shaped)
        if code == _NAN or code == _BAD_INPUT:
            return _RULE_OF_CODE[code], 0.0, None
        # stale_sensor: the stamp unchanged for `watchdog_ticks` checks in a row
        if self._last_stamp is not None and stamp == self._last_stamp:
            self._missed += 1
        else:
            self._missed = 0
        self._last_stamp = stamp
        if self._missed >= self._watchdog_ticks:
            return "stale_sensor", 0.0, None
        if code < 0:  # SHORT_TWIST: no rule fired, but a broken Command (its constructor refuses these)
            return None, ramp, None
        return _RULE_OF_CODE[code], ramp, shaped

    def _trip(self, reason: str, t, detail: str = "") -> None:
        if self.status.tripped is None:
            self.status.tripped, self.status.trip_time, self.status.trip_detail = reason, t, detail
        self.status.trips[reason] += 1
        self.status.enabled = False


_kernels = None  # haptics._safety_kernels, imported by the first SafetyMonitor
_FLOAT64 = np.dtype(np.float64)
_NO_VALUES = np.empty(0)
_NAN_F = math.nan
# The kernel's codes (haptics._safety_kernels, not imported here: it loads numba), checked by the tests:
# command modes (any other: -1) and rules (OK, NAN, BAD_INPUT, COMMAND_RATE, ...) by name.
_MODE_CODES = {"hold": 0, "joint_velocity": 1, "joint_position": 2, "cartesian_velocity": 3, "cartesian_position": 4}
_JOINT_VELOCITY, _CARTESIAN_VELOCITY = _MODE_CODES["joint_velocity"], _MODE_CODES["cartesian_velocity"]
_RULE_OF_CODE = (None, "nan", "bad_input", "command_rate", "force", "torque", "tool_speed", "workspace", "joint_limit")
_NAN, _BAD_INPUT = _RULE_OF_CODE.index("nan"), _RULE_OF_CODE.index("bad_input")


def _vector(values) -> np.ndarray:
    """The numbers of a vector as a 1-D float64 array (as given when it is one already)."""
    if type(values) is np.ndarray and values.dtype is _FLOAT64 and values.ndim == 1:  # the common case, directly
        return values
    return np.asarray(values, dtype=float).ravel()
