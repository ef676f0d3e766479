"""A weighted crate with two handles, as lifted in FCE protocols such as the PILE."""

from __future__ import annotations

from assets.base import Affordance, ParamSpec
from assets.layout import ALONG_X, FACE_UP, HANDLE, PLASTIC_GREEN, LayoutAsset, Link, Part, frame_quat
from assets.registry import register

WALL_M = 0.008
HANDLE_RADIUS_M = 0.012


class Crate(LayoutAsset):
    id = "crate"
    display_name = "Weighted crate"
    category = "FCE"
    description = ("An open crate lifted by the handles on its two short ends (along y). Its mass is the "
                   "whole crate's, load included, as set for each lift stage.")
    params = (
        ParamSpec("mass_kg", 5.0, "kg", 0.5, 25.0, "total mass of the crate and its load"),
        ParamSpec("length_m", 0.4, "m", 0.2, 0.8, "extent along y, handle to handle"),
        ParamSpec("width_m", 0.3, "m", 0.15, 0.6, "extent along x"),
        ParamSpec("height_m", 0.25, "m", 0.1, 0.5, "extent along z"),
        ParamSpec("friction", 0.6, "", 0.05, 2.0, "sliding friction of the crate"),
    )

    def layout(self, p) -> Link:
        length, width, h = p["length_m"], p["width_m"], p["height_m"]
        mu = p["friction"]
        parts = [
            Part("floor", "box", (width, length, WALL_M), (0.0, 0.0, WALL_M / 2), rgba=PLASTIC_GREEN, friction=mu),
            Part("wall_front", "box", (WALL_M, length, h - WALL_M), (width / 2 - WALL_M / 2, 0.0, (h + WALL_M) / 2),
                 rgba=PLASTIC_GREEN, friction=mu),
            Part("wall_back", "box", (WALL_M, length, h - WALL_M), (-width / 2 + WALL_M / 2, 0.0, (h + WALL_M) / 2),
                 rgba=PLASTIC_GREEN, friction=mu),
        ]
        for side, sy in (("left", 1), ("right", -1)):
            parts.append(Part(f"wall_{side}", "box", (width - 2 * WALL_M, WALL_M, h - WALL_M),
                              (0.0, sy * (length / 2 - WALL_M / 2), (h + WALL_M) / 2), rgba=PLASTIC_GREEN,
                              friction=mu))
            parts.append(Part(f"handle_{side}", "capsule", (HANDLE_RADIUS_M, 0.6 * width),
                              self._handle_pos(p, sy), ALONG_X, HANDLE, friction=mu))
        return Link("crate", tuple(parts), p["mass_kg"])

    def _handle_pos(self, p, sy):
        return (0.0, sy * (p["length_m"] / 2 + HANDLE_RADIUS_M), p["height_m"] - 0.04)

    def affordances(self, p) -> list[Affordance]:
        aff = []
        for side, sy in (("left", 1), ("right", -1)):
            # the hand comes in from outside the end wall, fingers along x
            aff.append(Affordance("grasp", side, self._handle_pos(p, sy), frame_quat((1, 0, 0), (0, -sy, 0)),
                                  data={"mass_kg": p["mass_kg"]}))
        inner = (p["width_m"] - 2 * WALL_M, p["length_m"] - 2 * WALL_M)
        aff.append(Affordance("support", "inside", (0.0, 0.0, WALL_M), FACE_UP, inner))
        aff.append(Affordance("contact", "bottom", (0.0, 0.0, 0.0), frame_quat((0, 1, 0), (0, 0, -1)),
                              (p["width_m"], p["length_m"]), data={"geom": "floor"}))
        return aff


register(Crate())
