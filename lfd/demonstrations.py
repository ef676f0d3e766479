"""Demonstrations: named, timed signals; spline resampling; filtered derivatives; stacking.

A `Demonstration` holds named `Signal`s (time (N,), values (N, width), unit). Signals may have
their own clocks (a 1 kHz force sensor next to a 30 Hz tracker). As in the thesis (appendix D),
each demonstration is resampled to a fixed number of samples with a cubic spline before its signals
are stacked into the (N, D) data matrix that the GMM learns, in the column order of a
`SignalMapping` (inputs first, then outputs).

Column names: a scalar signal is its own column (`patient.velocity`); a vector signal `name` of
width w gives columns `name[0]` .. `name[w-1]`. `name.dot` is the filtered time derivative of
`name` when the demonstration has no signal of that name (`robot.position.dot[1]`).

The two demonstration modes of the thesis:
- simultaneous (ch. 3, 6): therapist and patient perform together; `simultaneous` stacks all
  demonstrations into one data matrix.
- consecutive (ch. 5): assisted demonstrations (therapist + patient) and unassisted ones (patient
  alone) give the performance differential; `consecutive` returns both position/force sets and the
  goal point (mean of the assisted endpoints) for `ImpedanceModel.fit`.

Files (`read_demonstration`, `write_demonstration`), units converted to SI on reading:
- CSV: one header row of column names, each `NAME` or `NAME (UNIT)`, one of which is `time` (s or
  ms); then one row of numbers per sample. Columns `NAME[0]`, `NAME[1]`, ... form one vector
  signal `NAME`. Example: `time (s),patient.position[0] (mm),patient.position[1] (mm),force (N)`.
- NPZ (loaded with allow_pickle=False): an array `time` (N,), one array per signal (N,) or (N, w),
  and optionally a string scalar `unit:NAME` per signal.
Known units (mm, cm, ms, mm/s, mm/s^2, N/mm, N*s/mm, kN, deg, deg/s) are converted to SI. SI units
(m, s, kg, N, rad, Hz and products/quotients/powers of them such as N/m, N*s/m, m/s^2) and an empty
unit (dimensionless) are kept; any other unit is rejected, so a model never mixes unknown scales.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from lfd.errors import LfdInputError

# unit -> (factor to SI, SI unit)
UNIT_TO_SI = {
    "mm": (1e-3, "m"), "cm": (1e-2, "m"), "ms": (1e-3, "s"),
    "mm/s": (1e-3, "m/s"), "mm/s^2": (1e-3, "m/s^2"), "N/mm": (1e3, "N/m"), "N*s/mm": (1e3, "N*s/m"),
    "kN": (1e3, "N"), "deg": (math.pi / 180, "rad"), "deg/s": (math.pi / 180, "rad/s"),
}
DEFAULT_CUTOFF_HZ = 10.0  # human arm movement lies well below this; tremor and sensor noise above
SI_UNIT_TOKENS = frozenset({"m", "s", "kg", "N", "rad", "Hz", "J", "W", "Pa", "A", "V", "1"})
_UNIT_TOKEN = re.compile(r"^(?P<token>[A-Za-z1]+)(\^-?\d+)?$")
_COLUMN = re.compile(r"^(?P<name>[^\[\]]+?)(\[(?P<index>\d+)\])?$")


def is_si_unit(unit: str) -> bool:
    """True for "" (dimensionless) and SI units built from SI_UNIT_TOKENS with *, / and ^n."""
    if unit == "":
        return True
    return all((m := _UNIT_TOKEN.match(token)) and m["token"] in SI_UNIT_TOKENS
               for token in re.split(r"[*/]", unit))


def to_si(values: np.ndarray, unit: str) -> tuple[np.ndarray, str]:
    """Convert values given in `unit` to SI; raises LfdInputError for a unit it does not know."""
    if unit in UNIT_TO_SI:
        factor, si_unit = UNIT_TO_SI[unit]
        return values * factor, si_unit
    if not is_si_unit(unit):
        raise LfdInputError(f"unit {unit!r}: not known; use SI (m, s, kg, N, rad, or compounds such as N/m, "
                            f"m/s^2) or one of {', '.join(UNIT_TO_SI)}")
    return values, unit


def derivative_unit(unit: str) -> str:
    return f"{unit}/s" if unit else "1/s"


@dataclass(frozen=True, eq=False)
class Signal:
    """One timed signal: time (N,) strictly increasing in s, values (N, width), unit (SI)."""

    time: np.ndarray
    values: np.ndarray
    unit: str = ""

    def __post_init__(self):
        time = np.asarray(self.time, dtype=np.float64)
        values = np.asarray(self.values, dtype=np.float64)
        if values.ndim == 1:
            values = values[:, None]
        if time.ndim != 1 or time.shape[0] < 2:
            raise LfdInputError(f"time: must be 1-D with at least 2 samples, got shape {time.shape}")
        if values.ndim != 2 or values.shape[0] != time.shape[0]:
            raise LfdInputError(f"values: must have {time.shape[0]} rows to match time, got shape {values.shape}")
        if not (np.all(np.isfinite(time)) and np.all(np.isfinite(values))):
            raise LfdInputError("values: must be finite (found NaN or inf)")
        if np.any(np.diff(time) <= 0):
            raise LfdInputError("time: must be strictly increasing")
        time.flags.writeable = False
        values.flags.writeable = False
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "values", values)

    @property
    def width(self) -> int:
        return self.values.shape[1]


class Demonstration:
    """Named signals of one demonstration (immutable). `label` names its behaviour or case."""

    def __init__(self, signals: Mapping[str, Signal], label: str = "", source: str = ""):
        if not signals:
            raise LfdInputError("signals: a demonstration needs at least one signal")
        for name, signal in signals.items():
            if not isinstance(signal, Signal):
                raise LfdInputError(f"signals.{name}: must be an lfd.Signal")
        self._signals = dict(signals)
        self.label = label
        self.source = source

    @classmethod
    def from_arrays(cls, time, signals: Mapping[str, np.ndarray], units: Mapping[str, str] | None = None,
                    label: str = "", source: str = "") -> "Demonstration":
        """Signals sharing one clock: time (N,), each value array (N,) or (N, width), units in SI."""
        units = units or {}
        built = {}
        for name, values in signals.items():
            try:
                built[name] = Signal(time, values, units.get(name, ""))
            except LfdInputError as exc:
                raise LfdInputError(f"signals.{name}.{exc}") from None
        return cls(built, label=label, source=source)

    @property
    def names(self) -> list[str]:
        return list(self._signals)

    def __contains__(self, name: str) -> bool:
        return name in self._signals

    def __getitem__(self, name: str) -> Signal:
        if name not in self._signals:
            where = f"{self.source}: " if self.source else ""
            raise LfdInputError(f"{where}signal {name!r}: not in the demonstration (has {', '.join(self.names)})")
        return self._signals[name]

    def span(self) -> tuple[float, float]:
        """The time interval covered by every signal."""
        start = max(s.time[0] for s in self._signals.values())
        end = min(s.time[-1] for s in self._signals.values())
        if end <= start:
            raise LfdInputError(f"{self.source or 'demonstration'}: its signals share no common time interval")
        return start, end

    def resample(self, n_samples: int) -> "Demonstration":
        """Every signal on n_samples evenly spaced times over the common span, by cubic spline."""
        if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 2:
            raise LfdInputError(f"n_samples: must be an integer >= 2, got {n_samples!r}")
        from scipy.interpolate import CubicSpline  # scipy on first use: reading units stays cheap

        start, end = self.span()
        grid = np.linspace(start, end, int(n_samples))
        signals = {name: Signal(grid, CubicSpline(s.time, s.values, axis=0)(grid), s.unit)
                   for name, s in self._signals.items()}
        return Demonstration(signals, self.label, self.source)

    def with_signal(self, name: str, signal: Signal) -> "Demonstration":
        return Demonstration({**self._signals, name: signal}, self.label, self.source)

    def with_derivative(self, name: str, as_name: str | None = None,
                        cutoff_hz: float | None = DEFAULT_CUTOFF_HZ) -> "Demonstration":
        """Add the low-pass filtered time derivative of `name` (default name `name.dot`)."""
        signal = self[name]
        rate = filtered_derivative(signal.time, signal.values, cutoff_hz)
        return self.with_signal(as_name or f"{name}.dot", Signal(signal.time, rate, derivative_unit(signal.unit)))

    def resolve(self, spec: str) -> tuple[np.ndarray, np.ndarray, str]:
        """(time, values (N, w), unit) for a column spec `name`, `name[i]`, `name.dot`, `name.dot[i]`."""
        match = _COLUMN.match(spec.strip())
        if not match:
            raise LfdInputError(f"signal {spec!r}: must look like NAME or NAME[INDEX]")
        name, index = match["name"], match["index"]
        demo = self
        if name not in self._signals and name.endswith(".dot") and name[:-4] in self._signals:
            demo = self.with_derivative(name[:-4], as_name=name)
        if name not in demo:
            where = f"{self.source}: " if self.source else ""
            raise LfdInputError(f"{where}signal {spec.strip()!r}: not in the demonstration (has {', '.join(self.names)})")
        signal = demo[name]
        values = signal.values
        if index is not None:
            i = int(index)
            if i >= signal.width:
                raise LfdInputError(f"signal {spec!r}: index {i} out of range (width {signal.width})")
            values = values[:, i:i + 1]
        return signal.time, values, signal.unit


def filtered_derivative(time: np.ndarray, values: np.ndarray, cutoff_hz: float | None = DEFAULT_CUTOFF_HZ) -> np.ndarray:
    """d/dt of values (N, w) after a zero-phase 2nd-order Butterworth low-pass at cutoff_hz.

    Samples are put on a uniform grid for the filter and mapped back to `time`; cutoff_hz=None
    (or a cutoff at or above 0.8 x Nyquist) differentiates without filtering.
    """
    from scipy.interpolate import CubicSpline
    from scipy.signal import butter, filtfilt

    time = np.asarray(time, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64).reshape(time.shape[0], -1)
    grid = np.linspace(time[0], time[-1], time.shape[0])
    uniform = CubicSpline(time, values, axis=0)(grid) if not np.allclose(time, grid) else values
    dt = grid[1] - grid[0]
    nyquist = 0.5 / dt
    if cutoff_hz is not None and cutoff_hz <= 0:
        raise LfdInputError(f"cutoff_hz: must be > 0, got {cutoff_hz}")
    if cutoff_hz is not None and cutoff_hz < 0.8 * nyquist and time.shape[0] > 15:
        b, a = butter(2, cutoff_hz / nyquist)
        uniform = filtfilt(b, a, uniform, axis=0)
    rate = np.gradient(uniform, dt, axis=0)
    if uniform is values:
        return rate
    return CubicSpline(grid, rate, axis=0)(time)


@dataclass(frozen=True)
class SignalMapping:
    """Which named columns are GMM inputs and outputs, with their SI units.

    The data matrix has the columns `inputs` then `outputs`; `input_indices` and `output_indices`
    are the GMR index sets.
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    units: tuple[str, ...]  # one per column, in column order

    def __post_init__(self):
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "outputs", tuple(self.outputs))
        object.__setattr__(self, "units", tuple(self.units))
        if not self.inputs:
            raise LfdInputError("signals.inputs: must name at least one column")
        if not self.outputs:
            raise LfdInputError("signals.outputs: must name at least one column")
        columns = self.columns
        if len(set(columns)) != len(columns):
            raise LfdInputError(f"signals: columns must be distinct, got {list(columns)}")
        if len(self.units) != len(columns):
            raise LfdInputError(f"signals.units: need one unit per column ({len(columns)}), got {len(self.units)}")

    @property
    def columns(self) -> tuple[str, ...]:
        return self.inputs + self.outputs

    @property
    def input_indices(self) -> list[int]:
        return list(range(len(self.inputs)))

    @property
    def output_indices(self) -> list[int]:
        return list(range(len(self.inputs), len(self.columns)))

    def unit_of(self, column: str) -> str:
        return self.units[self.columns.index(column)]

    @classmethod
    def from_specs(cls, demonstration: Demonstration, inputs: Sequence[str], outputs: Sequence[str]) -> "SignalMapping":
        """Expand signal specs (vector signals -> one column per component) using a demonstration."""
        expanded, units = [], []
        for role, specs in (("inputs", inputs), ("outputs", outputs)):
            columns = []
            for spec in specs:
                _, values, unit = demonstration.resolve(spec)
                names = [spec] if values.shape[1] == 1 else [f"{spec}[{i}]" for i in range(values.shape[1])]
                columns += names
                units += [unit] * len(names)
            expanded.append(tuple(columns))
        return cls(expanded[0], expanded[1], tuple(units))

    def matrix(self, demonstration: Demonstration) -> np.ndarray:
        """The (N, D) matrix of one demonstration whose signals share a clock (e.g. resampled)."""
        blocks, clock = [], None
        for column in self.columns:
            time, values, unit = demonstration.resolve(column)
            if values.shape[1] != 1:
                raise LfdInputError(f"signal {column!r}: a mapping column must be scalar")
            if unit != self.unit_of(column):
                where = f"{demonstration.source}: " if demonstration.source else ""
                raise LfdInputError(f"{where}signal {column!r}: unit {unit!r} differs from the other "
                                    f"demonstrations' {self.unit_of(column)!r}")
            if clock is None:
                clock = time
            elif time.shape != clock.shape or not np.allclose(time, clock):
                raise LfdInputError(f"signal {column!r}: not on the common clock; resample the demonstration first")
            blocks.append(values)
        return np.hstack(blocks)


