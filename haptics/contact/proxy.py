"""Proxy contact with Coulomb friction (god-object; Zilles & Salisbury, Ruspini), and the paint
roller: how a surface feels (`ContactMaterial`), the tool on the flange (`Tool`) and one surface
rendered through a proxy (`SurfaceContact`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import cross3, dot3, norm3, positive, unit, vec
from .shapes import Surface


@dataclass(frozen=True)
class ContactMaterial:
    """How a surface feels: normal spring and damper, Coulomb friction coefficients (kinetic
    defaults to static), and for a roller the rolling-resistance coefficient (drag = c * F_n)."""

    stiffness_n_per_m: float = 2000.0
    damping_n_s_per_m: float = 0.0
    static_friction: float = 0.0
    kinetic_friction: float | None = None
    rolling_resistance: float = 0.0

    def __post_init__(self):
        positive(self.stiffness_n_per_m, "stiffness_n_per_m")
        positive(self.damping_n_s_per_m, "damping_n_s_per_m", allow_zero=True)
        positive(self.static_friction, "static_friction", allow_zero=True)
        positive(self.rolling_resistance, "rolling_resistance", allow_zero=True)
        if self.kinetic_friction is None:
            object.__setattr__(self, "kinetic_friction", self.static_friction)
        if not 0 <= self.kinetic_friction <= self.static_friction:
            raise ValueError("kinetic_friction: must be between 0 and static_friction")


@dataclass(frozen=True)
class Tool:
    """The tool on the flange: a sphere of `radius_m` centred at `offset_m` (flange frame). A roller
    also names its spin axis in the flange frame; it rolls freely across that axis (feeling only the
    rolling drag) and slides along it with Coulomb friction."""

    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.0
    roller_axis: tuple[float, float, float] | None = None

    def __post_init__(self):
        vec(self.offset_m, 3, "tool.offset_m")
        positive(self.radius_m, "tool.radius_m", allow_zero=True)
        if self.roller_axis is not None:
            unit(self.roller_axis, "tool.roller_axis")


@dataclass
class ToolState:
    """Where the tool point is this tick (base frame)."""

    position: np.ndarray
    velocity: np.ndarray
    roller_axis: np.ndarray | None = None


class SurfaceContact:
    """One surface rendered through a proxy. State: `in_contact`, `proxy`, `normal`, `force`."""

    def __init__(self, surface: Surface, material: ContactMaterial, tool_radius: float = 0.0):
        self.surface, self.material, self.tool_radius = surface, material, float(tool_radius)
        self._closest_floats = getattr(surface, "closest_floats", None)  # a surface's float path, where it has one
        self.reset()

    @property
    def name(self) -> str:
        return getattr(self.surface, "name", type(self.surface).__name__)

    @property
    def stiffness(self) -> float:
        return self.material.stiffness_n_per_m

    @property
    def damping(self) -> float:
        return self.material.damping_n_s_per_m

    def reset(self) -> None:
        self.in_contact = False
        self._proxy = None  # lists of 3 floats while in contact
        self._normal = None
        self.force = np.zeros(3)

    @property
    def proxy(self) -> np.ndarray | None:
        """The proxy (the tool sphere's centre held on the surface), base frame; None out of contact."""
        return None if self._proxy is None else np.array(self._proxy)

    @property
    def normal(self) -> np.ndarray | None:
        """The outward surface normal at the proxy; None out of contact."""
        return None if self._normal is None else np.array(self._normal)

    def render(self, tool: ToolState) -> np.ndarray:
        """Force (3,) on the tool from this surface."""
        x = tool.position
        if not self._may_touch(x):
            return self._release()
        x = np.asarray(x, dtype=float).tolist()
        q, n, sd = self._closest(x)
        if sd - self.tool_radius >= 0:
            return self._release()
        if not self.in_contact:
            self.in_contact, self._normal = True, n
            self._proxy = [qi + ni * self.tool_radius for qi, ni in zip(q, self._normal)]
        else:
            self._slide_proxy(x, tool.roller_axis)
        (p0, p1, p2), (n0, n1, n2), (x0, x1, x2) = self._proxy, self._normal, x
        s0, s1, s2 = p0 - x0, p1 - x1, p2 - x2  # spring from the tool to the proxy
        depth = s0 * n0 + s1 * n1 + s2 * n2
        if depth <= 0:
            return self._release()
        v0, v1, v2 = np.asarray(tool.velocity, dtype=float).tolist()
        k, damping = self.material.stiffness_n_per_m, self.material.damping_n_s_per_m * (v0 * n0 + v1 * n1 + v2 * n2)
        f0, f1, f2 = k * s0 - damping * n0, k * s1 - damping * n1, k * s2 - damping * n2
        drag = self._rolling_drag(tool, depth)
        if drag is not None:
            f0, f1, f2 = f0 + drag[0], f1 + drag[1], f2 + drag[2]
        fn = f0 * n0 + f1 * n1 + f2 * n2
        if fn < 0:  # a surface pushes, never pulls
            f0, f1, f2 = f0 - fn * n0, f1 - fn * n1, f2 - fn * n2
        self.force = np.array([f0, f1, f2])
        return self.force

    def _closest(self, x: list) -> tuple[list, list, float]:
        """The surface's closest point, normal (lists of 3 floats) and signed distance to x (3 floats)."""
        if self._closest_floats is not None:
            q, n, sd = self._closest_floats(*x)
            return list(q), list(n), sd
        q, n, sd = self.surface.closest(np.array(x))
        return np.asarray(q, dtype=float).tolist(), np.asarray(n, dtype=float).tolist(), sd

    def _may_touch(self, x) -> bool:
        reach = self.surface.bounding_radius + self.tool_radius
        if math.isinf(reach):
            return True
        (x0, x1, x2), (c0, c1, c2) = np.asarray(x, dtype=float).tolist(), np.asarray(self.surface.center, dtype=float).tolist()
        return math.sqrt((x0 - c0) ** 2 + (x1 - c1) ** 2 + (x2 - c2) ** 2) <= reach

    def _release(self) -> np.ndarray:
        self.in_contact, self._proxy, self._normal = False, None, None
        self.force = np.zeros(3)
        return self.force

    def _slide_proxy(self, x: list, roller_axis) -> None:
        (n0, n1, n2), (p0, p1, p2), (x0, x1, x2) = self._normal, self._proxy, x
        depth = (p0 - x0) * n0 + (p1 - x1) * n1 + (p2 - x2) * n2
        goal = [x0 + n0 * depth, x1 + n1 * depth, x2 + n2 * depth]  # the tool moved onto the proxy's tangent plane
        slip = [goal[0] - p0, goal[1] - p1, goal[2] - p2]
        proxy = [p0, p1, p2]
        if roller_axis is not None:  # the roller rolls freely across its axis: only the axial part sticks
            axis = np.asarray(roller_axis, dtype=float).tolist()
            along_n = dot3(axis, self._normal)
            axial = [ai - along_n * ni for ai, ni in zip(axis, self._normal)]
            if norm3(axial) > 1e-6:
                length = norm3(axial)
                axial = [ai / length for ai in axial]
                along = dot3(slip, axial)
                proxy = [pi + (si - along * ai) for pi, si, ai in zip(proxy, slip, axial)]
                slip = [along * ai for ai in axial]
        k, fn = self.material.stiffness_n_per_m, self.material.stiffness_n_per_m * max(depth, 0.0)
        slip_len = norm3(slip)
        if k * slip_len > self.material.static_friction * fn:  # outside the cone: slide to its edge
            keep = self.material.kinetic_friction * fn / k
            proxy = [gi - si * (keep / slip_len) for gi, si in zip(goal, slip)]  # |goal - proxy| = keep
        # Back onto the surface: from the proxy (the tool sphere's centre) while it is clearly
        # outside, which gives an unambiguous normal at edges; else from its contact point (which,
        # for a tool without radius, is the proxy itself: no second query).
        r = self.tool_radius
        q, n_new, sd = self._closest(proxy)
        if r > 0 and not sd > 0.5 * r:
            q, n_new, _ = self._closest([proxy[0] - r * n0, proxy[1] - r * n1, proxy[2] - r * n2])
        (q0, q1, q2), (m0, m1, m2) = q, n_new
        self._proxy, self._normal = [q0 + m0 * r, q1 + m1 * r, q2 + m2 * r], [m0, m1, m2]

    def _rolling_drag(self, tool: ToolState, depth: float) -> list | None:
        """The roller's rolling resistance (3,), or None without one."""
        c = self.material.rolling_resistance
        if c == 0 or tool.roller_axis is None:
            return None
        roll_dir = cross3(self._normal, np.asarray(tool.roller_axis, dtype=float).tolist())
        length = norm3(roll_dir)
        if length < 1e-6:
            return None
        roll_dir = [r / length for r in roll_dir]
        v_roll = dot3(np.asarray(tool.velocity, dtype=float).tolist(), roll_dir)
        # Coulomb rolling resistance, regularised over +-1 mm/s so it does not chatter at rest.
        scale = -c * self.stiffness * depth * min(max(v_roll / 1e-3, -1.0), 1.0)
        return [scale * r for r in roll_dir]
