"""The paint roller of thesis ch. 7, held by the robot's flange."""

from __future__ import annotations

from assets.base import Affordance, ParamError, ParamSpec
from assets.layout import ALONG_X, FOAM, HANDLE, STEEL, IDENTITY, JointSpec, LayoutAsset, Link, Part, frame_quat
from assets.registry import register

MOUNT_THICKNESS_M = 0.01
SHAFT_RADIUS_M = 0.012


class PaintRoller(LayoutAsset):
    id = "paint_roller"
    display_name = "Paint roller"
    category = "tool"
    is_tool = True
    description = ("A paint roller on the robot flange (thesis ch. 7): a straight arm along the approach "
                   "axis, a fork, and a foam roller whose axis is the flange's x axis. The roller geom "
                   "touches the wall's paintable face; scoring counts those contacts.")
    params = (
        ParamSpec("roller_radius_m", 0.035, "m", 0.015, 0.08, "radius of the foam roller"),
        ParamSpec("roller_width_m", 0.18, "m", 0.05, 0.35, "length of the foam roller"),
        ParamSpec("arm_length_m", 0.15, "m", 0.05, 0.5, "flange face to roller axis, along +z"),
        ParamSpec("mass_kg", 0.4, "kg", 0.05, 3.0, "mass of the whole tool"),
        ParamSpec("spins", True, "", description="the roller turns freely about its axis"),
        ParamSpec("friction", 0.8, "", 0.05, 2.0, "sliding friction of the foam"),
    )

    def check_together(self, p) -> None:
        if p["arm_length_m"] < p["roller_radius_m"] + 0.03:
            raise ParamError("arm_length_m", f"must be at least roller_radius_m + 0.03 m "
                                             f"({p['roller_radius_m'] + 0.03:g} m) so the fork fits")

    def layout(self, p) -> Link:
        r, w, arm = p["roller_radius_m"], p["roller_width_m"], p["arm_length_m"]
        fork_w = w + 0.03
        cross_z = arm - r - 0.012  # the fork's crossbar clears the foam
        shaft = cross_z - MOUNT_THICKNESS_M
        frame_parts = [
            Part("mount", "cylinder", (0.035, MOUNT_THICKNESS_M), (0.0, 0.0, MOUNT_THICKNESS_M / 2), rgba=STEEL),
            Part("arm", "cylinder", (SHAFT_RADIUS_M, shaft), (0.0, 0.0, MOUNT_THICKNESS_M + shaft / 2),
                 rgba=HANDLE),
            Part("fork", "box", (fork_w + 0.008, 0.012, 0.008), (0.0, 0.0, cross_z), rgba=STEEL),
        ]
        for side, sx in (("left", 1), ("right", -1)):
            frame_parts.append(Part(f"fork_{side}", "box", (0.008, 0.012, arm - cross_z),
                                    (sx * fork_w / 2, 0.0, (arm + cross_z) / 2), rgba=STEEL))
        roller_mass = 0.25 * p["mass_kg"]
        roller = Link("roller_body", (Part("roller", "cylinder", (r, w), (0.0, 0.0, 0.0), ALONG_X, FOAM,
                                           friction=p["friction"]),),
                      roller_mass, pos=(0.0, 0.0, arm),
                      joints=(JointSpec("roller_spin", "hinge", (1.0, 0.0, 0.0), (0.0, 0.0), damping=1e-4, limited=False),)
                      if p["spins"] else ())
        return Link("frame", tuple(frame_parts), p["mass_kg"] - roller_mass, children=(roller,))

    def affordances(self, p) -> list[Affordance]:
        r, w, arm = p["roller_radius_m"], p["roller_width_m"], p["arm_length_m"]
        aff = [
            Affordance("mount", "flange", (0.0, 0.0, 0.0), IDENTITY, data={"mass_kg": p["mass_kg"]}),
            Affordance("contact", "roller", (0.0, 0.0, arm + r), frame_quat((1, 0, 0), (0, 0, 1)), (w, 2 * r),
                       data={"geom": "roller", "radius_m": r, "width_m": w}),  # on the frame: it does not spin
        ]
        if p["spins"]:
            aff.append(Affordance("joint", "roller_spin", joint="roller_spin",
                                  data={"type": "hinge", "axis": [1, 0, 0], "free": True}))
        return aff


register(PaintRoller())
