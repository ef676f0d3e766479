"""A self-closing door: a leaf on a vertical hinge with a closing spring (an ADL item)."""

from __future__ import annotations

import math

from assets.base import Affordance, ParamError, ParamSpec
from assets.layout import (ALONG_Y, APPROACH_FROM_FRONT, DARK_WOOD, HANDLE, WOOD, JointSpec, LayoutAsset, Link,
                           Part)
from assets.registry import register

FRAME_M = 0.05  # side of the jamb and header sections
CLEARANCE_M = 0.004


class SelfClosingDoor(LayoutAsset):
    id = "self_closing_door"
    display_name = "Self-closing door"
    category = "ADL"
    description = ("A door in its frame. The leaf hangs on a vertical hinge at its +y edge and opens "
                   "towards the patient (+x); a torsion spring closes it, the hinge adds damping and friction.")
    params = (
        ParamSpec("width_m", 0.8, "m", 0.4, 1.2, "width of the leaf"),
        ParamSpec("height_m", 2.0, "m", 0.6, 2.5, "height of the leaf"),
        ParamSpec("thickness_m", 0.04, "m", 0.01, 0.08, "thickness of the leaf"),
        ParamSpec("leaf_mass_kg", 15.0, "kg", 1.0, 60.0, "mass of the leaf"),
        ParamSpec("frame_mass_kg", 10.0, "kg", 1.0, 100.0, "mass of the frame"),
        ParamSpec("spring_n_m_per_rad", 8.0, "N m/rad", 0.0, 200.0, "closing spring stiffness"),
        ParamSpec("spring_preload_rad", 0.3, "rad", 0.0, math.pi, "spring torque at closed = stiffness x preload"),
        ParamSpec("damping_n_m_s_per_rad", 4.0, "N m s/rad", 0.0, 100.0, "hinge damping"),
        ParamSpec("hinge_friction_n_m", 0.5, "N m", 0.0, 20.0, "hinge Coulomb friction"),
        ParamSpec("max_open_rad", math.radians(100), "rad", 0.1, math.radians(170), "stop of the opened door"),
        ParamSpec("handle_height_m", 1.0, "m", 0.3, 2.0, "floor to the handle"),
    )

    def check_together(self, p) -> None:
        if p["handle_height_m"] > p["height_m"] - 0.05:
            raise ParamError("handle_height_m", f"must be at most height_m - 0.05 m ({p['height_m'] - 0.05:g} m)")

    def layout(self, p) -> Link:
        w, h, t = p["width_m"], p["height_m"], p["thickness_m"]
        half = w / 2 + CLEARANCE_M + FRAME_M / 2
        frame = (
            Part("jamb_hinge", "box", (FRAME_M, FRAME_M, h + CLEARANCE_M), (0.0, half, (h + CLEARANCE_M) / 2),
                 rgba=DARK_WOOD),
            Part("jamb_latch", "box", (FRAME_M, FRAME_M, h + CLEARANCE_M), (0.0, -half, (h + CLEARANCE_M) / 2),
                 rgba=DARK_WOOD),
            Part("header", "box", (FRAME_M, 2 * half + FRAME_M, FRAME_M),
                 (0.0, 0.0, h + CLEARANCE_M + FRAME_M / 2), rgba=DARK_WOOD),
        )
        hinge_y = w / 2
        hx, hy, hz = self._handle_pos(p)
        leaf = (
            Part("leaf", "box", (t, w, h - CLEARANCE_M), (0.0, -w / 2, h / 2 + CLEARANCE_M / 2), rgba=WOOD),
            Part("handle", "capsule", (0.011, 0.1), (hx, hy - hinge_y, hz), ALONG_Y, HANDLE),
            Part("handle_post", "box", (hx - t / 2, 0.02, 0.02), ((hx + t / 2) / 2, hy - hinge_y, hz), rgba=HANDLE),
        )
        hinge = JointSpec("hinge", "hinge", (0.0, 0.0, 1.0), (0.0, p["max_open_rad"]),
                          stiffness=p["spring_n_m_per_rad"], springref=-p["spring_preload_rad"],
                          damping=p["damping_n_m_s_per_rad"],
                          frictionloss=p["hinge_friction_n_m"])
        moving = Link("leaf", leaf, p["leaf_mass_kg"], pos=(0.0, hinge_y, 0.0), joints=(hinge,))
        return Link("frame", frame, p["frame_mass_kg"], children=(moving,))

    def _handle_pos(self, p):
        return (p["thickness_m"] / 2 + 0.06, -p["width_m"] / 2 + 0.08, p["handle_height_m"])

    def affordances(self, p) -> list[Affordance]:
        hinge = self.layout(p).children[0].joints[0]
        return [
            Affordance("grasp", "handle", self._handle_pos(p), APPROACH_FROM_FRONT, data={"link": "leaf"}),
            Affordance("joint", "hinge", joint="hinge", data=hinge.describe()),
            Affordance("spring", "closer", joint="hinge",
                       data={"stiffness_n_m_per_rad": p["spring_n_m_per_rad"],
                             "rest_angle_rad": -p["spring_preload_rad"], "pulls": "closed"}),
        ]


register(SelfClosingDoor())
