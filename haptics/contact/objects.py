"""Virtual task objects felt through a grasp: 1-DOF dynamics (a drawer or a lifted bar on a
prismatic axis, a door on a hinge) with spring, damping, Coulomb friction and end stops, coupled
to the tool by a spring-damper."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..robot.rotations import axis_angle_matrix
from .geometry import TOOL_LEN, cross, positive, unit, vec
from .proxy import ToolState, pack_tool


@dataclass(frozen=True)
class OneDofParams:
    """m s'' + b s' + k (s - rest) = u + bias - friction, within [lower, upper] (inelastic stops).

    mass (kg, or kg m^2 for a hinge), stiffness (N/m or N m/rad), damping (N s/m or N m s/rad),
    Coulomb friction static/kinetic (N or N m), a constant bias (e.g. -m g for a lifted bar).
    """

    mass: float
    stiffness: float = 0.0
    rest: float = 0.0
    damping: float = 0.0
    static_friction: float = 0.0
    kinetic_friction: float | None = None
    bias: float = 0.0
    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self):
        positive(self.mass, "mass")
        positive(self.stiffness, "stiffness", allow_zero=True)
        positive(self.damping, "damping", allow_zero=True)
        positive(self.static_friction, "static_friction", allow_zero=True)
        if self.kinetic_friction is None:
            object.__setattr__(self, "kinetic_friction", self.static_friction)
        if not 0 <= self.kinetic_friction <= self.static_friction:
            raise ValueError("kinetic_friction: must be between 0 and static_friction")
        if not self.lower <= self.rest <= self.upper and self.stiffness > 0:
            raise ValueError("rest: must be between lower and upper")
        if not self.lower < self.upper:
            raise ValueError("lower: must be < upper")


class OneDof:
    """Exact zero-order-hold stepping of the linear part (scipy.linalg.expm), Coulomb friction with
    stiction, and end stops. State `s`, `v`.

    The step is one compiled call (`_kernels.one_dof`) on the parameters (`_params`, bound here) and
    the state [s, v], which lives in the slot `_state` rather than the instance dict (it is state,
    not a parameter: see `studio.session.difficulty.carry`)."""

    __slots__ = ("_state", "__dict__")

    def __init__(self, params: OneDofParams, dt: float, s0: float | None = None):
        global _kernels
        from . import _kernels

        self.params, self.dt = params, positive(dt, "dt")
        p = params
        a = np.array([[0.0, 1.0], [-p.stiffness / p.mass, -p.damping / p.mass]])
        aug = np.zeros((3, 3))
        aug[:2, :2], aug[1, 2] = a, 1.0 / p.mass
        phi = expm(aug * self.dt)
        self._ad, self._bd = phi[:2, :2], phi[:2, 2]
        self._params = np.array([p.stiffness, p.rest, p.bias, p.static_friction, p.kinetic_friction, p.lower, p.upper,
                                 *self._ad.reshape(-1).tolist(), *self._bd.tolist()], dtype=float)
        self._state = np.array([float(p.rest if s0 is None else s0), 0.0])
        _kernels.one_dof(self._params, np.zeros(2), 0.0)  # compile (or load numba's disk cache) here, not on the first haptic tick

    s = property(lambda self: float(self._state[0]), lambda self, value: self._state.__setitem__(0, value))
    v = property(lambda self: float(self._state[1]), lambda self, value: self._state.__setitem__(1, value))

    def step(self, force: float) -> None:
        """Advance one dt with the external `force` held constant over the step."""
        _kernels.one_dof(self._params, self._state, float(force))


_kernels = None  # the compiled kernels, imported by the first object built that needs them


@dataclass(frozen=True)
class Coupling:
    """The virtual spring-damper between the tool and a grasped handle (N/m, N s/m)."""

    stiffness_n_per_m: float = 2000.0
    damping_n_s_per_m: float = 5.0

    def __post_init__(self):
        positive(self.stiffness_n_per_m, "coupling.stiffness_n_per_m")
        positive(self.damping_n_s_per_m, "coupling.damping_n_s_per_m", allow_zero=True)


class _GraspedObject:
    """A handle moved by 1-DOF dynamics; the tool holds it through a `Coupling`."""

    def __init__(self, params: OneDofParams, coupling: Coupling, dt: float, name: str):
        self.dynamics = OneDof(params, dt)
        self.coupling, self.name = coupling, name
        self.force = np.zeros(3)

    stiffness = property(lambda self: self.coupling.stiffness_n_per_m)
    damping = property(lambda self: self.coupling.damping_n_s_per_m)

    def reset(self) -> None:
        self.dynamics.s, self.dynamics.v = self.dynamics.params.rest, 0.0
        self.force = np.zeros(3)

    def render(self, tool: ToolState) -> np.ndarray:
        h, hv = self.handle_position(), self.handle_velocity()
        on_handle = self.coupling.stiffness_n_per_m * (tool.position - h) + self.coupling.damping_n_s_per_m * (tool.velocity - hv)
        self.dynamics.step(self._generalized(on_handle))
        self.force = -on_handle
        return self.force


class PrismaticObject(_GraspedObject):
    """A drawer (spring, friction, mass on rails along `axis`) or a lifted bar (gravity as `bias`,
    the support as the lower stop). Handle at `origin + axis * s`."""

    def __init__(self, origin, axis, params: OneDofParams, coupling: Coupling = Coupling(), dt: float = 0.001,
                 name: str = "prismatic"):
        super().__init__(params, coupling, dt, name)
        self.origin, self.axis = vec(origin, 3, f"{name}.origin"), unit(axis, f"{name}.axis")
        self._rail = np.array([*self.origin.tolist(), *self.axis.tolist(), coupling.stiffness_n_per_m,
                               coupling.damping_n_s_per_m], dtype=float)
        _kernels.prismatic(self._rail, self.dynamics._params, np.zeros(2), np.zeros(TOOL_LEN), np.zeros(3),
                           np.zeros(6))  # compile (or load numba's disk cache) here, not on the first haptic tick

    @classmethod
    def drawer(cls, origin, pull_direction, mass_kg=2.0, spring_n_per_m=50.0, friction_n=2.0, travel_m=0.4,
               **kw) -> "PrismaticObject":
        """A self-closing drawer (thesis ch. 5): spring toward closed, Coulomb friction of the rails."""
        params = OneDofParams(mass=mass_kg, stiffness=spring_n_per_m, rest=0.0, static_friction=friction_n,
                              lower=0.0, upper=travel_m)
        return cls(origin, pull_direction, params, name="drawer", **kw)

    @classmethod
    def bar(cls, rest_point, mass_kg=5.0, lift_m=1.0, **kw) -> "PrismaticObject":
        """A bar resting on a support at `rest_point`, lifted straight up: weight plus inertia."""
        params = OneDofParams(mass=mass_kg, bias=-9.81 * mass_kg, lower=0.0, upper=lift_m)
        return cls(rest_point, (0, 0, 1), params, name="bar", **kw)

    def handle_position(self):
        return self.origin + self.axis * self.dynamics.s

    def handle_parts(self) -> tuple:
        """(origin, axis, state): the arrays `handle_position` is made of, kept live (state[0] is s), so
        a compiled caller can form origin + axis * s itself each tick without a new array."""
        return self.origin, self.axis, self.dynamics._state

    def render(self, tool: ToolState) -> np.ndarray:
        """`_GraspedObject.render` compiled (`_kernels.prismatic`; a straight rail: handle = origin + axis s)."""
        force = np.empty(3)
        _kernels.prismatic(self._rail, self.dynamics._params, self.dynamics._state, pack_tool(tool), force, np.zeros(6))
        self.force = force
        return force

    def _render_into(self, tool: np.ndarray, wrench: np.ndarray) -> None:
        """`render` from the renderer's tool buffer, the force also added to wrench[0:3]."""
        force = np.empty(3)
        dynamics = self.dynamics
        _kernels.prismatic(self._rail, dynamics._params, dynamics._state, tool, force, wrench)
        self.force = force

    def handle_velocity(self):
        return self.axis * self.dynamics.v

    def _generalized(self, force_on_handle):
        return float(np.dot(force_on_handle, self.axis))


