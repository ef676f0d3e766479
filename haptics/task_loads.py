"""Virtual loads a session renders at the tool besides surfaces and 1-DOF rails (`haptics.contact`):
a carried box that rests on support surfaces, a bar tilting about a movable far end with a mass
sliding along it (thesis ch. 3), and a latch that holds an element only once the tool reaches it.

Each is a contact element (`render(tool) -> force (3,)`, `reset()`, `stiffness`, `damping`, `name`,
`force`) for `haptics.contact.ContactRenderer`: base frame, SI units, the force the element exerts
on the tool. The tool holds a box or a bar through a `Coupling` (spring-damper); the element's own
state is stepped semi-implicitly at the renderer's `dt`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .contact import Coupling

GRAVITY = 9.81


@dataclass(frozen=True)
class Support:
    """A horizontal support surface (base frame): its top height, centre (x, y) and half sizes along
    the axes `axis_x` (unit 2-vector) and its perpendicular. Unbounded when half sizes are inf."""

    height_m: float
    center_xy: tuple[float, float] = (0.0, 0.0)
    half_size_m: tuple[float, float] = (math.inf, math.inf)
    axis_x: tuple[float, float] = (1.0, 0.0)

    def under(self, x: float, y: float) -> bool:
        dx, dy = x - self.center_xy[0], y - self.center_xy[1]
        ax, ay = self.axis_x
        return abs(dx * ax + dy * ay) <= self.half_size_m[0] and abs(-dx * ay + dy * ax) <= self.half_size_m[1]


class CarriedLoad:
    """A box of `mass_kg` held at its handle, whose bottom is `bottom_offset_m` below the handle: a
    point mass under gravity, coupled to the tool, that rests (inelastically, with Coulomb friction
    `friction` x its weight against sliding) on the highest support under it."""

    def __init__(self, handle_start, mass_kg: float, supports, bottom_offset_m: float, dt: float,
                 coupling: Coupling = Coupling(), friction: float = 0.6, name: str = "carried"):
        if not mass_kg > 0:
            raise ValueError(f"{name}.mass_kg: must be > 0")
        self.start = np.asarray(handle_start, dtype=float).copy()
        self.mass, self.supports, self.offset = float(mass_kg), list(supports), float(bottom_offset_m)
        self.dt, self.coupling, self.mu, self.name = float(dt), coupling, float(friction), name
        self.reset()

    stiffness = property(lambda self: self.coupling.stiffness_n_per_m)
    damping = property(lambda self: self.coupling.damping_n_s_per_m)

    def reset(self) -> None:
        self.position, self.velocity = self.start.copy(), np.zeros(3)
        self.force = np.zeros(3)
        self.resting = True

    def handle_position(self) -> np.ndarray:
        return self.position

    @property
    def bottom_height(self) -> float:
        return float(self.position[2] - self.offset)

    def _support_height(self, x: float, y: float, below: float) -> float:
        """The highest support top under (x, y) not above `below` (the bottom before this step)."""
        tops = [s.height_m for s in self.supports if s.under(x, y) and s.height_m <= below + 1e-6]
        return max(tops) if tops else -math.inf

    def render(self, tool) -> np.ndarray:
        # float math on the 3-vectors (each numpy call on them costs more than its arithmetic)
        k, b = self.coupling.stiffness_n_per_m, self.coupling.damping_n_s_per_m
        (x0, x1, x2), (u0, u1, u2) = np.asarray(tool.position, dtype=float).tolist(), np.asarray(tool.velocity, dtype=float).tolist()
        (p0, p1, p2), (w0, w1, w2) = self.position.tolist(), self.velocity.tolist()
        f0, f1, f2 = k * (x0 - p0) + b * (u0 - w0), k * (x1 - p1) + b * (u1 - w1), k * (x2 - p2) + b * (u2 - w2)  # on the load
        m, dt = self.mass, self.dt
        before = self.bottom_height
        step = dt / m
        velocity = [w0 + (f0 + 0.0) * step, w1 + (f1 + 0.0) * step, w2 + (f2 + -m * GRAVITY) * step]
        position = [p0 + velocity[0] * dt, p1 + velocity[1] * dt, p2 + velocity[2] * dt]
        floor = self._support_height(position[0], position[1], before)
        self.resting = position[2] - self.offset <= floor
        if self.resting:  # on the support: no falling through; friction against sliding
            position[2], velocity[2] = floor + self.offset, max(velocity[2], 0.0)
            normal = max(0.0, m * GRAVITY - f2)
            speed = math.hypot(velocity[0], velocity[1])
            slow = self.mu * normal * dt / m
            scale = 0.0 if speed <= slow else 1.0 - slow / speed
            velocity[0], velocity[1] = velocity[0] * scale, velocity[1] * scale
            position[0], position[1] = p0 + velocity[0] * dt, p1 + velocity[1] * dt
        self.position, self.velocity = np.array(position), np.array(velocity)
        self.force = np.array([-f0, -f1, -f2])
        return self.force


class TiltingBar:
    """The ch. 3 cooperative bar, held by the tool at the patient's end; the other (therapist's) end
    is a pivot whose height a therapist, a learnt model or nobody moves (`set_pivot_height`).

    The bar of length L turns about a horizontal axis through the pivot: angle theta > 0 lowers the
    patient's end (the tool) below the pivot. Its weight (uniform, `bar_mass_kg`) and a mass sliding
    along it between two springs (together 2 k, the slider's offset u from the middle, positive
    towards the patient's end) load the tool through a `Coupling` at the grip. theta is limited to
    +-`angle_limit_rad` (inelastic stops). `direction` is the horizontal unit vector from the pivot
    to the patient's end; `rest_angle_rad` stops the patient's end on its support."""

    def __init__(self, pivot, direction, length_m: float, bar_mass_kg: float, sliding_mass_kg: float,
                 spring_n_per_m: float, slider_travel_m: float, dt: float, angle0_rad: float = 0.0,
                 angle_limit_rad: float = math.pi / 2, rest_angle_rad: float | None = None,
                 slider_damping_n_s_per_m: float = 1.0,
                 coupling: Coupling = Coupling(), name: str = "bar"):
        self.pivot0 = np.asarray(pivot, dtype=float).copy()
        d = np.asarray(direction, dtype=float)
        d[2] = 0.0
        self.direction = d / np.linalg.norm(d)
        self.length, self.bar_mass, self.slider_mass = float(length_m), float(bar_mass_kg), float(sliding_mass_kg)
        self.spring, self.travel, self.slider_damping = 2.0 * float(spring_n_per_m), float(slider_travel_m), float(
            slider_damping_n_s_per_m)
        self.dt, self.coupling, self.limit, self.angle0, self.name = float(dt), coupling, float(angle_limit_rad), float(
            angle0_rad), name
        # the stops: -limit (patient's end up) and the rest (the patient's end on its support)
        self.stops = (-self.limit, self.limit if rest_angle_rad is None else min(self.limit, float(rest_angle_rad)))
        self.reset()

    stiffness = property(lambda self: self.coupling.stiffness_n_per_m)
    damping = property(lambda self: self.coupling.damping_n_s_per_m)

    def reset(self) -> None:
        self.pivot = self.pivot0.copy()
        self.angle, self.rate = self.angle0, 0.0
        self.slider, self.slider_rate = 0.0, 0.0
        self.force = np.zeros(3)

    def set_pivot_height(self, z: float) -> None:
        self.pivot[2] = float(z)

    def _along(self, angle: float) -> np.ndarray:
        """Unit vector along the bar from the pivot to the patient's end."""
        return self.direction * math.cos(angle) - np.array([0.0, 0.0, math.sin(angle)])

    def handle_position(self) -> np.ndarray:
        return self.pivot + self.length * self._along(self.angle)

    def handle_velocity(self) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        return self.length * self.rate * (-self.direction * s - np.array([0.0, 0.0, c]))

    def render(self, tool) -> np.ndarray:
        # float math on the 3-vectors (each numpy call on them costs more than its arithmetic)
        k, b = self.coupling.stiffness_n_per_m, self.coupling.damping_n_s_per_m
        L, dt, th = self.length, self.dt, self.angle
        c, s = math.cos(th), math.sin(th)
        (d0, d1, d2), (q0, q1, q2) = self.direction.tolist(), self.pivot.tolist()
        (x0, x1, x2), (v0, v1, v2) = np.asarray(tool.position, dtype=float).tolist(), np.asarray(tool.velocity, dtype=float).tolist()
        # d(grip)/d(theta) = L * (-dir sin - z cos): the tangent, and the grip's velocity along it
        t0, t1, t2 = -d0 * s - 0.0, -d1 * s - 0.0, -d2 * s - c
        lr = L * self.rate
        g0, g1, g2 = q0 + L * (d0 * c - 0.0), q1 + L * (d1 * c - 0.0), q2 + L * (d2 * c - s)  # handle_position()
        f0 = k * (x0 - g0) + b * (v0 - lr * t0)
        f1 = k * (x1 - g1) + b * (v1 - lr * t1)
        f2 = k * (x2 - g2) + b * (v2 - lr * t2)
        r = L / 2 + self.slider  # the slider's distance from the pivot
        torque = L * (f0 * t0 + f1 * t1 + f2 * t2)  # of the grip force about the pivot axis
        torque += c * GRAVITY * (self.bar_mass * L / 2 + self.slider_mass * r)  # weight lowers the grip
        inertia = self.bar_mass * L * L / 3 + self.slider_mass * r * r
        self.rate += torque / inertia * dt
        self.angle += self.rate * dt
        lo, hi = self.stops
        if not lo <= self.angle <= hi:
            self.angle, self.rate = min(max(self.angle, lo), hi), 0.0
        # the slider along the bar: gravity's component down the slope, springs, damping, end stops
        pull = self.slider_mass * GRAVITY * math.sin(self.angle) - self.spring * self.slider - self.slider_damping * self.slider_rate
        self.slider_rate += pull / self.slider_mass * dt
        self.slider += self.slider_rate * dt
        if abs(self.slider) > self.travel:
            self.slider, self.slider_rate = math.copysign(self.travel, self.slider), 0.0
        self.force = np.array([-f0, -f1, -f2])
        return self.force


class Latch:
    """Holds `element` only once the tool comes within `gap_m` of its handle (a grasp); before that
    it renders nothing and the element rests. `engaged` from the start with `engaged=True`."""

    def __init__(self, element, gap_m: float = 0.02, engaged: bool = False):
        self.element, self.gap, self.initially = element, float(gap_m), bool(engaged)
        self.name = f"{element.name} (latched)"
        self.engaged = self.initially
        self.force = np.zeros(3)

    stiffness = property(lambda self: self.element.stiffness)
    damping = property(lambda self: self.element.damping)

    def reset(self) -> None:
        self.element.reset()
        self.engaged = self.initially
        self.force = np.zeros(3)

    def render(self, tool) -> np.ndarray:
        if not self.engaged:
            (x0, x1, x2), (h0, h1, h2) = np.asarray(tool.position, dtype=float).tolist(), self.element.handle_position().tolist()
            self.engaged = math.sqrt((x0 - h0) ** 2 + (x1 - h1) ** 2 + (x2 - h2) ** 2) < self.gap
            if not self.engaged:
                return self.force
        self.force = self.element.render(tool)
        return self.force
