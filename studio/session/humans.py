"""Virtual humans for simulated sessions. They act on the robot only through a force at the
handle (what the F/T sensor measures); everything they achieve comes from the admittance and the
rendered task.

A `Hand` is an impedance-controlled human hand: a spring-damper (stiffness may differ along and
across a direction) pulling the handle towards a reference, plus a feedforward force it learns by
integrating its own position error (how a person comes to hold up a load), limited to a maximum
force that fatigue lowers over time, with force noise (tremor). A `Reach` plan gives the reference:
minimum-jerk moves (Flash and Hogan) between waypoints, each with a duration from the distance and
the person's speed; an affected side is weaker and slower.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Abilities:
    """What a virtual person can do. max_force_n: strongest push; fatigue_per_min: fraction of that
    lost per minute of work; speed_m_s: mean speed of a reach; noise_n: force noise SD (tremor).
    affected: this person's working arm is the affected (weaker, slower) side."""

    max_force_n: float = 40.0
    fatigue_per_min: float = 0.05
    speed_m_s: float = 0.15
    noise_n: float = 0.5
    affected: bool = False
    affected_strength: float = 0.6  # fraction of max force on the affected side
    affected_speed: float = 0.7  # fraction of speed on the affected side
    tremor_n: float = 0.0  # RMS of a band-limited force tremor (N; 0: none), per axis
    tremor_band_hz: tuple = (8.0, 12.0)  # physiological tremor's band

    @property
    def strength(self) -> float:
        return self.max_force_n * (self.affected_strength if self.affected else 1.0)

    @property
    def speed(self) -> float:
        return self.speed_m_s * (self.affected_speed if self.affected else 1.0)


@dataclass
class Waypoint:
    """Move to `point` (base frame), then stay `dwell_s`; `press_n` is a feedforward force (3,)
    the person adds while moving to and staying at it (e.g. pressing a roller into a wall)."""

    point: np.ndarray
    dwell_s: float = 0.0
    press_n: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Reach:
    """A reference through waypoints by minimum-jerk moves, each taking distance / speed (at least
    `min_move_s`); `repeat` from waypoint `loop_from` on after the last one. The reference is one
    compiled call (`studio.session._kernels.reach_reference`) on the segments' table."""

    def __init__(self, start, waypoints: list[Waypoint], speed_m_s: float, start_time: float = 0.0,
                 repeat: bool = False, loop_from: int = 0, min_move_s: float = 0.6):
        from . import _kernels

        self.segments = []  # (t0, t_move_end, t_end, a, b, press)
        self._build(np.asarray(start, dtype=float), waypoints, speed_m_s, start_time, min_move_s)
        self._kernel = _kernels.reach_reference
        self._table = np.array([[t0, t1, t2, *a.tolist(), *b.tolist()] for t0, t1, t2, a, b, _ in self.segments],
                               dtype=float).reshape(-1, 9)
        self._state = np.zeros(4)  # segment index, repeat, loop_from, loop start
        self._out = np.zeros(6)
        self.repeat, self.loop_from = repeat, loop_from
        self._loop_t0 = self.segments[loop_from][0] if self.segments else 0.0
        if self.segments:  # compile (or load numba's disk cache) here, not on the first haptic tick
            self._kernel(self.segments[0][0], self._table, self._state.copy(), self._out)

    def _build(self, start, waypoints, speed, t, min_move_s):
        a = start
        for w in waypoints:
            b = np.asarray(w.point, dtype=float)
            move = max(min_move_s, 1.875 * float(np.linalg.norm(b - a)) / speed)  # peak speed 1.875 x mean
            self.segments.append((t, t + move, t + move + w.dwell_s, a, b, np.asarray(w.press_n, dtype=float)))
            t, a = t + move + w.dwell_s, b

    # the plan's settings live in the kernel's state array
    repeat = property(lambda self: bool(self._state[1]), lambda self, on: self._state.__setitem__(1, bool(on)))
    loop_from = property(lambda self: int(self._state[2]), lambda self, i: self._state.__setitem__(2, int(i)))
    _loop_t0 = property(lambda self: float(self._state[3]), lambda self, t: self._state.__setitem__(3, float(t)))
    _i = property(lambda self: int(self._state[0]), lambda self, i: self._state.__setitem__(0, int(i)))

    @property
    def end_time(self) -> float:
        return self.segments[-1][2] if self.segments else 0.0

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, feedforward force) of the reference at time t."""
        if not self.segments:
            raise IndexError("list index out of range")  # as indexing the empty plan did
        out = self._out
        i = self._kernel(float(t), self._table, self._state, out)
        return out[:3].copy(), out[3:].copy(), self.segments[i][5]


def _in_array(array: str, index: int) -> property:
    """An attribute (a float) kept at `index` of the object's array attribute `array`."""
    return property(lambda self: float(getattr(self, array)[index]),
                    lambda self, value: getattr(self, array).__setitem__(index, value))


