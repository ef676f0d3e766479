"""Footprints on the floor marking where the patient stands, facing +x."""

from __future__ import annotations

from assets.base import Affordance, ParamSpec
from assets.layout import PLASTIC_RED, WHITE, IDENTITY, LayoutAsset, Link, Part
from assets.registry import register

MARK_M = 0.003  # height of the floor marks


class StanceMarker(LayoutAsset):
    id = "stance_marker"
    display_name = "Floor stance marker"
    category = "furniture"
    description = ("Two footprints on the floor where the patient stands, facing +x (towards the task). The "
                   "affected side's foot is drawn red. Visual only: it collides with nothing.")
    params = (
        ParamSpec("stance_width_m", 0.3, "m", 0.1, 0.7, "distance between the feet's centres"),
        ParamSpec("foot_length_m", 0.27, "m", 0.15, 0.35, "length of a footprint"),
        ParamSpec("affected_side", "none", choices=("none", "left", "right"), description="side drawn in red"),
    )

    def layout(self, p) -> Link:
        parts = []
        for side, sy in (("left", 1), ("right", -1)):
            colour = PLASTIC_RED if p["affected_side"] == side else WHITE
            parts.append(Part(f"foot_{side}", "box", (p["foot_length_m"], 0.1, MARK_M),
                              (0.0, sy * p["stance_width_m"] / 2, MARK_M / 2), rgba=colour, contact=False))
        return Link("marker", tuple(parts), 0.1)

    def affordances(self, p) -> list[Affordance]:
        return [Affordance("stance", "feet", (0.0, 0.0, 0.0), IDENTITY, (p["foot_length_m"], p["stance_width_m"]),
                           data={"facing": [1, 0, 0], "affected_side": p["affected_side"]})]


register(StanceMarker())
