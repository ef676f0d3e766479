"""The renderer: tool kinematics in, wrench out. Sums its contact elements (surfaces, grasped
objects), each checked against Colgate's passivity bound."""
from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np

from ..passivity import require_passive
from ..robot.rotations import rotation_rows
from .from_model import surfaces_from_model
from .geometry import matvec3, positive, unit
from .proxy import ContactMaterial, SurfaceContact, Tool, ToolState
from .shapes import Surface


class ContactElement(Protocol):
    name: str
    stiffness: float
    damping: float
    force: np.ndarray

    def render(self, tool: ToolState) -> np.ndarray: ...
    def reset(self) -> None: ...


class ContactRenderer:
    """Sum of contact elements (surfaces, grasped objects) felt at the tool.

    dt: the rendering period (s). device_damping: the translational damping (N s/m) of the device the
    environment is coupled to (the admittance damping); every element must satisfy Colgate's bound
    device_damping > K dt/2 + |B| or the constructor raises `PassivityError` naming it.
    """

    def __init__(self, elements: Sequence[ContactElement], dt: float, device_damping: float, tool: Tool = Tool()):
        self.elements = list(elements)
        self.dt, self.tool = positive(dt, "dt"), tool
        self.device_damping = positive(device_damping, "device_damping", allow_zero=True)
        for i, el in enumerate(self.elements):
            require_passive(el.stiffness, el.damping, self.dt, self.device_damping, where=f"contacts[{i}] ({el.name})")
        self._offset = np.asarray(tool.offset_m, dtype=float)
        self._offset_floats = self._offset.tolist()
        self._roller = None if tool.roller_axis is None else unit(tool.roller_axis, "tool.roller_axis")
        self.tool_state = ToolState(np.zeros(3), np.zeros(3))

    @classmethod
    def for_surfaces(cls, surfaces: Sequence[Surface], material: ContactMaterial, dt: float, device_damping: float,
                     tool: Tool = Tool()) -> "ContactRenderer":
        return cls([SurfaceContact(s, material, tool.radius_m) for s in surfaces], dt, device_damping, tool)

    @classmethod
    def from_model(cls, model, data, prefix: str, material: ContactMaterial, dt: float, device_damping: float,
                   tool: Tool = Tool(), frame_body: str | None = "robot/base") -> "ContactRenderer":
        """Render the surfaces of the geoms of a compiled MuJoCo model whose names start with
        `prefix`, expressed in the arm's base frame (`frame_body`) as the driver's state is."""
        surfaces = surfaces_from_model(model, data, prefix, frame_body)
        return cls.for_surfaces(surfaces, material, dt, device_damping, tool)

    def reset(self) -> None:
        for el in self.elements:
            el.reset()

    def tool_point(self, flange_pos, flange_quat, flange_twist) -> ToolState:
        rot = rotation_rows(flange_quat)
        r0, r1, r2 = matvec3(rot, self._offset_floats)
        p0, p1, p2 = np.asarray(flange_pos, dtype=float).tolist()
        v0, v1, v2, w0, w1, w2 = np.asarray(flange_twist, dtype=float).tolist()
        pos = np.array([p0 + r0, p1 + r1, p2 + r2])
        vel = np.array([v0 + (w1 * r2 - w2 * r1), v1 + (w2 * r0 - w0 * r2), v2 + (w0 * r1 - w1 * r0)])
        axis = None if self._roller is None else np.array(matvec3(rot, self._roller.tolist()))
        return ToolState(pos, vel, axis)

    def render(self, flange_pos, flange_quat, flange_twist) -> np.ndarray:
        """Wrench (6,) on the tool: force (N) and torque (N m) about the flange origin, base axes.
        flange_twist: (6,) linear (m/s) then angular (rad/s) velocity of the flange, base axes."""
        tool = self.tool_point(flange_pos, flange_quat, flange_twist)
        self.tool_state = tool
        f0 = f1 = f2 = 0.0
        for el in self.elements:
            e0, e1, e2 = el.render(tool).tolist()
            f0, f1, f2 = f0 + e0, f1 + e1, f2 + e2
        (t0, t1, t2), (p0, p1, p2) = tool.position.tolist(), np.asarray(flange_pos, dtype=float).tolist()
        r0, r1, r2 = t0 - p0, t1 - p1, t2 - p2  # lever from the flange origin
        return np.array([f0, f1, f2, r1 * f2 - r2 * f1, r2 * f0 - r0 * f2, r0 * f1 - r1 * f0])

    @property
    def in_contact(self) -> bool:
        return any(getattr(el, "in_contact", False) or np.any(el.force) for el in self.elements)
