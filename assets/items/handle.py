"""A D-shaped grip on the robot flange for the patient's (or therapist's) hand."""

from __future__ import annotations

from assets.base import Affordance, ParamError, ParamSpec
from assets.layout import ALONG_X, HANDLE, STEEL, IDENTITY, LayoutAsset, Link, Part, frame_quat
from assets.registry import register

PLATE_M = 0.01


class HandleGrip(LayoutAsset):
    id = "handle_grip"
    display_name = "Handle grip"
    category = "tool"
    is_tool = True
    description = ("A grip bar across the flange's x axis, held off the flange face by two posts, for a "
                   "hand to hold the robot: the interface of the bar lift, drawer and FCE tasks.")
    params = (
        ParamSpec("grip_diameter_m", 0.035, "m", 0.02, 0.06, "diameter of the grip bar"),
        ParamSpec("grip_length_m", 0.12, "m", 0.08, 0.25, "length of the grip bar"),
        ParamSpec("standoff_m", 0.08, "m", 0.05, 0.3, "flange face to the grip bar's axis"),
        ParamSpec("mass_kg", 0.3, "kg", 0.05, 2.0, "mass of the tool"),
    )

    def check_together(self, p) -> None:
        if p["standoff_m"] < PLATE_M + p["grip_diameter_m"] / 2 + 0.02:
            raise ParamError("standoff_m", "must be at least grip_diameter_m / 2 + 0.03 m so a hand fits")

    def layout(self, p) -> Link:
        r, grip, off = p["grip_diameter_m"] / 2, p["grip_length_m"], p["standoff_m"]
        post = off - PLATE_M
        parts = [
            Part("mount", "box", (grip + 0.04, 0.05, PLATE_M), (0.0, 0.0, PLATE_M / 2), rgba=STEEL),
            Part("grip", "cylinder", (r, grip), (0.0, 0.0, off), ALONG_X, HANDLE, friction=1.0),
        ]
        for side, sx in (("left", 1), ("right", -1)):
            parts.append(Part(f"post_{side}", "box", (0.015, 0.025, post),
                              (sx * (grip / 2 + 0.0075), 0.0, PLATE_M + post / 2), rgba=STEEL))
        return Link("handle", tuple(parts), p["mass_kg"])

    def affordances(self, p) -> list[Affordance]:
        return [
            Affordance("mount", "flange", (0.0, 0.0, 0.0), IDENTITY, data={"mass_kg": p["mass_kg"]}),
            # the hand closes around the bar coming from beyond it, towards the flange (-z)
            Affordance("grasp", "grip", (0.0, 0.0, p["standoff_m"]), frame_quat((1, 0, 0), (0, 0, -1)),
                       (p["grip_length_m"], p["grip_diameter_m"]), data={"geom": "grip"}),
        ]


register(HandleGrip())
