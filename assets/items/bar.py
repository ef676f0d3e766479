"""The cooperative bar of thesis ch. 3: a bar pivoted at the robot's end, lifted at the other end by the
patient, with a mass that slides along it between two identical springs."""

from __future__ import annotations

import math

from assets.base import Affordance, ParamSpec
from assets.layout import (ALONG_X, APPROACH_FROM_ABOVE, DARK_STEEL, HANDLE, PLASTIC_RED, STEEL, JointSpec,
                           LayoutAsset, Link, Part)
from assets.registry import register

BAR_SECTION_M = 0.03
SLIDER_M = 0.06  # side of the sliding mass


class CooperativeBar(LayoutAsset):
    id = "cooperative_bar"
    display_name = "Cooperative bar"
    category = "ADL"
    description = ("Thesis ch. 3: a bar along y whose +y end turns on a pivot (axis x, the potentiometer) "
                   "at the robot's end, and whose -y end the patient lifts. A mass slides along the bar "
                   "between two identical springs, so it shifts towards the lower end in proportion to "
                   "the tilt. The two springs act on the mass as one spring of twice the stiffness. A positive "
                   "tilt lowers the patient's end.")
    params = (
        ParamSpec("bar_length_m", 0.8, "m", 0.3, 1.5, "pivot to the patient's end"),
        ParamSpec("bar_mass_kg", 1.0, "kg", 0.1, 10.0, "mass of the bar"),
        ParamSpec("sliding_mass_kg", 0.5, "kg", 0.05, 10.0, "mass of the slider"),
        ParamSpec("spring_n_per_m", 50.0, "N/m", 1.0, 5000.0, "stiffness of each of the two springs"),
        ParamSpec("slider_damping_n_s_per_m", 1.0, "N s/m", 0.0, 100.0, "viscous damping of the slider"),
        ParamSpec("angle_limit_rad", math.pi / 2, "rad", 0.1, math.pi / 2, "the bar turns within +-this"),
        ParamSpec("pivot_height_m", 1.0, "m", 0.3, 1.8, "floor to the pivot"),
        ParamSpec("stand_mass_kg", 10.0, "kg", 1.0, 100.0, "mass of the stand carrying the pivot"),
    )

    def slider_travel(self, p) -> float:
        """Half of the slider's travel along the bar (m): from the centre to an end stop."""
        return p["bar_length_m"] / 2 - SLIDER_M / 2 - 0.02

    def layout(self, p) -> Link:
        length, z = p["bar_length_m"], p["pivot_height_m"]
        stand = (
            Part("stand_base", "box", (0.3, 0.3, 0.03), (0.0, 0.0, 0.015), rgba=DARK_STEEL),
            Part("stand_post", "box", (0.05, 0.05, z - 0.03 - 0.03), (0.0, 0.0, 0.03 + (z - 0.06) / 2),
                 rgba=DARK_STEEL),
            Part("pivot", "cylinder", (0.02, 0.08), (0.0, 0.0, z), ALONG_X, STEEL, contact=False),
        )
        slider = Link("slider", (Part("sliding_mass", "box", (SLIDER_M, SLIDER_M, SLIDER_M),
                                      (0.0, 0.0, BAR_SECTION_M / 2 + SLIDER_M / 2), rgba=PLASTIC_RED),),
                      p["sliding_mass_kg"], pos=(0.0, -length / 2, 0.0),
                      joints=(self._slide(p),))
        bar = Link("bar", (
            Part("bar", "box", (BAR_SECTION_M, length, BAR_SECTION_M), (0.0, -length / 2, 0.0), rgba=STEEL),
            Part("patient_grip", "capsule", (0.018, 0.1), (0.0, -length, 0.0), ALONG_X, HANDLE),
        ), p["bar_mass_kg"], pos=(0.0, 0.0, z),
            joints=(JointSpec("tilt", "hinge", (1.0, 0.0, 0.0), (-p["angle_limit_rad"], p["angle_limit_rad"]),
                              damping=0.05),),
            children=(slider,))
        return Link("stand", stand, p["stand_mass_kg"], children=(bar,))

    def _slide(self, p) -> JointSpec:
        travel = self.slider_travel(p)
        return JointSpec("slide", "slide", (0.0, 1.0, 0.0), (-travel, travel),
                         stiffness=2 * p["spring_n_per_m"], springref=0.0,
                         damping=p["slider_damping_n_s_per_m"])

    def affordances(self, p) -> list[Affordance]:
        length, z = p["bar_length_m"], p["pivot_height_m"]
        tilt = self.layout(p).children[0].joints[0]
        return [
            Affordance("grasp", "patient", (0.0, -length, z), APPROACH_FROM_ABOVE, data={"link": "bar"}),
            Affordance("mount", "robot_end", (0.0, 0.0, z), APPROACH_FROM_ABOVE,
                       data={"link": "bar", "note": "where the robot holds the bar, on the pivot axis"}),
            Affordance("joint", "tilt", joint="tilt", data=tilt.describe()),
            Affordance("joint", "slide", joint="slide", data=self._slide(p).describe()),
            Affordance("spring", "towards_patient_end", joint="slide",
                       data={"stiffness_n_per_m": p["spring_n_per_m"], "anchor": "patient end"}),
            Affordance("spring", "towards_robot_end", joint="slide",
                       data={"stiffness_n_per_m": p["spring_n_per_m"], "anchor": "robot end"}),
        ]


register(CooperativeBar())
