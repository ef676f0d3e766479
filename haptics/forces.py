"""Force/torque processing for the wrist sensor, one sample at a time (1 kHz).

Wrench layout: (fx, fy, fz, tx, ty, tz) in N and N m. The raw input is the LOAD on the sensor: the
wrench that the tool side applies to the sensor, in the sensor frame (the convention of ATI-style
sensors: a hanging tool of mass m reads m g along gravity). MuJoCo's `force`/`torque` sensors report
the opposite (what the wrist exerts on the tool); `load_from_mujoco` converts.

Per-sample work is plain float math on lists (`step_floats` of the filters): on 3- and 6-vectors a
numpy call costs more than the arithmetic it does.

Per sample, `WrenchProcessor.step`:
  NaN/Inf check -> minus bias -> minus tool gravity load -> sensor-to-base rotation -> saturation
  (norm clipping) -> low-pass filter -> deadband.
The output is the external wrench applied to the tool by the person/environment, about the sensor
origin, in base axes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

GRAVITY_BASE = (0.0, 0.0, -9.81)


class SensorFault(ValueError):
    """A sample that cannot be used (NaN or infinite values)."""


def load_from_mujoco(force, torque) -> np.ndarray:
    """The sensor load (6,) from MuJoCo's `force`/`torque` sensor readings at the F/T site."""
    return -np.concatenate([np.asarray(force, dtype=float), np.asarray(torque, dtype=float)])


def sensor_rotation(model, data, q) -> np.ndarray:
    """Rotation (3, 3) of the sensor frame in the robot base frame, from the arm's forward
    kinematics (the F/T site coincides with the flange frame)."""
    from .robot.kinematics import flange_pose
    from .robot.rotations import quat_to_matrix

    return quat_to_matrix(flange_pose(model, data, q)[1])


class FirstOrderLowPass:
    """y' = wc (x - y), discretised exactly for a held input: y += (1 - exp(-wc dt)) (x - y)."""

    def __init__(self, cutoff_hz: float, dt: float, channels: int = 6):
        _positive(cutoff_hz, "cutoff_hz")
        _positive(dt, "dt")
        self.alpha = 1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt)
        self._y = [0.0] * channels
        self._primed = False

    def reset(self) -> None:
        self._y = [0.0] * len(self._y)
        self._primed = False

    def step(self, x) -> np.ndarray:
        return np.array(self.step_floats(_float_list(x, len(self._y), "x")))

    def step_floats(self, x: list) -> list:
        """`step` on a list of floats, returning a new list."""
        if not self._primed:  # start at the first sample instead of ramping up from zero
            self._y = list(x)
            self._primed = True
        else:
            alpha = self.alpha
            self._y = [y + alpha * (xi - y) for xi, y in zip(x, self._y)]
        return list(self._y)


class ButterworthLowPass:
    """Butterworth low-pass (scipy.signal.butter, second-order sections) with per-sample state:
    transposed direct form II per section, as scipy.signal.sosfilt computes it."""

    def __init__(self, cutoff_hz: float, dt: float, order: int = 2, channels: int = 6):
        _positive(cutoff_hz, "cutoff_hz")
        _positive(dt, "dt")
        if not (isinstance(order, int) and 1 <= order <= 8):
            raise ValueError("order: must be an integer from 1 to 8")
        if cutoff_hz >= 0.5 / dt:
            raise ValueError(f"cutoff_hz: must be below the Nyquist frequency {0.5 / dt:g} Hz")
        self.sos = signal.butter(order, cutoff_hz, btype="low", fs=1.0 / dt, output="sos")
        # per section (b0, b1, b2, a1, a2) as floats; state z0, z1 per section: lists over channels
        self._sections = [tuple(float(c) for c in (*row[:3], *row[4:])) for row in self.sos]
        self._zi_unit = signal.sosfilt_zi(self.sos)  # steady state for a unit input
        self._channels = channels
        self.reset()

    def reset(self) -> None:
        self._z = [([0.0] * self._channels, [0.0] * self._channels) for _ in self._sections]
        self._primed = False

    def prime(self, x) -> None:
        """Set the state to the steady state for a constant input x (no start-up transient)."""
        x = _float_list(x, self._channels, "x")
        self._z = [([zi0 * xi for xi in x], [zi1 * xi for xi in x]) for zi0, zi1 in self._zi_unit.tolist()]
        self._primed = True

    def step(self, x) -> np.ndarray:
        return np.array(self.step_floats(_float_list(x, self._channels, "x")))

    def step_floats(self, x: list) -> list:
        """`step` on a list of floats, returning a new list."""
        if not self._primed:
            self.prime(x)
        y = x
        for (b0, b1, b2, a1, a2), (z0, z1) in zip(self._sections, self._z):
            out = [b0 * yi + zi for yi, zi in zip(y, z0)]
            z0[:] = [b1 * yi - a1 * oi + zi for yi, oi, zi in zip(y, out, z1)]
            z1[:] = [b2 * yi - a2 * oi for yi, oi in zip(y, out)]
            y = out
        return y


