"""Admittance control: wrench in, motion command out, per axis M x'' + B x' + K x = f.

Six decoupled axes (x, y, z, rx, ry, rz) in SI units (kg / kg m^2, N s/m / N m s/rad, N/m / N m/rad).
Each axis is a continuous linear system discretised exactly for a zero-order-hold input
(scipy.signal.cont2discrete at construction); a step is one small matrix-vector update (one
compiled call, `haptics._admittance_kernels`), and the outputs at the sample instants equal the
continuous solution for a piecewise-constant wrench.

output="position": the commanded displacement x (thesis ch. 5: G(s) = 1/(L s^2 + P s + G)).
output="velocity": the commanded velocity x' (thesis ch. 7: V = W/(M s + B)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.linalg import block_diag

AXES = ("x", "y", "z", "rx", "ry", "rz")
N_AXES = 6


@dataclass(frozen=True)
class AdmittanceParams:
    """A named set of admittance parameters (SI) with the thesis source it comes from."""

    mass: tuple[float, ...]
    damping: tuple[float, ...]
    stiffness: tuple[float, ...] | None
    output: str
    axes: tuple[bool, ...]
    source: str


_MM = 1e-3  # thesis N/mm and N s/mm -> N/m and N s/m: divide by 1e-3

ADMITTANCE_PRESETS: dict[str, AdmittanceParams] = {
    # Ch. 5 (drawer, kinesthetic teaching): Lambda = 0, Psi = 5 N s/mm, Gamma = 0.1 N/mm, position
    # output, translations only (the thesis uses no rotational admittance; rotations are blocked).
    "ch5_drawer": AdmittanceParams(
        mass=(0.0,) * 6,
        damping=(5.0 / _MM,) * 3 + (5.0,) * 3,
        stiffness=(0.1 / _MM,) * 3 + (1.0,) * 3,
        output="position",
        axes=(True, True, True, False, False, False),
        source="thesis ch. 5: Lambda=0, Psi=5 N s/mm, Gamma=0.1 N/mm; rotational values ours (axes blocked)",
    ),
    # Ch. 7 (painting wall, FCE): V = W/(M s + B), no stiffness; rotation about two axes blocked
    # (small g_beta, g_gamma). The thesis gives no numbers for M and B: these are OUR choices for a
    # heavy but movable feel (time constant M/B = 0.1 s).
    "ch7_painting": AdmittanceParams(
        mass=(8.0,) * 3 + (0.4,) * 3,
        damping=(80.0,) * 3 + (4.0,) * 3,
        stiffness=None,
        output="velocity",
        axes=(True, True, True, True, False, False),
        source="thesis ch. 7 structure (V = W/(Ms+B), rotations ry, rz blocked); M and B values are ours",
    ),
}


class Admittance:
    """Six-axis admittance with exact ZOH discretisation.

    mass, damping, stiffness: scalars or shape (6,); stiffness None means 0. Per axis, mass > 0
    gives a second-order axis, mass = 0 with damping > 0 a first-order one, and mass = damping = 0
    a pure spring (position output only, stiffness > 0). axes: boolean mask (6,) of axes that may
    move; a blocked axis ignores its input and commands 0.
    """

    def __init__(self, mass, damping, stiffness=None, dt: float = 0.001, output: str = "velocity", axes=None):
        if output not in ("velocity", "position"):
            raise ValueError("output: must be 'velocity' or 'position'")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError("dt: must be a positive number of seconds")
        self.dt = float(dt)
        self.output = output
        self._mask = _mask(axes)
        self._realize(_per_axis(mass, "mass"), _per_axis(damping, "damping"),
                      _per_axis(0.0 if stiffness is None else stiffness, "stiffness"))
        # One buffer: the state x then the held (masked) wrench w, so a step is one matrix-vector
        # product [x'; y] = [[Ad, Bd], [C, D]] [x; w].
        self._xw = np.zeros(self._ad.shape[0] + N_AXES)
        from . import _admittance_kernels  # the step, compiled (numba); loaded here, not on import

        self._kernel = _admittance_kernels.admittance_step
        self._not_finite, self._not_six = _admittance_kernels.NOT_FINITE, _admittance_kernels.NOT_SIX
        _admittance_kernels.warm(self._xw, self._step_matrix, self._mask)  # compile here, not on the first tick

    @classmethod
    def from_preset(cls, name: str, dt: float = 0.001) -> "Admittance":
        """An admittance from `ADMITTANCE_PRESETS` ("ch5_drawer", "ch7_painting")."""
        if name not in ADMITTANCE_PRESETS:
            raise ValueError(f"preset: must be one of {', '.join(ADMITTANCE_PRESETS)}")
        p = ADMITTANCE_PRESETS[name]
        return cls(p.mass, p.damping, p.stiffness, dt=dt, output=p.output, axes=p.axes)

    @property
    def mass(self) -> np.ndarray:
        return self._m.copy()

    @property
    def damping(self) -> np.ndarray:
        return self._b.copy()

    @property
    def stiffness(self) -> np.ndarray:
        return self._k.copy()

    @property
    def axes(self) -> np.ndarray:
        return self._mask > 0

    def reset(self) -> None:
        """Back to rest: zero displacement and velocity on every axis."""
        self._xw[:] = 0.0

    def step(self, wrench) -> np.ndarray:
        """The command (6,) for this sample's wrench (6,), which is held until the next step.
        A wrench of another shape, or with NaN/inf (on any axis, blocked or not), raises ValueError
        and leaves the state as it was. Returns a new array."""
        out = np.empty(N_AXES)
        try:  # as it is: the kernel's signature takes any 1-D float64 array, and nothing else
            code = self._kernel(wrench, self._xw, self._step_matrix, self._mask, out)
        except TypeError:  # other sequences of numbers: as a float64 array
            w = np.asarray(wrench, dtype=float)
            code = self._kernel(w, self._xw, self._step_matrix, self._mask, out) if w.ndim == 1 else self._not_six
        if code == self._not_six:
            raise ValueError(f"wrench: must be 6 numbers (fx, fy, fz, tx, ty, tz), got shape {np.shape(wrench)}")
        if code == self._not_finite:
            raise ValueError("wrench: NaN or infinite value; the admittance keeps its state")
        return out

    @property
    def _x(self) -> np.ndarray:
        """The state vector (a view into the step buffer)."""
        return self._xw[:self._n_states]

    @_x.setter
    def _x(self, state: np.ndarray) -> None:
        self._xw = np.concatenate([state, self._last_wrench])

    @property
    def _last_wrench(self) -> np.ndarray:
        """The masked wrench of the last step (zeros before the first): the buffer's last 6 entries,
        whatever the state size (which `set_gains` may change before the state is rewritten)."""
        return self._xw[-N_AXES:]

    def set_gains(self, mass=None, damping=None, stiffness=None) -> None:
        """Change gains without a bump: each axis's displacement and velocity carry over to the new
        realisation, so the command continues from its current value (for axes whose new output
        has no direct feed-through of the wrench, i.e. all but first-order velocity output)."""
        physical = self._physical_state()
        self._realize(self._m if mass is None else _per_axis(mass, "mass"),
                      self._b if damping is None else _per_axis(damping, "damping"),
                      self._k if stiffness is None else _per_axis(stiffness, "stiffness"))
        self._x = self._state_from_physical(physical)

    def set_axes(self, axes) -> None:
        """Change which axes may move; newly blocked axes are brought to rest."""
        mask = _mask(axes)
        physical = self._physical_state()
        physical[mask == 0] = 0.0
        self._mask = mask
        self._x = self._state_from_physical(physical)

    # -- realisation ---------------------------------------------------------------------------
    def _realize(self, m: np.ndarray, b: np.ndarray, k: np.ndarray) -> None:
        blocks = [_axis_system(mi, bi, ki, self.output, AXES[i]) for i, (mi, bi, ki) in enumerate(zip(m, b, k))]
        ads, bds, cs, ds, self._layout = [], [], [], [], []
        offset = 0
        for a, bb, c, d, states in blocks:
            n = a.shape[0]
            if n:
                ad, bd, *_ = signal.cont2discrete((a, bb, c, d), self.dt, method="zoh")
            else:
                ad, bd = np.zeros((0, 0)), np.zeros((0, 1))
            ads.append(ad)
            bds.append(bd)
            cs.append(c)
            ds.append(float(d[0, 0]))
            self._layout.append({name: offset + j for j, name in enumerate(states)})
            offset += n
        self._ad = block_diag(*ads) if offset else np.zeros((0, 0))
        self._bd = _stack_columns(bds, offset)
        self._c = _stack_rows(cs, offset)
        self._d = np.array(ds)
        self._m, self._b, self._k = m.copy(), b.copy(), k.copy()
        self._n_states = offset
        self._step_matrix = np.zeros((offset + N_AXES, offset + N_AXES))
        self._step_matrix[:offset, :offset], self._step_matrix[:offset, offset:] = self._ad, self._bd
        self._step_matrix[offset:, :offset], self._step_matrix[offset:, offset:] = self._c, np.diag(self._d)

    def _physical_state(self) -> np.ndarray:
        """Per axis (displacement, velocity), from whichever states the realisation has."""
        out = np.zeros((N_AXES, 2))
        w = self._last_wrench
        for i, layout in enumerate(self._layout):
            x = self._x[layout["x"]] if "x" in layout else 0.0
            if "v" in layout:
                v = self._x[layout["v"]]
            elif "x" in layout:  # first order: v = (f - K x) / B
                v = (w[i] - self._k[i] * x) / self._b[i]
            else:
                v = w[i] / self._b[i] if self._b[i] > 0 else 0.0
            if "x" not in layout and self.output == "position" and self._k[i] > 0:
                x = w[i] / self._k[i]
            out[i] = x, v
        return out

    def _state_from_physical(self, physical: np.ndarray) -> np.ndarray:
        state = np.zeros(self._ad.shape[0])
        for (x, v), layout in zip(physical, self._layout):
            if "x" in layout:
                state[layout["x"]] = x
            if "v" in layout:
                state[layout["v"]] = v
        return state


def _axis_system(m: float, b: float, k: float, output: str, axis: str):
    """(A, B, C, D, state names) of M x'' + B x' + K x = f with the requested output."""
    if m < 0 or b < 0 or k < 0:
        raise ValueError(f"axis {axis}: mass, damping and stiffness must be >= 0")
    wants_x = output == "position" or k > 0
    if m > 0:
        if wants_x:
            a = np.array([[0.0, 1.0], [-k / m, -b / m]])
            bb = np.array([[0.0], [1.0 / m]])
            c = np.array([[1.0, 0.0]]) if output == "position" else np.array([[0.0, 1.0]])
            return a, bb, c, np.zeros((1, 1)), ("x", "v")
        return np.array([[-b / m]]), np.array([[1.0 / m]]), np.array([[1.0]]), np.zeros((1, 1)), ("v",)
    if b > 0:
        if wants_x:
            a, bb = np.array([[-k / b]]), np.array([[1.0 / b]])
            if output == "position":
                return a, bb, np.array([[1.0]]), np.zeros((1, 1)), ("x",)
            return a, bb, np.array([[-k / b]]), np.array([[1.0 / b]]), ("x",)
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0 / b]]), ()
    if output == "position" and k > 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0 / k]]), ()
    raise ValueError(f"axis {axis}: needs mass > 0 or damping > 0 (or, for position output, stiffness > 0)")


def _stack_columns(bds, n_states) -> np.ndarray:
    """Per-axis input columns placed into an (n_states, 6) input matrix."""
    out = np.zeros((n_states, N_AXES))
    row = 0
    for i, bd in enumerate(bds):
        out[row:row + bd.shape[0], i] = bd[:, 0]
        row += bd.shape[0]
    return out


def _stack_rows(cs, n_states) -> np.ndarray:
    out = np.zeros((N_AXES, n_states))
    col = 0
    for i, c in enumerate(cs):
        out[i, col:col + c.shape[1]] = c[0]
        col += c.shape[1]
    return out


def _per_axis(value, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(N_AXES, float(arr))
    if arr.shape != (N_AXES,) or not np.isfinite(arr).all():
        raise ValueError(f"{field}: must be a number or 6 numbers (x, y, z, rx, ry, rz)")
    if np.any(arr < 0):
        raise ValueError(f"{field}: must be >= 0")
    return arr


def _mask(axes) -> np.ndarray:
    if axes is None:
        return np.ones(N_AXES)
    arr = np.asarray(axes)
    if arr.shape != (N_AXES,):
        raise ValueError("axes: must be 6 booleans (x, y, z, rx, ry, rz)")
    return arr.astype(bool).astype(float)