_HAND_SETTINGS = {"k": 0, "b": 1, "k_axial": 2, "b_axial": 3, "ki": 8}
NOISE_BLOCK = 256  # rows of standard normals a hand draws at once (the same stream as 3 a tick)


class Hand:
    """Impedance-controlled hand. stiffness_n_per_m / damping: across `axis`; along `axis` (a unit
    vector, or None for isotropic) `axial_stiffness` and `axial_damping` when given. integral_per_s:
    rate (1/s) at which the hand turns its steady position error into feedforward force.

    A step is one compiled call (`studio.session._kernels.hand_step`) on the hand's parameter and
    state arrays. The force noise comes from `rng` as before, drawn `NOISE_BLOCK` ticks at a time:
    the same numbers in the same order as three a tick (numpy's `normal(0, sd)` is 0 + sd x the
    standard normal), so a seed gives the same run; only the generator's state between blocks
    differs from drawing three at a time."""

    def __init__(self, abilities: Abilities, stiffness_n_per_m: float = 400.0, damping_n_s_per_m: float = 25.0,
                 axis=None, axial_stiffness: float | None = None, axial_damping: float | None = None,
                 integral_per_s: float = 0.0, seed: int = 0):
        from . import _kernels

        self._kernel = _kernels.hand_step
        self._p, self._s = np.zeros(_kernels.HAND_PARAMS), np.zeros(_kernels.HAND_STATE)
        self.abilities = abilities
        self.k, self.b = float(stiffness_n_per_m), float(damping_n_s_per_m)
        self.axis = None if axis is None else np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        self.k_axial = self.k if axial_stiffness is None else float(axial_stiffness)
        self.b_axial = self.b if axial_damping is None else float(axial_damping)
        self.ki = float(integral_per_s)
        self.rng = np.random.default_rng(seed)
        self._noise, self._row = np.zeros((NOISE_BLOCK, 3)), NOISE_BLOCK  # drawn on the first noisy step
        self.force = np.zeros(3)
        self._out = np.zeros(3)
        self.tremor = Tremor(abilities.tremor_n, abilities.tremor_band_hz, seed) if abilities.tremor_n > 0 else None
        # compile (or load numba's disk cache) here, not on the first haptic tick
        z = np.zeros(3)
        self._kernel(0.001, z, z, z, z, z, True, self._noise, 0, z, True, True, self._p, self._s.copy(), self._out)

    # the parameters the kernel reads, kept in its array (set them as attributes, as before)
    k, b, k_axial, b_axial, ki = (_in_array("_p", i) for i in _HAND_SETTINGS.values())

    @property
    def abilities(self) -> Abilities:
        return self._abilities

    @abilities.setter
    def abilities(self, abilities: Abilities) -> None:
        self._abilities = abilities
        self._p[9:12] = abilities.strength, abilities.fatigue_per_min, abilities.noise_n
        self._noisy = bool(abilities.noise_n)

    @property
    def axis(self):
        return self._axis

    @axis.setter
    def axis(self, axis) -> None:
        self._axis = axis
        self._p[4:8] = (0.0, 0.0, 0.0, 0.0) if axis is None else (*np.asarray(axis, float).tolist(), 1.0)

    # the state, in the kernel's array
    @property
    def learnt(self) -> np.ndarray:
        return self._s[0:3].copy()

    @learnt.setter
    def learnt(self, value) -> None:
        self._s[0:3] = value

    work_s, effort_n_s = _in_array("_s", 3), _in_array("_s", 4)

    def max_force(self) -> float:
        return self.abilities.strength * max(0.2, 1.0 - self.abilities.fatigue_per_min * self.work_s / 60.0)

    def step(self, dt: float, x, v, x_ref, v_ref, press=None, active: bool = True) -> np.ndarray:
        """The force (3,) on the handle this tick, from the handle's position and velocity."""
        row = 0
        if self._noisy:
            row = self._row
            if row == NOISE_BLOCK:
                self._noise = self.rng.standard_normal((NOISE_BLOCK, 3))
                row = 0
            self._row = row + 1
        extra = _ZERO3 if self.tremor is None else self.tremor.step(dt)
        out = self._out
        try:
            self._kernel(dt, x, v, x_ref, v_ref, _ZERO3 if press is None else press, press is not None, self._noise, row,
                         extra, self.tremor is not None, bool(active), self._p, self._s, out)
        except TypeError:  # not float64 vectors: as arrays (the kernel's signature takes nothing else)
            self._kernel(float(dt), _vec3(x), _vec3(v), _vec3(x_ref), _vec3(v_ref),
                         _ZERO3 if press is None else _vec3(press), press is not None, self._noise, row, _vec3(extra),
                         self.tremor is not None, bool(active), self._p, self._s, out)
        self.force = force = out.copy()
        return force


