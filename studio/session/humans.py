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


def minimum_jerk(tau: float) -> tuple[float, float]:
    """Position and velocity (per unit duration) of the minimum-jerk profile at phase tau in [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - tau) ** 2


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
    `min_move_s`); `repeat` from waypoint `loop_from` on after the last one."""

    def __init__(self, start, waypoints: list[Waypoint], speed_m_s: float, start_time: float = 0.0,
                 repeat: bool = False, loop_from: int = 0, min_move_s: float = 0.6):
        self.segments = []  # (t0, t_move_end, t_end, a, b, press)
        self._build(np.asarray(start, dtype=float), waypoints, speed_m_s, start_time, min_move_s)
        self.repeat, self.loop_from = repeat, loop_from
        self._loop_t0 = self.segments[loop_from][0] if self.segments else 0.0
        self._i = 0

    def _build(self, start, waypoints, speed, t, min_move_s):
        a = start
        for w in waypoints:
            b = np.asarray(w.point, dtype=float)
            move = max(min_move_s, 1.875 * float(np.linalg.norm(b - a)) / speed)  # peak speed 1.875 x mean
            self.segments.append((t, t + move, t + move + w.dwell_s, a, b, np.asarray(w.press_n, dtype=float)))
            t, a = t + move + w.dwell_s, b

    @property
    def end_time(self) -> float:
        return self.segments[-1][2] if self.segments else 0.0

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, feedforward force) of the reference at time t."""
        if self.repeat and t >= self.end_time and self.end_time > self._loop_t0:
            t = self._loop_t0 + (t - self._loop_t0) % (self.end_time - self._loop_t0)
            if t < self.segments[self._i][0]:
                self._i = self.loop_from
        segs = self.segments
        while self._i < len(segs) - 1 and t >= segs[self._i][2]:
            self._i += 1
        t0, t1, _, a, b, press = segs[self._i]
        if t <= t0:
            return a.copy(), np.zeros(3), press
        s, ds = minimum_jerk((t - t0) / (t1 - t0))
        return a + (b - a) * s, (b - a) * (ds / (t1 - t0)), press


class Hand:
    """Impedance-controlled hand. stiffness_n_per_m / damping: across `axis`; along `axis` (a unit
    vector, or None for isotropic) `axial_stiffness` and `axial_damping` when given. integral_per_s:
    rate (1/s) at which the hand turns its steady position error into feedforward force."""

    def __init__(self, abilities: Abilities, stiffness_n_per_m: float = 400.0, damping_n_s_per_m: float = 25.0,
                 axis=None, axial_stiffness: float | None = None, axial_damping: float | None = None,
                 integral_per_s: float = 0.0, seed: int = 0):
        self.abilities = abilities
        self.k, self.b = float(stiffness_n_per_m), float(damping_n_s_per_m)
        self.axis = None if axis is None else np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        self._axis_floats = None if self.axis is None else tuple(self.axis.tolist())
        self.k_axial = self.k if axial_stiffness is None else float(axial_stiffness)
        self.b_axial = self.b if axial_damping is None else float(axial_damping)
        self.ki = float(integral_per_s)
        self.rng = np.random.default_rng(seed)
        self.learnt = np.zeros(3)
        self.work_s = 0.0
        self.effort_n_s = 0.0  # integral of |force| over time: the person's effort
        self.force = np.zeros(3)
        self.tremor = Tremor(abilities.tremor_n, abilities.tremor_band_hz, seed) if abilities.tremor_n > 0 else None

    def max_force(self) -> float:
        return self.abilities.strength * max(0.2, 1.0 - self.abilities.fatigue_per_min * self.work_s / 60.0)

    def _spring(self, error: list, rate: list) -> list:
        """The spring-damper force (3 floats) for a position error and rate (3 floats each)."""
        k, b = self.k, self.b
        (e0, e1, e2), (r0, r1, r2) = error, rate
        if self.axis is None:
            return [k * e0 + b * r0, k * e1 + b * r1, k * e2 + b * r2]
        a0, a1, a2 = self._axis_floats
        ea, ra = e0 * a0 + e1 * a1 + e2 * a2, r0 * a0 + r1 * a1 + r2 * a2
        c = self.k_axial * ea + self.b_axial * ra
        return [k * (e0 - ea * a0) + b * (r0 - ra * a0) + c * a0, k * (e1 - ea * a1) + b * (r1 - ra * a1) + c * a1,
                k * (e2 - ea * a2) + b * (r2 - ra * a2) + c * a2]

    def step(self, dt: float, x, v, x_ref, v_ref, press=None, active: bool = True) -> np.ndarray:
        """The force (3,) on the handle this tick, from the handle's position and velocity."""
        # float math: every quantity is a 3-vector, where each numpy call costs more than its arithmetic
        (x0, x1, x2), (v0, v1, v2) = np.asarray(x, dtype=float).tolist(), np.asarray(v, dtype=float).tolist()
        (p0, p1, p2), (w0, w1, w2) = np.asarray(x_ref, dtype=float).tolist(), np.asarray(v_ref, dtype=float).tolist()
        error = [p0 - x0, p1 - x1, p2 - x2]
        learnt = self.learnt.tolist()
        force = [f + l for f, l in zip(self._spring(error, [w0 - v0, w1 - v1, w2 - v2]), learnt)]
        if press is not None:
            force = [f + p for f, p in zip(force, np.asarray(press, dtype=float).tolist())]
        if self.ki:
            learnt = [l + self.ki * f * dt for l, f in zip(learnt, self._spring(error, [0.0, 0.0, 0.0]))]
            scale = min(1.0, self.max_force() / max(_norm(learnt), 1e-9))
            self.learnt = np.array([l * scale for l in learnt])
        if self.abilities.noise_n:
            force = [f + n for f, n in zip(force, self.rng.normal(0.0, self.abilities.noise_n, 3).tolist())]
        if self.tremor is not None:
            force = [f + t for f, t in zip(force, self.tremor.step(dt).tolist())]
        limit = self.max_force()
        norm = _norm(force)
        if norm > limit:
            force = [f * (limit / norm) for f in force]
        if not active:
            force = [0.0, 0.0, 0.0]
        self.work_s += dt
        self.effort_n_s += _norm(force) * dt
        self.force = np.array(force)
        return self.force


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
