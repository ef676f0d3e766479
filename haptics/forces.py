"""Force/torque processing for the wrist sensor, one sample at a time (1 kHz).

Wrench layout: (fx, fy, fz, tx, ty, tz) in N and N m. The raw input is the LOAD on the sensor: the
wrench that the tool side applies to the sensor, in the sensor frame (the convention of ATI-style
sensors: a hanging tool of mass m reads m g along gravity). MuJoCo's `force`/`torque` sensors report
the opposite (what the wrist exerts on the tool); `load_from_mujoco` converts.

Per-sample work is one compiled call (numba, `haptics._wrench_kernels`, loaded when a processor or
filter is built): on 3- and 6-vectors a numpy call costs more than the arithmetic it does.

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

from .robot.rotations import rotation_rows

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
        from . import _wrench_kernels

        self.alpha = 1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt)
        self._channels = channels
        self._state = _wrench_kernels.first_order_state(float(self.alpha), channels)  # alpha, primed, y
        self._layout, self._kernel = _wrench_kernels, _wrench_kernels.filter_step
        _warm_filter(self)

    def reset(self) -> None:
        self._state[self._layout.F_DATA + 1:] = 0.0
        self._state[self._layout.F_PRIMED] = 0.0

    def step(self, x) -> np.ndarray:
        out = np.empty(self._channels)
        self._kernel(_float_array(x, self._channels, "x"), self._state, out)
        return out

    def step_floats(self, x: list) -> list:
        """`step` on a list of floats, returning a new list."""
        return self.step(x).tolist()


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
        from . import _wrench_kernels

        self.sos = signal.butter(order, cutoff_hz, btype="low", fs=1.0 / dt, output="sos")
        self._zi_unit = signal.sosfilt_zi(self.sos)  # steady state for a unit input
        self._channels = channels
        # coefficients, the unit steady state and the per-section state z0, z1 in one float64 vector
        self._state = _wrench_kernels.butterworth_state(self.sos, self._zi_unit, channels)
        self._z = _wrench_kernels.butterworth_z(self._state)  # (sections, 2, channels) view of the state
        self._layout, self._kernel = _wrench_kernels, _wrench_kernels.filter_step
        _warm_filter(self)

    def reset(self) -> None:
        self._z[...] = 0.0
        self._state[self._layout.F_PRIMED] = 0.0

    def prime(self, x) -> None:
        """Set the state to the steady state for a constant input x (no start-up transient)."""
        x = _float_array(x, self._channels, "x")
        self._z[...] = self._zi_unit[:, :, None] * x[None, None, :]
        self._state[self._layout.F_PRIMED] = 1.0

    def step(self, x) -> np.ndarray:
        out = np.empty(self._channels)
        self._kernel(_float_array(x, self._channels, "x"), self._state, out)
        return out

    def step_floats(self, x: list) -> list:
        """`step` on a list of floats, returning a new list."""
        return self.step(x).tolist()


def _warm_filter(f) -> None:
    """Compile (or load numba's disk cache) here, not on the first sample: on a copy of the state."""
    f._kernel(np.zeros(f._channels), f._state.copy(), np.empty(f._channels))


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
    """Stateful per-sample processing of the wrist F/T signal; see the module docstring.

    A sample is one compiled call (`haptics._wrench_kernels.wrench_step`) on float64 vectors bound
    here: the processor's parameters and bias, and the filter's coefficients and state."""

    def __init__(self, settings: WrenchProcessing = WrenchProcessing()):
        _validate(settings)
        from . import _wrench_kernels

        self.settings = settings
        self._gravity = np.asarray(settings.gravity_base, dtype=float)
        self._params = np.zeros(_wrench_kernels.P_SIZE)
        k = _wrench_kernels
        self._bias = self._params[k.P_BIAS:k.P_BIAS + 6]  # views into the kernel's parameters
        self._weight_base = self._params[k.P_WEIGHT:k.P_WEIGHT + 3]
        self._com = self._params[k.P_COM:k.P_COM + 3]
        self._params[k.P_SAT:k.P_SAT + 2] = _inf_if_none(settings.saturation_n), _inf_if_none(settings.saturation_nm)
        self._params[k.P_DEADBAND:k.P_DEADBAND + 2] = float(settings.deadband_n), float(settings.deadband_nm)
        self._filter = _make_filter(settings)
        self._filter_state = k.no_filter_state() if self._filter is None else self._filter._state
        self._set_tool_constants()
        self._kernel, self._quat_kernel, self._rot = k.wrench_step, k.wrench_step_quat, np.empty((3, 3))
        k.warm(self._params, self._filter_state)  # compile (or load the disk cache) here, not on the first tick
        self.fault_count = 0
        self.faulted = False  # the last sample was unusable (NaN/inf); read it in "flag" mode
        self.saturated = False
        self.last_fault = ""

    def _set_tool_constants(self) -> None:
        self._weight_base[:] = self.settings.tool.mass_kg * self._gravity
        self._com[:] = [float(c) for c in self.settings.tool.com_sensor_m]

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
        self._bias[:] = np.array(raw) - self.settings.tool.wrench_sensor(rot, self._gravity)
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
        sensor's orientation in the base frame (3, 3). Returns a new array."""
        raw = np.asarray(raw_load, dtype=float)
        if raw.shape != (6,):
            raise ValueError("raw_load: must be 6 numbers (fx, fy, fz, tx, ty, tz)")
        rot = np.asarray(rotation_base_sensor, dtype=float)
        if rot.shape != (3, 3):
            return self._step_bad_rotation(raw_load, rot)
        out = np.empty(6)
        return self._result(self._kernel(raw, rot, self._params, self._filter_state, out), out)

    def step_quat(self, raw_load, sensor_quat) -> np.ndarray:
        """`step` with the sensor's orientation in the base frame as its quaternion wxyz (normalised
        first; the rotation as `haptics.robot.rotations.rotation_rows` makes it), in the same
        compiled call. A zero quaternion raises as `rotation_rows` does; a NaN one is not checked
        (it makes the wrench NaN)."""
        q = np.asarray(sensor_quat, dtype=float)
        if q.shape != (4,):
            return self.step(raw_load, rotation_rows(q))  # (raises rotation_rows's error)
        raw = np.asarray(raw_load, dtype=float)
        if raw.shape != (6,):
            raise ValueError("raw_load: must be 6 numbers (fx, fy, fz, tx, ty, tz)")
        out = np.empty(6)
        code = self._quat_kernel(raw, q, self._params, self._filter_state, self._rot, out)
        if code == -2:
            rotation_rows(q)  # raises its ZeroDivisionError, as the rotation of a zero quaternion does
        return self._result(code, out)

    def _result(self, code: int, out: np.ndarray) -> np.ndarray:
        """The step's wrench from the kernel's code: a NaN sample counted and zeros, else out."""
        if code < 0:
            self._fault()
            return np.zeros(6)
        self.faulted = False
        self.saturated = code == 1
        return out

    def _step_bad_rotation(self, raw_load, rot: np.ndarray):
        """A rotation that is not 3x3: the checks in the order `step` makes them (a NaN sample
        first), then the ValueError of unpacking it into rows."""
        if self._checked(raw_load) is None:
            return np.zeros(6)
        (_, _, _), (_, _, _), (_, _, _) = rot.tolist()
        raise ValueError("rotation_base_sensor: must be a 3x3 matrix")

    def _checked(self, raw_load) -> list | None:
        """The sample as 6 floats, or None for a NaN/infinite one (counted; raises if so set)."""
        raw = _float_list(raw_load, 6, "raw_load", "fx, fy, fz, tx, ty, tz")
        self.faulted = not all(map(math.isfinite, raw))
        if not self.faulted:
            return raw
        self._fault()
        return None

    def _fault(self) -> None:
        """A NaN/infinite sample: counted, flagged, raised if so set."""
        self.faulted = True
        self.fault_count += 1
        self.last_fault = "nan"
        if self.settings.on_nan == "raise":
            raise SensorFault("raw_load: NaN or infinite value from the F/T sensor")


def _make_filter(s: WrenchProcessing):
    if s.filter == "none":
        return None
    if s.filter == "first_order":
        return FirstOrderLowPass(s.cutoff_hz, s.dt)
    return ButterworthLowPass(s.cutoff_hz, s.dt, s.filter_order)


def _float_array(values, n: int, field: str, names: str = "") -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f"{field}: must be {n} numbers" + (f" ({names})" if names else ""))
    return arr


def _float_list(values, n: int, field: str, names: str = "") -> list:
    return _float_array(values, n, field, names).tolist()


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