@dataclass(frozen=True)
class ToolLoad:
    """The tool on the sensor: mass and centre of gravity in the sensor frame."""

    mass_kg: float = 0.0
    com_sensor_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def wrench_sensor(self, rotation_base_sensor: np.ndarray, gravity_base: np.ndarray) -> np.ndarray:
        """The load (6,) the tool's weight puts on the sensor, in the sensor frame."""
        force = self.mass_kg * (rotation_base_sensor.T @ gravity_base)
        return np.concatenate([force, np.cross(self.com_sensor_m, force)])


@dataclass(frozen=True)
class WrenchProcessing:
    """Settings of `WrenchProcessor` (SI units).

    filter: "none", "first_order" or "butterworth" (order `filter_order`) at `cutoff_hz`.
    deadband_n / deadband_nm: norms below these read as zero; above, the norm is reduced by the
    deadband (continuous, no jump). saturation_n / saturation_nm: norms clipped to these (None: off).
    on_nan: "raise" (SensorFault) or "flag" (the sample reads zero, `fault_count` goes up and
    `faulted` is True until the next good sample). Either way the fault is not lost: `HapticLoop`
    treats a flagged sample as a raised one and passes it to the safety monitor, which trips ("nan")
    and holds until an explicit reset. A caller of `step` in "flag" mode must check `faulted`.
    """

    tool: ToolLoad = ToolLoad()
    gravity_base: tuple[float, float, float] = GRAVITY_BASE
    filter: str = "butterworth"
    cutoff_hz: float = 30.0
    filter_order: int = 2
    deadband_n: float = 0.0
    deadband_nm: float = 0.0
    saturation_n: float | None = None
    saturation_nm: float | None = None
    on_nan: str = "raise"
    dt: float = 0.001


class WrenchProcessor:
    """Stateful per-sample processing of the wrist F/T signal; see the module docstring."""

    def __init__(self, settings: WrenchProcessing = WrenchProcessing()):
        _validate(settings)
        self.settings = settings
        self._gravity = np.asarray(settings.gravity_base, dtype=float)
        self._bias = np.zeros(6)
        self._filter = _make_filter(settings)
        self._saturation = (_inf_if_none(settings.saturation_n), _inf_if_none(settings.saturation_nm))
        self._deadband = (float(settings.deadband_n), float(settings.deadband_nm))
        self._set_tool_constants()
        self.fault_count = 0
        self.faulted = False  # the last sample was unusable (NaN/inf); read it in "flag" mode
        self.saturated = False
        self.last_fault = ""

    def _set_tool_constants(self) -> None:
        self._weight_base = (self.settings.tool.mass_kg * self._gravity).tolist()
        self._com = tuple(float(c) for c in self.settings.tool.com_sensor_m)

    @property
    def bias(self) -> np.ndarray:
        return self._bias.copy()

    @property
    def tool(self) -> ToolLoad:
        return self.settings.tool

    def reset(self) -> None:
        """Forget bias, filter state and fault counts."""
        self._bias[:] = 0.0
        if self._filter is not None:
            self._filter.reset()
        self.fault_count = 0
        self.faulted = False
        self.saturated = False
        self.last_fault = ""

    def tare(self, raw_load, rotation_base_sensor) -> None:
        """Zero the sensor with nothing but the tool on it: bias = reading - tool gravity load.
        Pass an average of a few hundred samples for a low-noise tare."""
        raw = self._checked(raw_load)
        if raw is None:
            raise SensorFault("raw_load: cannot tare on NaN or infinite values")
        rot = _rotation(rotation_base_sensor)
        self._bias = np.array(raw) - self.settings.tool.wrench_sensor(rot, self._gravity)
        if self._filter is not None:
            self._filter.reset()

    def set_tool(self, tool: ToolLoad, raw_load=None, rotation_base_sensor=None) -> None:
        """Change the tool model; with a reading given, re-tare with the new tool at once."""
        _validate_tool(tool)
        self.settings = _replace(self.settings, tool=tool)
        self._set_tool_constants()
        if raw_load is not None:
            self.tare(raw_load, rotation_base_sensor)

    def step(self, raw_load, rotation_base_sensor) -> np.ndarray:
        """The external wrench (6,) on the tool, in base axes, from one raw sample (6,) and the
        sensor's orientation in the base frame (3, 3)."""
        raw = self._checked(raw_load)
        if raw is None:
            return np.zeros(6)
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(rotation_base_sensor, dtype=float).tolist()
        (f0, f1, f2, t0, t1, t2), (b0, b1, b2, b3, b4, b5) = raw, self._bias.tolist()
        f0, f1, f2, t0, t1, t2 = f0 - b0, f1 - b1, f2 - b2, t0 - b3, t1 - b4, t2 - b5
        gx, gy, gz = self._weight_base
        wx, wy, wz = r00 * gx + r10 * gy + r20 * gz, r01 * gx + r11 * gy + r21 * gz, r02 * gx + r12 * gy + r22 * gz
        cx, cy, cz = self._com  # minus the tool's weight and its moment about the sensor, sensor frame
        f0, f1, f2 = f0 - wx, f1 - wy, f2 - wz
        t0, t1, t2 = t0 - (cy * wz - cz * wy), t1 - (cz * wx - cx * wz), t2 - (cx * wy - cy * wx)
        force = [r00 * f0 + r01 * f1 + r02 * f2, r10 * f0 + r11 * f1 + r12 * f2, r20 * f0 + r21 * f1 + r22 * f2]
        torque = [r00 * t0 + r01 * t1 + r02 * t2, r10 * t0 + r11 * t1 + r12 * t2, r20 * t0 + r21 * t1 + r22 * t2]
        clipped_force, clipped_torque = _clip_norm(force, self._saturation[0]), _clip_norm(torque, self._saturation[1])
        self.saturated = clipped_force | clipped_torque
        wrench = force + torque
        if self._filter is not None:
            wrench = self._filter.step_floats(wrench)
        return np.array(_deadband(wrench[:3], self._deadband[0]) + _deadband(wrench[3:], self._deadband[1]))

    def _checked(self, raw_load) -> list | None:
        """The sample as 6 floats, or None for a NaN/infinite one (counted; raises if so set)."""
        raw = _float_list(raw_load, 6, "raw_load", "fx, fy, fz, tx, ty, tz")
        self.faulted = not all(map(math.isfinite, raw))
        if not self.faulted:
            return raw
        self.fault_count += 1
        self.last_fault = "nan"
        if self.settings.on_nan == "raise":
            raise SensorFault("raw_load: NaN or infinite value from the F/T sensor")
        return None


