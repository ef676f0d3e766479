"""The 6-axis force/torque sensor puck between the robot flange and the tool (thesis: an ATI Gamma at the
wrist). Defaults are the catalogue outline of that class of sensor; set them to your sensor's."""

from __future__ import annotations

from assets.base import Affordance, ParamSpec
from assets.layout import DARK_STEEL, STEEL, IDENTITY, LayoutAsset, Link, Part
from assets.registry import register

CAP_M = 0.004  # the adapter plates on each face


class ForceSensorFlange(LayoutAsset):
    id = "ft_sensor_flange"
    display_name = "Force/torque sensor flange"
    category = "tool"
    is_tool = True
    description = ("A cylindrical F/T sensor mounted on the flange face. The next tool mounts on its far face "
                   "(`mount/tool`, +z by the thickness); `mount/sensor` is the sensing frame, on that face.")
    params = (
        ParamSpec("diameter_m", 0.0754, "m", 0.03, 0.2, "outer diameter"),
        ParamSpec("thickness_m", 0.0333, "m", 0.01, 0.1, "flange face to the tool face, along +z"),
        ParamSpec("mass_kg", 0.255, "kg", 0.02, 3.0, "mass of the sensor with its adapters"),
    )

    def layout(self, p) -> Link:
        r, t = p["diameter_m"] / 2, p["thickness_m"]
        body = t - 2 * CAP_M
        return Link("sensor", (
            Part("flange_adapter", "cylinder", (r * 0.9, CAP_M), (0.0, 0.0, CAP_M / 2), rgba=DARK_STEEL),
            Part("sensor_body", "cylinder", (r, body), (0.0, 0.0, CAP_M + body / 2), rgba=STEEL),
            Part("tool_adapter", "cylinder", (r * 0.9, CAP_M), (0.0, 0.0, t - CAP_M / 2), rgba=DARK_STEEL),
        ), p["mass_kg"])

    def affordances(self, p) -> list[Affordance]:
        t = p["thickness_m"]
        return [
            Affordance("mount", "flange", (0.0, 0.0, 0.0), IDENTITY, data={"mass_kg": p["mass_kg"]}),
            Affordance("mount", "tool", (0.0, 0.0, t), IDENTITY, data={"offset_m": t}),
            Affordance("mount", "sensor", (0.0, 0.0, t), IDENTITY, data={"role": "force/torque sensing frame"}),
        ]


register(ForceSensorFlange())
