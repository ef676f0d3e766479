"""The renderer: tool kinematics in, wrench out. Sums its contact elements (surfaces, grasped
objects), each checked against Colgate's passivity bound."""
from __future__ import annotations

from typing import Protocol, Sequence

import numpy as np

from ..passivity import require_passive
from .from_model import surfaces_from_model
from .geometry import TOOL_LEN, positive, unit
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
        global _kernels
        from . import _kernels

        self._offset = np.asarray(tool.offset_m, dtype=float)
        self._roller = None if tool.roller_axis is None else unit(tool.roller_axis, "tool.roller_axis")
        self._roller_arg = np.zeros(3) if self._roller is None else self._roller
        self.tool_state = ToolState(np.zeros(3), np.zeros(3))
        buf = np.zeros(TOOL_LEN)  # compile (or load numba's disk cache) here, not on the first haptic tick
        _kernels.tool_point(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(6), self._offset, self._roller_arg,
                            self._roller is not None, buf)
        _kernels.wrench_torque(buf, np.zeros(6))
        _kernels.add_force(buf, np.zeros(6), np.zeros(3))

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
        return self._tool(np.empty(TOOL_LEN), flange_pos, flange_quat, flange_twist)

    def _tool(self, buf, flange_pos, flange_quat, flange_twist) -> ToolState:
        """The tool point into `buf` (the kernels' tool buffer) and as a `ToolState` of views of it."""
        roller = self._roller
        try:  # as they are: the kernel's signature takes any 1-D float64 array, and nothing else
            _kernels.tool_point(flange_pos, flange_quat, flange_twist, self._offset, self._roller_arg, roller is not None,
                                buf)
        except TypeError:  # other sequences of numbers: as float64 arrays
            _kernels.tool_point(*(np.asarray(v, dtype=float).reshape(-1) for v in (flange_pos, flange_quat, flange_twist)),
                                self._offset, self._roller_arg, roller is not None, buf)
        return ToolState(buf[0:3], buf[3:6], None if roller is None else buf[6:9])

    def render(self, flange_pos, flange_quat, flange_twist) -> np.ndarray:
        """Wrench (6,) on the tool: force (N) and torque (N m) about the flange origin, base axes.
        flange_twist: (6,) linear (m/s) then angular (rad/s) velocity of the flange, base axes."""
        buf = np.empty(TOOL_LEN)
        tool = self.tool_state = self._tool(buf, flange_pos, flange_quat, flange_twist)
        wrench = np.zeros(6)
        for el in self.elements:
            # the class's own compiled path: not a wrapper's delegated attribute, nor a subclass's (whose
            # `render` may differ)
            fast = type(el).__dict__.get("_render_into")
            if fast is not None:  # compiled: the force straight into the sum
                fast(el, buf, wrench)
            else:
                _kernels.add_force(buf, wrench, np.asarray(el.render(tool), dtype=float))
        if not self.elements:  # else each element left the torque of the sum so far
            _kernels.wrench_torque(buf, wrench)
        return wrench

    @property
    def in_contact(self) -> bool:
        return any(getattr(el, "in_contact", False) or np.any(el.force) for el in self.elements)


_kernels = None  # the compiled kernels, imported by the first renderer built