def with_derivatives(demonstration: Demonstration, columns: Iterable[str]) -> Demonstration:
    """Add the `NAME.dot` signals that `columns` need, differentiating at the recorded rate."""
    for column in columns:
        match = _COLUMN.match(column.strip())
        name = match["name"] if match else column
        if name not in demonstration and name.endswith(".dot") and name[:-4] in demonstration:
            demonstration = demonstration.with_derivative(name[:-4], as_name=name)
    return demonstration


def stack(demonstrations: Iterable[Demonstration], mapping: SignalMapping, n_samples: int | None = 100) -> np.ndarray:
    """Resample every demonstration to n_samples (None: use as is) and stack their matrices (sum N, D).

    Derivatives are taken before resampling, on the signals as recorded."""
    blocks = []
    for demo in demonstrations:
        demo = with_derivatives(demo, mapping.columns)
        blocks.append(mapping.matrix(demo.resample(n_samples) if n_samples else demo))
    if not blocks:
        raise LfdInputError("demonstrations: need at least one")
    return np.vstack(blocks)


def simultaneous(demonstrations: Sequence[Demonstration], inputs: Sequence[str], outputs: Sequence[str],
                 *, n_samples: int = 100) -> tuple[np.ndarray, SignalMapping]:
    """Therapist and patient together (thesis ch. 3, 6): one data matrix from all demonstrations."""
    if not demonstrations:
        raise LfdInputError("demonstrations: need at least one")
    mapping = SignalMapping.from_specs(demonstrations[0], inputs, outputs)
    return stack(demonstrations, mapping, n_samples), mapping