_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


def _vec3(a) -> np.ndarray:
    """a (a sequence of 3 numbers) as a float64 vector."""
    return np.asarray(a, dtype=float).reshape(-1)


def _norm(v: list) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


class Tremor:
    """A band-limited force tremor (3 axes): white noise through a second-order resonator at the
    band's centre with the band's width, scaled to `rms_n` at steady state (its own random stream,
    so a hand's other noise is the same with or without it)."""

    def __init__(self, rms_n: float, band_hz: tuple, seed: int):
        self.rms_n, (self.low, self.high) = float(rms_n), (float(band_hz[0]), float(band_hz[1]))
        self.rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x7E])
        self.state = np.zeros((2, 3))
        self._dt = None

    def _coefficients(self, dt: float) -> None:
        r = math.exp(-math.pi * (self.high - self.low) * dt)
        theta = 2.0 * math.pi * 0.5 * (self.low + self.high) * dt
        self.a1, self.a2 = 2.0 * r * math.cos(theta), -r * r
        # steady-state variance of y = a1 y' + a2 y'' + e for unit e (AR(2))
        var = (1.0 - self.a2) / ((1.0 + self.a2) * ((1.0 - self.a2) ** 2 - self.a1 ** 2))
        self.gain, self._dt = self.rms_n / math.sqrt(var), dt

    def step(self, dt: float) -> np.ndarray:
        if dt != self._dt:
            self._coefficients(dt)
        y = self.a1 * self.state[0] + self.a2 * self.state[1] + self.rng.normal(0.0, 1.0, 3)
        self.state[1], self.state[0] = self.state[0], y
        return self.gain * y


def timing_error(rng: np.random.Generator, sd_s: float) -> float:
    """A therapist's timing error: a normally distributed delay (s), never below -sd."""
    return float(max(-sd_s, rng.normal(0.0, sd_s)))


def swing_profile(t: float, period_s: float, offset: float, swing_share: float) -> float:
    """0..1 height shape of a foot's swing (a half sine over the first `swing_share` of each
    stride), the stride shifted by `offset` (a fraction of the period)."""
    phase = ((t / period_s) + offset) % 1.0
    return math.sin(math.pi * phase / swing_share) if phase < swing_share else 0.0
