"""A drawer cabinet (thesis ch. 5 and 6): one drawer on rails with a return spring, rail friction and a
load inside; optionally a weak "patient" spring that pulls it open but relaxes before it is fully open."""

from __future__ import annotations

from assets.base import Affordance, ParamError, ParamSpec
from assets.layout import (ALONG_Y, APPROACH_FROM_FRONT, DARK_WOOD, FACE_UP, HANDLE, PLASTIC_RED, WOOD, JointSpec,
                           LayoutAsset, Link, Part)
from assets.registry import register

PANEL_M = 0.015  # wall thickness of the carcass and the drawer
GAP_M = 0.004  # clearance between the drawer and the carcass


class DrawerCabinet(LayoutAsset):
    id = "drawer_cabinet"
    display_name = "Drawer cabinet"
    category = "ADL"
    description = ("A cabinet with one drawer that slides out along +x. A return spring pulls it shut, the "
                   "rails add Coulomb friction, a load sits inside. The optional patient spring (ch. 5: "
                   "equal stiffness, relaxed before the drawer is fully open) pulls it open.")
    params = (
        ParamSpec("width_m", 0.5, "m", 0.2, 1.2, "cabinet extent along y"),
        ParamSpec("depth_m", 0.5, "m", 0.2, 1.0, "cabinet extent along x"),
        ParamSpec("height_m", 0.25, "m", 0.1, 0.8, "cabinet extent along z"),
        ParamSpec("base_height_m", 0.0, "m", 0.0, 1.2, "height of the cabinet's bottom above the origin"),
        ParamSpec("travel_m", 0.3, "m", 0.05, 0.9, "how far the drawer opens"),
        ParamSpec("return_spring_n_per_m", 100.0, "N/m", 0.0, 5000.0, "spring pulling the drawer shut"),
        ParamSpec("return_spring_preload_m", 0.0, "m", 0.0, 0.5,
                  "the return spring is relaxed this far behind the closed position (preload)"),
        ParamSpec("rail_friction_n", 2.0, "N", 0.0, 100.0, "Coulomb friction of the rails"),
        ParamSpec("damping_n_s_per_m", 5.0, "N s/m", 0.0, 500.0, "viscous damping of the rails"),
        ParamSpec("drawer_mass_kg", 1.5, "kg", 0.2, 20.0, "mass of the empty drawer"),
        ParamSpec("load_mass_kg", 1.0, "kg", 0.0, 20.0, "mass of the load inside the drawer"),
        ParamSpec("patient_spring_n_per_m", 0.0, "N/m", 0.0, 5000.0,
                  "spring emulating the patient, pulling the drawer open (0: none)"),
        ParamSpec("patient_spring_rest_m", 0.2, "m", 0.0, 0.9, "opening at which the patient spring relaxes"),
        ParamSpec("cabinet_mass_kg", 12.0, "kg", 1.0, 200.0, "mass of the carcass"),
    )

    def check_together(self, p) -> None:
        limit = p["depth_m"] - 2 * PANEL_M - 0.05
        if p["travel_m"] > limit:
            raise ParamError("travel_m", f"must be at most depth_m - 0.08 m ({limit:g} m) so the drawer stays on its rails")
        if p["patient_spring_rest_m"] > p["travel_m"]:
            raise ParamError("patient_spring_rest_m", f"must be at most travel_m ({p['travel_m']:g} m)")

    def _drawer_box(self, p):
        """Outer size and centre (closed) of the drawer box inside the carcass."""
        w, d, h, z0 = p["width_m"], p["depth_m"], p["height_m"], p["base_height_m"]
        # from just in front of the back panel to the open front; the front panel overlays the carcass
        size = (d - PANEL_M - GAP_M, w - 2 * PANEL_M - 2 * GAP_M, h - 2 * PANEL_M - 2 * GAP_M)
        centre = ((PANEL_M + GAP_M) / 2, 0.0, z0 + h / 2)
        return size, centre

    def layout(self, p) -> Link:
        w, d, h, z0 = p["width_m"], p["depth_m"], p["height_m"], p["base_height_m"]
        carcass = [
            Part("cabinet_bottom", "box", (d, w, PANEL_M), (0.0, 0.0, z0 + PANEL_M / 2), rgba=DARK_WOOD),
            Part("cabinet_top", "box", (d, w, PANEL_M), (0.0, 0.0, z0 + h - PANEL_M / 2), rgba=DARK_WOOD),
            Part("cabinet_back", "box", (PANEL_M, w, h - 2 * PANEL_M), (-d / 2 + PANEL_M / 2, 0.0, z0 + h / 2),
                 rgba=DARK_WOOD),
            Part("cabinet_left", "box", (d - PANEL_M, PANEL_M, h - 2 * PANEL_M),
                 (PANEL_M / 2, w / 2 - PANEL_M / 2, z0 + h / 2), rgba=DARK_WOOD),
            Part("cabinet_right", "box", (d - PANEL_M, PANEL_M, h - 2 * PANEL_M),
                 (PANEL_M / 2, -w / 2 + PANEL_M / 2, z0 + h / 2), rgba=DARK_WOOD),
        ]
        if z0 > 0:
            carcass.append(Part("plinth", "box", (d * 0.9, w * 0.9, z0), (0.0, 0.0, z0 / 2), rgba=DARK_WOOD))
        (sx, sy, sz), (cx, cy, cz) = self._drawer_box(p)
        drawer = [
            Part("drawer_front", "box", (PANEL_M, w - 2 * GAP_M, h - 2 * GAP_M), (d / 2 + PANEL_M / 2, 0.0, cz),
                 rgba=WOOD),
            Part("drawer_bottom", "box", (sx, sy, PANEL_M), (cx, cy, cz - sz / 2 + PANEL_M / 2), rgba=WOOD),
            Part("drawer_back", "box", (PANEL_M, sy, sz - PANEL_M), (cx - sx / 2 + PANEL_M / 2, cy, cz + PANEL_M / 2),
                 rgba=WOOD),
            Part("drawer_left", "box", (sx - 2 * PANEL_M, PANEL_M, sz - PANEL_M),
                 (cx, sy / 2 - PANEL_M / 2, cz + PANEL_M / 2), rgba=WOOD),
            Part("drawer_right", "box", (sx - 2 * PANEL_M, PANEL_M, sz - PANEL_M),
                 (cx, -sy / 2 + PANEL_M / 2, cz + PANEL_M / 2), rgba=WOOD),
        ]
        hx, hy, hz = self._handle_pos(p)
        grip = min(0.12, 0.5 * w)
        drawer.append(Part("handle", "capsule", (0.012, grip), (hx, hy, hz), ALONG_Y, HANDLE))
        for side, sgn in (("left", 1), ("right", -1)):
            post = hx - d / 2 - PANEL_M
            drawer.append(Part(f"handle_post_{side}", "box", (post, 0.014, 0.014),
                               (d / 2 + PANEL_M + post / 2, sgn * grip / 2, hz), rgba=HANDLE))
        if p["load_mass_kg"] > 0:
            load = min(0.12, sx / 3, sy / 3, sz - 2 * PANEL_M)
            drawer.append(Part("load", "box", (load, load, load), (cx, cy, cz - sz / 2 + PANEL_M + load / 2),
                               rgba=PLASTIC_RED, mass_kg=p["load_mass_kg"], contact=False))
        slide = JointSpec("slide", "slide", (1.0, 0.0, 0.0), (0.0, p["travel_m"]),
                          stiffness=p["return_spring_n_per_m"], springref=-p["return_spring_preload_m"],
                          damping=p["damping_n_s_per_m"], frictionloss=p["rail_friction_n"])
        moving = Link("drawer", tuple(drawer), p["drawer_mass_kg"] + p["load_mass_kg"], joints=(slide,))
        return Link("cabinet", tuple(carcass), p["cabinet_mass_kg"], children=(moving,))

    def _handle_pos(self, p):
        return (p["depth_m"] / 2 + PANEL_M + 0.03, 0.0, p["base_height_m"] + p["height_m"] / 2)

    def affordances(self, p) -> list[Affordance]:
        slide = self.layout(p).children[0].joints[0]
        aff = [
            Affordance("grasp", "handle", self._handle_pos(p), APPROACH_FROM_FRONT, data={"link": "drawer"}),
            Affordance("joint", "slide", joint="slide", data=slide.describe()),
            Affordance("spring", "return", joint="slide",
                       data={"stiffness_n_per_m": p["return_spring_n_per_m"],
                             "rest_position_m": -p["return_spring_preload_m"], "pulls": "closed"}),
        ]
        if p["patient_spring_n_per_m"] > 0:
            aff.append(Affordance("spring", "patient", joint="slide",
                                  data={"stiffness_n_per_m": p["patient_spring_n_per_m"],
                                        "rest_position_m": p["patient_spring_rest_m"], "pulls": "open",
                                        "tendon": "patient_spring"}))
        (sx, sy, sz), (cx, cy, cz) = self._drawer_box(p)
        aff.append(Affordance("support", "drawer_floor", (cx, cy, cz - sz / 2 + PANEL_M), FACE_UP,
                              (sx - 2 * PANEL_M, sy - 2 * PANEL_M), data={"link": "drawer"}))
        return aff

    def build_extra(self, spec, bodies, p, prefix) -> None:
        """The patient spring acts on the same joint as the return spring: a fixed tendon of length
        q carries it, with its own stiffness and rest length."""
        if p["patient_spring_n_per_m"] <= 0:
            return
        rest = p["patient_spring_rest_m"]
        tendon = spec.add_tendon(name=f"{prefix}patient_spring", stiffness=[p["patient_spring_n_per_m"], 0.0, 0.0],
                                 springlength=[rest, rest])
        tendon.wrap_joint(f"{prefix}slide", 1.0)


register(DrawerCabinet())
