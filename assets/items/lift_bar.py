"""A weighted lifting bar for FCE floor-to-waist and waist-to-shoulder lifts with both hands."""

from __future__ import annotations

from assets.base import Affordance, ParamError, ParamSpec
from assets.layout import ALONG_Y, APPROACH_FROM_ABOVE, DARK_STEEL, FACE_UP, STEEL, LayoutAsset, Link, Part
from assets.registry import register


class LiftBar(LayoutAsset):
    id = "lift_bar"
    display_name = "Weighted lift bar"
    category = "FCE"
    description = ("A bar along y with a weight disc at each end, resting on the discs; lifted with both "
                   "hands at the two grips (overhand, from above).")
    params = (
        ParamSpec("mass_kg", 10.0, "kg", 1.0, 45.0, "total mass of the bar and weights"),
        ParamSpec("length_m", 0.8, "m", 0.4, 1.8, "length of the bar"),
        ParamSpec("bar_diameter_m", 0.03, "m", 0.02, 0.05, "diameter of the bar"),
        ParamSpec("disc_diameter_m", 0.25, "m", 0.1, 0.45, "diameter of the weight discs"),
        ParamSpec("grip_spacing_m", 0.5, "m", 0.2, 1.2, "distance between the two grips"),
    )

    def check_together(self, p) -> None:
        if p["grip_spacing_m"] > p["length_m"] - 0.15:
            raise ParamError("grip_spacing_m", f"must be at most length_m - 0.15 m ({p['length_m'] - 0.15:g} m)")

    def layout(self, p) -> Link:
        length, r_disc = p["length_m"], p["disc_diameter_m"] / 2
        parts = [Part("bar", "cylinder", (p["bar_diameter_m"] / 2, length), (0.0, 0.0, r_disc), ALONG_Y, STEEL,
                      friction=1.0)]
        for side, sy in (("left", 1), ("right", -1)):
            parts.append(Part(f"disc_{side}", "cylinder", (r_disc, 0.04), (0.0, sy * (length / 2 - 0.03), r_disc),
                              ALONG_Y, DARK_STEEL))
        return Link("lift_bar", tuple(parts), p["mass_kg"])

    def affordances(self, p) -> list[Affordance]:
        z = p["disc_diameter_m"] / 2
        aff = [Affordance("grasp", side, (0.0, sy * p["grip_spacing_m"] / 2, z), APPROACH_FROM_ABOVE,
                          data={"mass_kg": p["mass_kg"]}) for side, sy in (("left", 1), ("right", -1))]
        aff.append(Affordance("contact", "bottom", (0.0, 0.0, 0.0), FACE_UP, (0.04, p["length_m"])))
        return aff


register(LiftBar())
