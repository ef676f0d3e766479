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

from .contact import Coupling, ToolState
from .contact.geometry import TOOL_LEN
from .contact.proxy import pack_tool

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
        global _kernels
        from . import _load_kernels as _kernels

        self._params = np.array([coupling.stiffness_n_per_m, coupling.damping_n_s_per_m, self.mass, self.dt,
                                 self.offset, self.mu], dtype=float)
        self._supports = np.array([[s.height_m, *s.center_xy, *s.half_size_m, *s.axis_x] for s in self.supports],
                                  dtype=float).reshape(-1, 7)
        self.reset()
        z3 = np.zeros(3)  # compile (or load numba's disk cache) here, not on the first haptic tick
        _kernels.carried_load(self._params, self._supports, z3, z3, np.zeros(TOOL_LEN), np.zeros(3), np.zeros(3),
                              np.zeros(3), np.zeros(6))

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
        """Force (3,) on the tool; the load steps (`_load_kernels.carried_load`)."""
        self._render_into(pack_tool(tool), np.zeros(6))
        return self.force

    def _render_into(self, tool: np.ndarray, wrench: np.ndarray) -> None:
        """`render` from the renderer's tool buffer, the force also added to wrench[0:3]."""
        position, velocity, force = np.empty(3), np.empty(3), np.empty(3)
        self.resting = _kernels.carried_load(self._params, self._supports, self.position, self.velocity, tool, position,
                                             velocity, force, wrench)
        self.position, self.velocity, self.force = position, velocity, force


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
        global _kernels
        from . import _load_kernels as _kernels

        self._params = np.array([coupling.stiffness_n_per_m, coupling.damping_n_s_per_m, self.length, self.dt,
                                 *self.direction.tolist(), self.bar_mass, self.slider_mass, self.spring, self.travel,
                                 self.slider_damping, *self.stops], dtype=float)
        self.reset()
        _kernels.tilting_bar(self._params, self.pivot, self.angle, self.rate, self.slider, self.slider_rate,
                             np.zeros(TOOL_LEN), np.zeros(3), np.zeros(6))  # compile (or load numba's disk cache) here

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
        """Force (3,) on the tool; the bar and its slider step (`_load_kernels.tilting_bar`)."""
        self._render_into(pack_tool(tool), np.zeros(6))
        return self.force

    def _render_into(self, tool: np.ndarray, wrench: np.ndarray) -> None:
        """`render` from the renderer's tool buffer, the force also added to wrench[0:3]."""
        force = np.empty(3)
        self.angle, self.rate, self.slider, self.slider_rate = _kernels.tilting_bar(
            self._params, self.pivot, self.angle, self.rate, self.slider, self.slider_rate, tool, force, wrench)
        self.force = force


class Latch:
    """Holds `element` only once the tool comes within `gap_m` of its handle (a grasp); before that
    it renders nothing and the element rests. `engaged` from the start with `engaged=True`."""

    def __init__(self, element, gap_m: float = 0.02, engaged: bool = False):
        global _contact_kernels
        from .contact import _kernels as _contact_kernels

        self.element, self.gap, self.initially = element, float(gap_m), bool(engaged)
        self.name = f"{element.name} (latched)"
        self.engaged = self.initially
        self.force = np.zeros(3)
        _contact_kernels.add_force(np.zeros(TOOL_LEN), np.zeros(6), self.force)  # compile (or load the cache) here

    stiffness = property(lambda self: self.element.stiffness)
    damping = property(lambda self: self.element.damping)

    def reset(self) -> None:
        self.element.reset()
        self.engaged = self.initially
        self.force = np.zeros(3)

    def render(self, tool) -> np.ndarray:
        if not self._reached(tool.position):
            return self.force
        self.force = self.element.render(tool)
        return self.force

    def _render_into(self, tool: np.ndarray, wrench: np.ndarray) -> None:
        """`render` from the renderer's tool buffer, the force also added to wrench[0:3]."""
        if self._reached(tool[0:3]):
            inner = type(self.element).__dict__.get("_render_into")  # the class's own, as the renderer's
            if inner is not None:
                inner(self.element, tool, wrench)
                self.force = self.element.force
                return
            self.force = self.element.render(ToolState(tool[0:3], tool[3:6], tool[6:9] if tool[9] else None))
        _contact_kernels.add_force(tool, wrench, np.asarray(self.force, dtype=float))

    def _reached(self, x) -> bool:
        """Engaged, or engages now: the tool at x within the gap of the element's handle."""
        if not self.engaged:
            (x0, x1, x2), (h0, h1, h2) = np.asarray(x, dtype=float).tolist(), self.element.handle_position().tolist()
            self.engaged = math.sqrt((x0 - h0) ** 2 + (x1 - h1) ** 2 + (x2 - h2) ** 2) < self.gap
        return self.engaged


_kernels = None  # `_load_kernels`, imported by the first load built (importing haptics does not load numba)
_contact_kernels = None  # `contact._kernels`, imported by the first latch built
