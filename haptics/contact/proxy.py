"""Proxy contact with Coulomb friction (god-object; Zilles & Salisbury, Ruspini), and the paint
roller: how a surface feels (`ContactMaterial`), the tool on the flange (`Tool`) and one surface
rendered through a proxy (`SurfaceContact`)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import TOOL_LEN, positive, unit, vec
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
    """One surface rendered through a proxy. State: `in_contact`, `proxy`, `normal`, `force`.

    The per-tick math is one compiled call (`_kernels.surface_contact`) on arrays bound here: the
    surface's parameters, the material's, and the state (in contact, proxy, normal), which lives in
    the slot `_state` rather than the instance dict (it is state, not a parameter: see
    `studio.session.difficulty.carry`)."""

    __slots__ = ("_state", "__dict__")

    def __init__(self, surface: Surface, material: ContactMaterial, tool_radius: float = 0.0):
        global _kernels
        from . import _kernels

        self.surface, self.material, self.tool_radius = surface, material, float(tool_radius)
        kind = getattr(surface, "_kind", None)
        if kind is None:
            raise TypeError(f"{self.name}: a rendered surface must be a Plane, Box, Sphere, Capsule, Cylinder or "
                            f"MeshSurface (got {type(surface).__name__})")
        self._kind, self._params = kind, surface._params
        self._tri, self._bounds, self._links = surface.kernel_arrays() if kind == _kernels.MESH else \
            (_kernels.NO_TRI, _kernels.NO_BOUNDS, _kernels.NO_LINKS)
        m = material
        center = [0.0, 0.0, 0.0] if math.isinf(surface.bounding_radius + self.tool_radius) else \
            np.asarray(surface.center, dtype=float).tolist()
        self._material = np.array([m.stiffness_n_per_m, m.damping_n_s_per_m, m.static_friction, m.kinetic_friction,
                                   m.rolling_resistance, self.tool_radius, surface.bounding_radius + self.tool_radius,
                                   *center], dtype=float)
        self._state = np.zeros(7)
        self.reset()
        scratch = np.zeros(7)  # compile (or load numba's disk cache) here, not on the first haptic tick
        self._step(scratch, np.zeros(TOOL_LEN), np.zeros(3), np.zeros(6))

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
        self._state[:] = 0.0
        self.force = np.zeros(3)

    @property
    def in_contact(self) -> bool:
        return bool(self._state[0])

    @property
    def proxy(self) -> np.ndarray | None:
        """The proxy (the tool sphere's centre held on the surface), base frame; None out of contact."""
        return self._state[1:4].copy() if self._state[0] else None

    @property
    def normal(self) -> np.ndarray | None:
        """The outward surface normal at the proxy; None out of contact."""
        return self._state[4:7].copy() if self._state[0] else None

    def render(self, tool: ToolState) -> np.ndarray:
        """Force (3,) on the tool from this surface."""
        force = np.empty(3)
        self._step(self._state, pack_tool(tool), force, np.zeros(6))
        self.force = force
        return force

    def _render_into(self, tool: np.ndarray, wrench: np.ndarray) -> None:
        """`render` from the renderer's tool buffer, the force also added to wrench[0:3]."""
        force = np.empty(3)
        _kernels.surface_contact(self._kind, self._params, self._tri, self._bounds, self._links, self._material,
                                 self._state, tool, force, wrench)
        self.force = force

    def _step(self, state, tool, force, wrench) -> None:
        _kernels.surface_contact(self._kind, self._params, self._tri, self._bounds, self._links, self._material,
                                 state, tool, force, wrench)


_kernels = None  # the compiled kernels, imported by the first object built that needs them


def pack_tool(tool: ToolState) -> np.ndarray:
    """A `ToolState` as the kernels' tool buffer (position, velocity, roller axis, has a roller)."""
    buf = np.zeros(TOOL_LEN)
    buf[0:3], buf[3:6] = tool.position, tool.velocity
    if tool.roller_axis is not None:
        buf[6:9], buf[9] = tool.roller_axis, 1.0
    return buf