def _make_filter(s: WrenchProcessing):
    if s.filter == "none":
        return None
    if s.filter == "first_order":
        return FirstOrderLowPass(s.cutoff_hz, s.dt)
    return ButterworthLowPass(s.cutoff_hz, s.dt, s.filter_order)


def _float_list(values, n: int, field: str, names: str = "") -> list:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{field}: must be {n} numbers" + (f" ({names})" if names else ""))
    return arr.tolist()


def _norm(v: list) -> float:
    x, y, z = v
    return math.sqrt(x * x + y * y + z * z)


def _clip_norm(v: list, limit: float) -> bool:
    """Scale the 3-vector v in place down to norm `limit`; True if it was longer."""
    if limit == math.inf:
        return False
    norm = _norm(v)
    if norm > limit:
        scale = limit / norm
        v[:] = [c * scale for c in v]
        return True
    return False


def _deadband(v: list, width: float) -> list:
    """The 3-vector v with its norm reduced by `width` (zero inside the band)."""
    if width <= 0.0:
        return v
    norm = _norm(v)
    scale = 0.0 if norm <= width else (1.0 - width / norm)
    return [c * scale for c in v]


def _rotation(r) -> np.ndarray:
    rot = np.asarray(r, dtype=float)
    if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-6):
        raise ValueError("rotation_base_sensor: must be a 3x3 rotation matrix")
    return rot


def _inf_if_none(x):
    return np.inf if x is None else float(x)


def _positive(x, field):
    if not (np.isfinite(x) and x > 0):
        raise ValueError(f"{field}: must be a positive number")


def _validate_tool(tool: ToolLoad) -> None:
    if not (np.isfinite(tool.mass_kg) and tool.mass_kg >= 0):
        raise ValueError("tool.mass_kg: must be >= 0")
    com = np.asarray(tool.com_sensor_m, dtype=float)
    if com.shape != (3,) or not np.isfinite(com).all():
        raise ValueError("tool.com_sensor_m: must be 3 finite numbers (m)")


def _validate(s: WrenchProcessing) -> None:
    _validate_tool(s.tool)
    _positive(s.dt, "dt")
    if s.filter not in ("none", "first_order", "butterworth"):
        raise ValueError("filter: must be 'none', 'first_order' or 'butterworth'")
    if s.on_nan not in ("raise", "flag"):
        raise ValueError("on_nan: must be 'raise' or 'flag'")
    for field in ("deadband_n", "deadband_nm"):
        if not getattr(s, field) >= 0:
            raise ValueError(f"{field}: must be >= 0")
    for field in ("saturation_n", "saturation_nm"):
        value = getattr(s, field)
        if value is not None and not value > 0:
            raise ValueError(f"{field}: must be > 0 or None")


def _replace(settings: WrenchProcessing, **changes) -> WrenchProcessing:
    import dataclasses

    return dataclasses.replace(settings, **changes)