class HingeObject(_GraspedObject):
    """A door on a hinge through `hinge_point` along `axis`, handle at `handle_offset` from the
    hinge (perpendicular to the axis) when closed; `params` in rotational units (kg m^2, N m/rad)."""

    def __init__(self, hinge_point, axis, handle_offset, params: OneDofParams, coupling: Coupling = Coupling(),
                 dt: float = 0.001, name: str = "hinge"):
        super().__init__(params, coupling, dt, name)
        self.hinge, self.axis = vec(hinge_point, 3, f"{name}.hinge_point"), unit(axis, f"{name}.axis")
        r0 = vec(handle_offset, 3, f"{name}.handle_offset")
        self.r0 = r0 - np.dot(r0, self.axis) * self.axis
        if np.linalg.norm(self.r0) < 1e-6:
            raise ValueError(f"{name}.handle_offset: must have a component perpendicular to the axis")

    @classmethod
    def door(cls, hinge_point, axis, handle_offset, inertia_kg_m2=1.5, spring_nm_per_rad=5.0,
             damping_nm_s_per_rad=0.5, max_angle_rad=math.pi / 2, **kw) -> "HingeObject":
        """A self-closing door: torsional spring and damper, closed at 0, opening to `max_angle_rad`."""
        params = OneDofParams(mass=inertia_kg_m2, stiffness=spring_nm_per_rad, damping=damping_nm_s_per_rad,
                              lower=0.0, upper=max_angle_rad)
        return cls(hinge_point, axis, handle_offset, params, name="door", **kw)

    def _arm(self):
        rot = axis_angle_matrix(self.axis, self.dynamics.s)
        return rot @ self.r0

    def handle_position(self):
        return self.hinge + self._arm()

    def handle_velocity(self):
        return cross(self.axis * self.dynamics.v, self._arm())

    def _generalized(self, force_on_handle):
        return float(np.dot(cross(self._arm(), force_on_handle), self.axis))
