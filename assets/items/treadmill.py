"""The treadmill of thesis ch. 4 with a waist harness hoisted in one DOF (vertical) by the robot through a
rope over a pulley on a gantry at the back."""

from __future__ import annotations

from assets.base import Affordance, ParamSpec
from assets.layout import (ALONG_Y, DARK_STEEL, FACE_UP, FOAM, RUBBER, STEEL, IDENTITY, JointSpec, LayoutAsset,
                           Link, Part)
from assets.registry import register

RAIL_M = 0.04


class TreadmillHarness(LayoutAsset):
    id = "treadmill_harness"
    display_name = "Treadmill with harness hoist"
    category = "ADL"
    description = ("A treadmill (the patient walks towards +x, the belt runs towards -x) with a gantry at its "
                   "back. A waist harness hangs from a rope over the gantry's pulley and slides only "
                   "vertically (thesis ch. 4: hoisted in 1 DOF by the robot); the rope's end is the robot's "
                   "attachment site.")
    params = (
        ParamSpec("belt_length_m", 1.5, "m", 0.8, 2.5, "walking length along x"),
        ParamSpec("belt_width_m", 0.5, "m", 0.3, 1.0, "belt width along y"),
        ParamSpec("deck_height_m", 0.2, "m", 0.05, 0.4, "floor to the belt surface"),
        ParamSpec("belt_speed_m_per_s", 0.8, "m/s", 0.0, 3.0, "belt speed (the belt surface moves towards -x)"),
        ParamSpec("harness_height_m", 1.0, "m", 0.5, 1.4, "belt surface to the harness (waist) when lowest"),
        ParamSpec("hoist_travel_m", 0.15, "m", 0.01, 0.5, "how far the hoist can lift the harness"),
        ParamSpec("harness_mass_kg", 1.0, "kg", 0.2, 10.0, "mass of the harness"),
        ParamSpec("frame_mass_kg", 80.0, "kg", 10.0, 300.0, "mass of treadmill and gantry"),
        ParamSpec("belt_friction", 0.9, "", 0.05, 2.0, "sliding friction of the belt"),
    )

    def layout(self, p) -> Link:
        length, width, deck = p["belt_length_m"], p["belt_width_m"], p["deck_height_m"]
        gantry_x = -length / 2 - 0.15
        top = deck + p["harness_height_m"] + p["hoist_travel_m"] + 0.35
        parts = [
            Part("deck", "box", (length + 0.2, width + 0.2, deck - 0.01), (0.0, 0.0, (deck - 0.01) / 2),
                 rgba=DARK_STEEL),
            Part("belt", "box", (length, width, 0.01), (0.0, 0.0, deck - 0.005), rgba=RUBBER,
                 friction=p["belt_friction"], surface_velocity=(-p["belt_speed_m_per_s"], 0.0, 0.0)),
        ]
        for side, sy in (("left", 1), ("right", -1)):
            y = sy * (width / 2 + 0.1 + RAIL_M / 2)
            parts.append(Part(f"gantry_post_{side}", "box", (RAIL_M, RAIL_M, top), (gantry_x, y, top / 2), rgba=STEEL))
            parts.append(Part(f"handrail_{side}", "box", (length * 0.6, RAIL_M / 2, RAIL_M / 2),
                              (length * 0.1, y, deck + 0.9), rgba=STEEL, contact=False))
            parts.append(Part(f"handrail_post_{side}", "box", (RAIL_M / 2, RAIL_M / 2, 0.9),
                              (length * 0.4 - RAIL_M / 4, y, deck + 0.45), rgba=STEEL, contact=False))
        span = width + 0.2 + 2 * RAIL_M
        parts.append(Part("gantry_beam", "box", (RAIL_M, span, RAIL_M), (gantry_x, 0.0, top + RAIL_M / 2), rgba=STEEL))
        parts.append(Part("pulley", "cylinder", (0.05, 0.03), (gantry_x + RAIL_M / 2 + 0.05, 0.0, top - 0.05),
                          ALONG_Y, DARK_STEEL, contact=False))
        harness = Link("harness", (
            Part("harness_belt", "box", (0.05, 0.4, 0.12), (-0.12, 0.0, 0.0), rgba=FOAM, contact=False),
            Part("harness_strap", "box", (0.02, 0.02, 0.25), (-0.12, 0.0, 0.185), rgba=RUBBER, contact=False),
        ), p["harness_mass_kg"], pos=(0.0, 0.0, deck + p["harness_height_m"]),
            joints=(JointSpec("hoist", "slide", (0.0, 0.0, 1.0), (0.0, p["hoist_travel_m"]), damping=2.0),))
        return Link("treadmill", tuple(parts), p["frame_mass_kg"], children=(harness,))

    def affordances(self, p) -> list[Affordance]:
        deck, waist = p["deck_height_m"], p["deck_height_m"] + p["harness_height_m"]
        hoist = self.layout(p).children[0].joints[0]
        return [
            Affordance("stance", "belt", (0.0, 0.0, deck), IDENTITY, (p["belt_length_m"], p["belt_width_m"]),
                       data={"facing": [1, 0, 0], "belt_speed_m_per_s": p["belt_speed_m_per_s"]}),
            Affordance("support", "belt", (0.0, 0.0, deck), FACE_UP, (p["belt_length_m"], p["belt_width_m"]),
                       data={"geom": "belt", "height_m": deck}),
            Affordance("mount", "rope", (-0.12, 0.0, waist + 0.31), IDENTITY,
                       data={"link": "harness", "note": "rope end the robot hoists; pulls along +z only"}),
            Affordance("joint", "hoist", joint="hoist", data=hoist.describe()),
        ]


register(TreadmillHarness())