@dataclass(frozen=True, eq=False)
class PerformanceDifferential:
    """Consecutive demonstrations (thesis ch. 5): positions X and forces F, assisted and not.

    goal is the mean of the assisted demonstrations' final positions (appendix D.2, xEndAve);
    mapping names the position columns (inputs) and force columns (outputs) with their units.
    """

    goal: np.ndarray
    assisted: tuple[np.ndarray, np.ndarray]
    unassisted: tuple[np.ndarray, np.ndarray]
    mapping: SignalMapping | None = None

    @property
    def positions(self) -> np.ndarray:
        """All positions, assisted and unassisted, for fitting the trajectory GMM."""
        return np.vstack([self.assisted[0], self.unassisted[0]])


def consecutive(assisted: Sequence[Demonstration], unassisted: Sequence[Demonstration], *,
                position: str, force: str, n_samples: int = 100) -> PerformanceDifferential:
    """Assisted (therapist + patient) and unassisted (patient alone) demonstrations -> differential.

    position and force are signal specs of equal width (e.g. `robot.position` and `sensor.force`,
    or `robot.position[1]` and `sensor.force[1]` for one axis); every demonstration is resampled to
    n_samples and must give both in the units of the first assisted one."""
    if not assisted or not unassisted:
        raise LfdInputError("consecutive: needs at least one assisted and one unassisted demonstration")
    mapping = SignalMapping.from_specs(assisted[0], [position], [force])
    width = len(mapping.inputs)
    if len(mapping.outputs) != width:
        raise LfdInputError(f"{assisted[0].source or 'assisted[0]'}: {position!r} ({width} columns) and "
                            f"{force!r} ({len(mapping.outputs)} columns) must have the same width")

    def positions_forces(demos):
        blocks = [stack([demo], mapping, n_samples) for demo in demos]
        data = np.vstack(blocks)
        ends = [block[-1, :width] for block in blocks]
        return data[:, :width], data[:, width:], np.mean(ends, axis=0)

    xa, fa, goal = positions_forces(assisted)
    xn, fn, _ = positions_forces(unassisted)
    return PerformanceDifferential(goal, (xa, fa), (xn, fn), mapping)


