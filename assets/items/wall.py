"""A wall panel (or the AR screen of thesis ch. 7) with a paintable front face."""

from __future__ import annotations

from assets.base import Affordance, ParamSpec
from assets.layout import DARK_WOOD, FACE_OUT_X, WHITE, LayoutAsset, Link, Part
from assets.registry import register

PAINT_LAYER_M = 0.002  # thickness of the paintable skin on the front of the board


class WallPanel(LayoutAsset):
    id = "wall_panel"
    display_name = "Wall panel"
    category = "FCE"
    description = ("An upright board whose front face is paintable with the roller tool. The default is "
                   "the thesis's painting screen (ch. 7): 85 cm tall and 56 cm wide, standing on a table.")
    params = (
        ParamSpec("width_m", 0.56, "m", 0.2, 3.0, "width of the paintable face"),
        ParamSpec("height_m", 0.85, "m", 0.2, 2.5, "height of the paintable face"),
        ParamSpec("thickness_m", 0.03, "m", 0.01, 0.2, "thickness of the board"),
        ParamSpec("bottom_m", 0.05, "m", 0.0, 1.5, "height of the face's lower edge above the item origin"),
        ParamSpec("mass_kg", 8.0, "kg", 0.5, 100.0, "mass of the panel and its feet"),
        ParamSpec("friction", 0.6, "", 0.05, 2.0, "sliding friction of the face against a tool"),
        ParamSpec("stiffness_n_per_m", 3000.0, "N/m", 500.0, 10000.0, "how stiff the face feels (rendered contact)"),
    )

    def layout(self, p) -> Link:
        w, h, t, z0 = p["width_m"], p["height_m"], p["thickness_m"], p["bottom_m"]
        foot_depth = max(0.25, 4 * t)
        parts = [
            Part("board", "box", (t, w, h), (0.0, 0.0, z0 + h / 2), rgba=DARK_WOOD),
            Part("paint_face", "box", (PAINT_LAYER_M, w, h), (t / 2 + PAINT_LAYER_M / 2, 0.0, z0 + h / 2),
                 rgba=WHITE, friction=p["friction"]),
        ]
        if z0 > 0:  # two feet carry the board up to its lower edge
            for side, y in (("left", w / 2 - 0.03), ("right", -w / 2 + 0.03)):
                parts.append(Part(f"foot_{side}", "box", (foot_depth, 0.04, z0), (0.0, y, z0 / 2), rgba=DARK_WOOD))
        return Link("panel", tuple(parts), p["mass_kg"])

    def affordances(self, p) -> list[Affordance]:
        w, h, t, z0 = p["width_m"], p["height_m"], p["thickness_m"], p["bottom_m"]
        face = (t / 2 + PAINT_LAYER_M, 0.0, z0 + h / 2)
        return [
            Affordance("paintable", "paint_face", face, FACE_OUT_X, (w, h),
                       data={"geom": "paint_face", "axes": "x along the width (+y), y up (+z), z out (+x)"}),
            Affordance("contact", "paint_face", face, FACE_OUT_X, (w, h),
                       data={"geom": "paint_face", "friction": p["friction"]}),
        ]


register(WallPanel())
