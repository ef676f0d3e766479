"""A table: a support surface for crates, the drawer cabinet or the painting screen."""

from __future__ import annotations

from assets.base import Affordance, ParamSpec
from assets.layout import DARK_STEEL, FACE_UP, WOOD, LayoutAsset, Link, Part
from assets.registry import register

LEG_SIDE_M = 0.05


class Table(LayoutAsset):
    id = "table"
    display_name = "Table"
    category = "furniture"
    description = "A four-legged table. FCE lifts go from the floor to its top (75 cm by default)."
    params = (
        ParamSpec("height_m", 0.75, "m", 0.3, 1.3, "floor to the top surface"),
        ParamSpec("depth_m", 0.6, "m", 0.3, 2.0, "extent along x (front to back)"),
        ParamSpec("width_m", 1.2, "m", 0.3, 3.0, "extent along y (side to side)"),
        ParamSpec("top_thickness_m", 0.03, "m", 0.01, 0.1, "thickness of the top"),
        ParamSpec("mass_kg", 20.0, "kg", 1.0, 200.0, "mass of the table"),
        ParamSpec("friction", 0.7, "", 0.05, 2.0, "sliding friction of the top"),
    )

    def layout(self, p) -> Link:
        h, d, w, t = p["height_m"], p["depth_m"], p["width_m"], p["top_thickness_m"]
        parts = [Part("top", "box", (d, w, t), (0.0, 0.0, h - t / 2), rgba=WOOD, friction=p["friction"])]
        leg_h = h - t
        for name, sx, sy in (("front_left", 1, 1), ("front_right", 1, -1), ("back_left", -1, 1),
                             ("back_right", -1, -1)):
            x, y = sx * (d / 2 - LEG_SIDE_M), sy * (w / 2 - LEG_SIDE_M)
            parts.append(Part(f"leg_{name}", "box", (LEG_SIDE_M, LEG_SIDE_M, leg_h), (x, y, leg_h / 2),
                              rgba=DARK_STEEL))
        return Link("table", tuple(parts), p["mass_kg"])

    def affordances(self, p) -> list[Affordance]:
        return [Affordance("support", "top", (0.0, 0.0, p["height_m"]), FACE_UP, (p["depth_m"], p["width_m"]),
                           data={"height_m": p["height_m"], "geom": "top"})]


register(Table())
