"""Passivity of sampled virtual environments: Colgate's bound and a Hannaford-Ryu energy observer.

Colgate & Schenkel (1997), "Passivity of a class of sampled-data systems: application to haptic
interfaces": a haptic device with mass m and physical viscous damping b (N s/m), coupled through a
zero-order hold of sample period T (s) to a virtual wall H(z) = K + B (z - 1)/(T z) (a spring K in
N/m plus a damper B in N s/m acting on the backward-difference velocity), is passive if and only if

    b > K T / 2 + |B|.

The virtual damping B appears with its absolute value: a sampled damper driven by a
backward-difference velocity is not dissipative by itself, so it spends the device's damping too.
For an admittance-controlled (non-backdrivable) robot the "device" the environment couples to is
the rendered admittance, so `physical_damping` is the admittance damping along that axis.
"""
from __future__ import annotations

import math

import numpy as np


class PassivityError(ValueError):
    """A stiffness/damping/sample-period combination is outside Colgate's passivity bound."""


def passivity_margin(stiffness: float, damping: float, dt: float, physical_damping: float = 0.0) -> float:
    """Colgate's passivity margin b - (K T/2 + |B|) in N s/m; positive when the sampled wall is passive.

    stiffness: K, the virtual spring (N/m, >= 0). damping: B, the virtual damper (N s/m, either sign;
    it counts by |B|). dt: T, the sample-and-hold period (s, > 0). physical_damping: b, the viscous
    damping of the device the environment is coupled to (N s/m, >= 0; the admittance damping for an
    admittance-controlled robot).
    """
    k = _finite(stiffness, "stiffness")
    b_virtual = _finite(damping, "damping")
    t = _finite(dt, "dt")
    b_device = _finite(physical_damping, "physical_damping")
    if k < 0:
        raise ValueError("stiffness: must be >= 0")
    if t <= 0:
        raise ValueError("dt: must be > 0")
    if b_device < 0:
        raise ValueError("physical_damping: must be >= 0")
    return b_device - (k * t / 2.0 + abs(b_virtual))


def require_passive(stiffness: float, damping: float, dt: float, physical_damping: float, where: str) -> float:
    """Return the margin, or raise `PassivityError` naming `where` if the combination is not passive."""
    margin = passivity_margin(stiffness, damping, dt, physical_damping)
    if margin <= 0:
        raise PassivityError(
            f"{where}: stiffness {stiffness:g} N/m with damping {damping:g} N s/m at dt {dt:g} s needs device "
            f"damping > K*dt/2 + |B| = {stiffness * dt / 2 + abs(damping):g} N s/m (Colgate's bound), "
            f"got {physical_damping:g} N s/m"
        )
    return margin


def _finite(value: float, field: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{field}: must be a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{field}: must be a finite number")
    return x


_FLOAT64 = np.dtype(np.float64)


class PassivityObserver:
    """Hannaford & Ryu (2002) passivity observer at one port: E(n) = dt * sum_k f(k) . v(k).

    `f` is the force the port's environment receives (e.g. the tool pushing on a virtual wall, i.e.
    minus the rendered force on the tool) and `v` the port velocity over the same sample, so E is
    the net energy that has flowed INTO the environment. A passive environment can give back no more
    than it received: E(n) >= 0 for all n. A negative E means the sampled environment generated
    energy. Works for any port dimension (1 for an axis, 3 for a force/velocity, 6 for a wrench/twist).

    reaction=True: `update` is given the force rendered ON the tool, and the environment receives
    its reaction (minus it): the same energies, bit for bit, without negating an array each tick.
    """

    def __init__(self, dt: float, reaction: bool = False):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError("dt: must be a finite number > 0")
        from . import _loop_kernels  # the power, compiled (numba); loaded here, not on import

        self.dt = float(dt)
        self._sign_dt = -self.dt if reaction else self.dt  # (-f).v == -(f.v) exactly: negation is exact
        self._dot = _loop_kernels.dot
        _loop_kernels.warm()  # compile (or load numba's disk cache) here, not on the first tick
        self.reset()

    def reset(self) -> None:
        self.energy = 0.0
        self.min_energy = 0.0
        self.samples = 0

    def update(self, force_into_environment, velocity) -> float:
        """Add one sample's power (force . velocity, W) times dt; return the energy so far (J)."""
        f, v = force_into_environment, velocity
        if not (type(f) is np.ndarray and type(v) is np.ndarray and f.ndim == 1 and v.ndim == 1):
            f, v = np.ravel(f), np.ravel(v)
        if f.dtype is _FLOAT64 and v.dtype is _FLOAT64 and f.shape == v.shape:
            power = self._dot(f, v)
        else:  # other types, or lengths that differ (np.dot raises)
            power = float(np.dot(f, v))
        return self.add_power(power)

    def add_power(self, power: float) -> float:
        """Add one sample's power (W: f . v of the force as `update` takes it) times dt; return the
        energy so far (J). For a caller that has the power already (the haptic loop's `ports`)."""
        energy = self.energy = self.energy + power * self._sign_dt
        if energy < self.min_energy:
            self.min_energy = energy
        self.samples += 1
        return energy

    @property
    def passive(self) -> bool:
        """True while the observed energy has never gone negative."""
        return self.min_energy >= 0.0