# --- files -------------------------------------------------------------------------------------

_HEADER = re.compile(r"^\s*(?P<column>[^()]+?)\s*(\((?P<unit>[^()]*)\))?\s*$")


def read_demonstration(path: str | Path, label: str = "") -> Demonstration:
    """Read a demonstration or recording from CSV or NPZ (format in the module docstring)."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        return _read_npz(path, label)
    if path.suffix.lower() == ".csv":
        return _read_csv(path, label)
    raise LfdInputError(f"{path}: unsupported file type {path.suffix!r} (use .csv or .npz)")


def _read_csv(path: Path, label: str) -> Demonstration:
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:  # -sig: spreadsheets write a BOM
            rows = list(csv.reader(handle))
    except UnicodeDecodeError:
        raise LfdInputError(f"{path}: not a UTF-8 text CSV file") from None
    except csv.Error as exc:
        raise LfdInputError(f"{path}: not a readable CSV file ({exc})") from None
    rows = [r for r in rows if r and any(cell.strip() for cell in r)]
    if not rows:
        raise LfdInputError(f"{path}: empty file (needs a header row with a 'time' column)")
    header = []
    for j, cell in enumerate(rows[0]):
        match = _HEADER.match(cell)
        if not match:
            raise LfdInputError(f"{path}: header column {j + 1} {cell!r}: must be NAME or NAME (UNIT)")
        header.append((match["column"], (match["unit"] or "").strip()))
    names = [c for c, _ in header]
    if "time" not in names:
        raise LfdInputError(f"{path}: header: needs a 'time' column (got {', '.join(names)})")
    if len(set(names)) != len(names):
        raise LfdInputError(f"{path}: header: column names must be distinct")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise LfdInputError(f"{path}: line {i}: has {len(row)} fields, header has {len(header)}")
        for j, cell in enumerate(row):
            try:
                data[i - 2, j] = float(cell)
            except ValueError:
                raise LfdInputError(f"{path}: line {i}, column {names[j]!r}: {cell!r} is not a number") from None
    return _from_columns(path, header, data, label)


def _from_columns(path: Path, header: list[tuple[str, str]], data: np.ndarray, label: str) -> Demonstration:
    if data.shape[0] < 2:
        raise LfdInputError(f"{path}: needs at least 2 samples, got {data.shape[0]}")
    if not np.all(np.isfinite(data)):
        row, column = (int(i) for i in np.argwhere(~np.isfinite(data))[0])
        raise LfdInputError(f"{path}: sample {row + 1}, column {header[column][0]!r}: must be finite, "
                            f"got {data[row, column]}")
    groups: dict[str, list[tuple[int, int, str]]] = {}
    time = None
    for j, (column, unit) in enumerate(header):
        if column == "time":
            time, time_unit = _convert(path, column, data[:, j], unit or "s")
            if time_unit != "s":
                raise LfdInputError(f"{path}: column 'time': unit must be s or ms, got {unit!r}")
            continue
        match = _COLUMN.match(column)
        if not match:
            raise LfdInputError(f"{path}: header column {j + 1} {column!r}: must be NAME or NAME[INDEX]")
        name, index = match["name"], int(match["index"]) if match["index"] is not None else None
        groups.setdefault(name, []).append((-1 if index is None else index, j, unit))
    if np.any(np.diff(time) <= 0):
        raise LfdInputError(f"{path}: column 'time': must be strictly increasing")
    if not groups:
        raise LfdInputError(f"{path}: needs at least one signal column besides 'time'")
    signals = {}
    for name, parts in groups.items():
        parts.sort()
        indices = [p[0] for p in parts]
        if indices != [-1] and indices != list(range(len(parts))):
            raise LfdInputError(f"{path}: signal {name!r}: columns must be {name} or {name}[0]..{name}[n-1], got indices {indices}")
        if len({p[2] for p in parts}) != 1:
            raise LfdInputError(f"{path}: signal {name!r}: all its columns must share one unit")
        values, unit = _convert(path, name, data[:, [p[1] for p in parts]], parts[0][2])
        signals[name] = Signal(time, values, unit)
    return Demonstration(signals, label=label, source=str(path))


def _convert(path: Path, column: str, values: np.ndarray, unit: str) -> tuple[np.ndarray, str]:
    try:
        return to_si(values, unit)
    except LfdInputError as exc:
        raise LfdInputError(f"{path}: column {column!r}: {exc}") from None


def _read_npz(path: Path, label: str) -> Demonstration:
    try:
        archive = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise LfdInputError(f"{path}: not a readable npz archive ({exc})") from None
    with archive:
        keys = list(archive.keys())
        if "time" not in keys:
            raise LfdInputError(f"{path}: needs an array named 'time'")
        try:
            arrays = {k: archive[k] for k in keys}
        except ValueError as exc:  # object arrays need pickle, which we refuse
            raise LfdInputError(f"{path}: arrays must be numeric or strings, not objects ({exc})") from None
    units = {}
    for key in [k for k in keys if k.startswith("unit:")]:
        unit = arrays.pop(key)
        if unit.dtype.kind != "U" or unit.ndim != 0:
            raise LfdInputError(f"{path}: {key}: must be a string scalar")
        units[key[5:]] = str(unit)
    time = arrays.pop("time")
    if time.ndim != 1 or time.dtype.kind not in "fiu":
        raise LfdInputError(f"{path}: time: must be a 1-D numeric array")
    time, time_unit = _convert(path, "time", time.astype(np.float64), units.pop("time", "s"))
    if time_unit != "s":
        raise LfdInputError(f"{path}: time: unit must be s or ms, got {time_unit!r}")
    if not arrays:
        raise LfdInputError(f"{path}: needs at least one signal array besides 'time'")
    signals = {}
    for name, values in arrays.items():
        if values.dtype.kind not in "fiu":
            raise LfdInputError(f"{path}: {name}: must be numeric")
        values, unit = _convert(path, name, values.astype(np.float64), units.get(name, ""))
        try:
            signals[name] = Signal(time, values, unit)
        except LfdInputError as exc:
            raise LfdInputError(f"{path}: {name}.{exc}") from None
    return Demonstration(signals, label=label, source=str(path))


def write_demonstration(path: str | Path, demonstration: Demonstration) -> None:
    """Write a demonstration whose signals share one clock as CSV (SI units in the header)."""
    path = Path(path)
    names = demonstration.names
    clock = demonstration[names[0]].time
    header, blocks = ["time (s)"], [clock[:, None]]
    for name in names:
        signal = demonstration[name]
        if signal.time.shape != clock.shape or not np.allclose(signal.time, clock):
            raise LfdInputError(f"signal {name!r}: CSV needs one clock; resample the demonstration first")
        suffix = f" ({signal.unit})" if signal.unit else ""
        cols = [name] if signal.width == 1 else [f"{name}[{i}]" for i in range(signal.width)]
        header += [c + suffix for c in cols]
        blocks.append(signal.values)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(np.hstack(blocks).tolist())
