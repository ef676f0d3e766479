"""A shelf unit with evenly spaced levels: the targets of FCE lifts (floor, waist, shoulder)."""

from __future__ import annotations

from assets.base import Affordance, ParamError, ParamSpec
from assets.layout import DARK_STEEL, FACE_UP, WOOD, LayoutAsset, Link, Part
from assets.registry import register

BOARD_M = 0.02
POST_M = 0.03
MAX_TOP_M = 2.2


class Shelf(LayoutAsset):
    id = "shelf"
    display_name = "Shelf"
    category = "furniture"
    description = ("An open shelf unit, open at the front (+x), with `levels` boards: the first at "
                   "`first_level_m`, the rest every `level_spacing_m`. Each board is a support surface.")
    params = (
        ParamSpec("levels", 3, "", 1, 8, "number of boards"),
        ParamSpec("first_level_m", 0.3, "m", 0.0, 1.5, "floor to the top of the lowest board"),
        ParamSpec("level_spacing_m", 0.45, "m", 0.15, 1.0, "vertical distance between boards"),
        ParamSpec("width_m", 1.0, "m", 0.3, 2.5, "extent along y"),
        ParamSpec("depth_m", 0.4, "m", 0.2, 1.0, "extent along x"),
        ParamSpec("mass_kg", 30.0, "kg", 2.0, 300.0, "mass of the unit"),
        ParamSpec("friction", 0.6, "", 0.05, 2.0, "sliding friction of the boards"),
    )

    def check_together(self, p) -> None:
        top = self.level_heights(p)[-1]
        if top > MAX_TOP_M:
            raise ParamError("level_spacing_m", f"puts the top level at {top:g} m; it must be at most {MAX_TOP_M:g} m "
                                                "(lower first_level_m, level_spacing_m or levels)")

    @staticmethod
    def level_heights(p) -> list[float]:
        """Floor to the top of each board, lowest first (m)."""
        return [p["first_level_m"] + i * p["level_spacing_m"] for i in range(int(p["levels"]))]

    def layout(self, p) -> Link:
        w, d = p["width_m"], p["depth_m"]
        heights = self.level_heights(p)
        top = heights[-1] + 0.05
        parts = []
        for name, sx, sy in (("front_left", 1, 1), ("front_right", 1, -1), ("back_left", -1, 1),
                             ("back_right", -1, -1)):
            parts.append(Part(f"post_{name}", "box", (POST_M, POST_M, top),
                              (sx * (d / 2 - POST_M / 2), sy * (w / 2 - POST_M / 2), top / 2), rgba=DARK_STEEL))
        for i, z in enumerate(heights, start=1):
            board_z = max(z - BOARD_M / 2, BOARD_M / 2)
            parts.append(Part(f"level_{i}", "box", (d - 2 * POST_M, w - 2 * POST_M, BOARD_M),
                              (0.0, 0.0, board_z), rgba=WOOD, friction=p["friction"]))
        return Link("shelf", tuple(parts), p["mass_kg"])

    def affordances(self, p) -> list[Affordance]:
        size = (p["depth_m"] - 2 * POST_M, p["width_m"] - 2 * POST_M)
        return [Affordance("support", f"level_{i}", (0.0, 0.0, max(z, BOARD_M)), FACE_UP, size,
                           data={"height_m": max(z, BOARD_M), "level": i, "geom": f"level_{i}"})
                for i, z in enumerate(self.level_heights(p), start=1)]


register(Shelf())
