"""The five built-in task templates, one per thesis task.

    tasks.templates.names()            -> ["bar_lift", "crate_lift", "drawer", "painting_wall", "treadmill_gait"]
    tasks.templates.make("drawer")     -> a fresh, valid tasks.Task

Layouts put every grasp and contact target inside the SIA5's workspace (the arm's base is the
world origin unless a template raises it on a pedestal); `tests/tasks` checks this with
`tasks.reachability`.
"""

from __future__ import annotations

import math
from typing import Callable

from tasks.document import Task, default_admittance, new_task_data

_TEMPLATES: dict[str, tuple[str, Callable[[], dict]]] = {}


def template(name: str, summary: str):
    def register(func: Callable[[], dict]) -> Callable[[], dict]:
        _TEMPLATES[name] = (summary, func)
        return func
    return register


def names() -> list[str]:
    return sorted(_TEMPLATES)


def describe() -> list[dict]:
    """[{name, summary, purpose, objects, goals}] for `rehab-studio templates`."""
    out = []
    for name in names():
        task = make(name)
        spec = task.spec
        out.append({"name": name, "summary": _TEMPLATES[name][0], "purpose": spec.metadata.purpose,
                    "objects": [o.asset for o in spec.objects], "goals": [g.type for g in spec.goals]})
    return out


def make(name: str) -> Task:
    """A new task from template `name` (validated). Raises ValueError for an unknown name."""
    if name not in _TEMPLATES:
        raise ValueError(f"template: unknown template {name!r} (known: {', '.join(names())})")
    return Task.from_json(_TEMPLATES[name][1]())


def yaw(deg: float) -> list[float]:
    """wxyz quaternion of a rotation by `deg` degrees about world z."""
    half = math.radians(deg) / 2
    return [round(math.cos(half), 12), 0.0, 0.0, round(math.sin(half), 12)]


def _object(object_id: str, asset: str, pos, yaw_deg: float = 0.0, **params) -> dict:
    return {"id": object_id, "asset": asset, "pose": {"pos": [float(p) for p in pos], "quat": yaw(yaw_deg)},
            "params": params}


def _base(name: str, purpose: str, notes: str, tool: str, tool_params: dict | None = None) -> dict:
    data = new_task_data(name=name, purpose=purpose, author="Rehab Studio templates")
    data["metadata"]["notes"] = notes
    data["robot"]["tool"] = {"asset": tool, "params": tool_params or {}}
    return data


def _levels(active: str, **levels: tuple[str, dict]) -> dict:
    return {"active": active,
            "levels": {name: {"description": text, "overrides": overrides} for name, (text, overrides) in levels.items()}}


@template("painting_wall", "ch. 7: paint an 85 x 56 cm screen with a roller on the flange (coverage goal)")
def _painting_wall() -> dict:
    data = _base("Painting wall", "FCE",
                 "Thesis ch. 7: up-down painting of a vertical screen 85 cm tall and 56 cm wide standing on a "
                 "table; the robot renders the roller's contact with the wall by admittance control. A fill "
                 "indicator shows the painted fraction.", "paint_roller")
    data["robot"]["base"] = {"pos": [0.0, 0.0, 0.6], "quat": yaw(0)}
    # the face looks back at the robot (-x); its centre is at shoulder height
    data["objects"] = [
        _object("table", "table", [0.62, 0.0, 0.0], 0, height_m=0.5, depth_m=0.4, width_m=0.9),
        _object("wall", "wall_panel", [0.56, 0.0, 0.5], 180, width_m=0.56, height_m=0.85, bottom_m=0.02),
    ]
    data["patient"] = {"stance": {"pos": [0.05, -0.55, 0.0], "quat": yaw(0)}, "affected_side": "none",
                       "handedness": "right"}
    data["goals"] = [{"id": "paint", "type": "paint_coverage", "object": "wall", "face": "paint_face",
                      "min_fraction": 0.9, "min_force_n": 2.0}]
    data["difficulty"] = _levels(
        "standard",
        smooth=("a slippery wall: little friction against the roller", {"wall": {"friction": 0.3}}),
        standard=("the screen of ch. 7", {}),
        rough=("a rough wall: more friction to push the roller through", {"wall": {"friction": 1.2}}))
    data["ar"] = {
        "screen": {"width_m": 0.56, "height_m": 0.85, "depth_m": 0.75,
                   "pose": {"pos": [0.543, 0.0, 0.945], "quat": yaw(180)}},
        "projector": {"pose": {"pos": [0.3, 0.0, 3.0], "quat": [0.0, 1.0, 0.0, 0.0]}, "resolution": [1280, 800],
                      "throw_ratio": 1.5, "refresh_hz": 120.0, "stereo": True},
        "viewer": {"eye_height_m": 1.65, "ipd_m": 0.063,
                   "tracker_pose": {"pos": [1.25, -0.55, 1.99], "quat": yaw(180)}},
    }
    return data


def _translational_admittance(mass_kg: float, damping_n_s_per_m: float, stiffness_n_per_m: float) -> dict:
    """The default admittance with the same thesis mass, damping and stiffness on x, y and z."""
    admittance = default_admittance()
    admittance.update(mass_kg=[mass_kg] * 3, damping_n_s_per_m=[damping_n_s_per_m] * 3,
                      stiffness_n_per_m=[stiffness_n_per_m] * 3)
    return admittance


@template("drawer", "ch. 5/6: open a spring-loaded drawer; a weak patient spring cannot finish alone")
def _drawer() -> dict:
    data = _base("Drawer opening", "ADL",
                 "Thesis ch. 5/6: a drawer with a return spring at its back and rail friction from a small load; "
                 "the patient is emulated by an equally stiff spring at its front that relaxes at 0.2 m, before "
                 "the drawer is fully open (0.3 m), so the patient cannot finish alone. The robot's end effector "
                 "holds the handle.", "handle_grip")
    # ch. 5 admittance: Lambda = 0 (a small virtual mass keeps it proper), Psi = 5 N s/mm, Gamma = 0.1 N/mm
    data["robot"]["admittance"] = _translational_admittance(0.5, 5000.0, 100.0)
    data["objects"] = [
        _object("drawer", "drawer_cabinet", [0.95, 0.0, 0.0], 180, base_height_m=0.35, travel_m=0.3,
                return_spring_n_per_m=100.0, patient_spring_n_per_m=100.0, patient_spring_rest_m=0.2,
                rail_friction_n=2.0, load_mass_kg=1.0),
    ]
    data["patient"] = {"stance": {"pos": [0.75, -0.55, 0.0], "quat": yaw(90)}, "affected_side": "right",
                       "handedness": "right"}
    data["goals"] = [{"id": "open", "type": "drawer_open", "object": "drawer", "min_distance_m": 0.28}]
    data["difficulty"] = _levels(
        "light",
        light=("empty drawer, smooth rails", {"drawer": {"load_mass_kg": 0.0, "rail_friction_n": 1.0}}),
        loaded=("2 kg inside", {"drawer": {"load_mass_kg": 2.0, "rail_friction_n": 4.0}}),
        heavy=("5 kg inside and a stiffer return spring",
               {"drawer": {"load_mass_kg": 5.0, "rail_friction_n": 8.0, "return_spring_n_per_m": 200.0}}))
    return data


@template("crate_lift", "FCE, PILE-like: lift a crate from the floor onto a 75 cm table; mass stages")
def _crate_lift() -> dict:
    data = _base("Crate lift (PILE-like)", "FCE",
                 "Progressive lifting evaluation: lift the crate from the floor onto a 75 cm table and back; each "
                 "difficulty level is a heavier mass stage. The robot renders the crate's weight through the "
                 "handle tool.", "handle_grip")
    data["robot"]["base"] = {"pos": [0.0, 0.0, 0.3], "quat": yaw(0)}
    data["objects"] = [
        _object("crate", "crate", [0.35, -0.25, 0.0], 90, mass_kg=5.0),
        _object("table", "table", [0.35, 0.45, 0.0], 0, height_m=0.75, depth_m=0.5, width_m=0.6),
    ]
    data["patient"] = {"stance": {"pos": [0.45, -0.85, 0.0], "quat": yaw(90)}, "affected_side": "none",
                       "handedness": "right"}
    data["goals"] = [{"id": "lift", "type": "crate_transfer", "object": "crate", "from_level": "floor",
                      "to_level": "table/top", "repetitions": 4}]
    stages = {f"stage_{i}": (f"crate {kg:g} kg", {"crate": {"mass_kg": kg}})
              for i, kg in enumerate((2.5, 5.0, 7.5, 10.0, 15.0, 20.0), start=1)}
    data["difficulty"] = _levels("stage_1", **stages)
    return data


@template("bar_lift", "ch. 3: lift a bar together; a sliding mass between two springs, +-90 deg range")
def _bar_lift() -> dict:
    data = _base("Cooperative bar lift", "ADL",
                 "Thesis ch. 3: the robot holds one end of a bar and the patient the other; a mass slides along "
                 "the bar between two identical springs, so it moves towards the lower end in proportion to "
                 "the bar's angle. The bar turns through a 180 deg range (+-90 deg). Hold it level.",
                 "handle_grip")
    data["robot"]["base"] = {"pos": [0.0, 0.0, 0.4], "quat": yaw(0)}
    data["objects"] = [_object("bar", "cooperative_bar", [0.45, 0.0, 0.0], 90, pivot_height_m=0.8)]
    data["patient"] = {"stance": {"pos": [0.45, -0.95, 0.0], "quat": yaw(90)}, "affected_side": "left",
                       "handedness": "right"}
    data["goals"] = [{"id": "level", "type": "bar_hold", "object": "bar", "angle_rad": 0.0,
                      "tolerance_rad": 0.087, "seconds": 3.0}]
    data["difficulty"] = _levels(
        "neutral",
        light=("a light sliding mass", {"bar": {"sliding_mass_kg": 0.5}}),
        neutral=("the default mass and springs", {}),
        heavy=("a heavy sliding mass", {"bar": {"sliding_mass_kg": 2.0}}))
    return data


@template("treadmill_gait", "ch. 4: treadmill walking with a waist harness hoisted by the robot in 1 DOF")
def _treadmill_gait() -> dict:
    data = _base("Treadmill gait assist", "gait",
                 "Thesis ch. 4: the patient walks on a treadmill in a waist harness that the robot hoists "
                 "vertically (1 DOF) through a rope and pulley, so the affected foot (foot drop) clears the "
                 "ground during swing.", "handle_grip")
    # ch. 4 impedance for demonstrations: M_d = 4.94 N s^2/m, B_d = 80.52 N s/m, K_d = 0
    data["robot"]["admittance"] = _translational_admittance(4.94, 80.52, 0.0)
    data["robot"]["base"] = {"pos": [0.0, 0.0, 0.8], "quat": yaw(0)}
    data["objects"] = [_object("treadmill", "treadmill_harness", [0.5, 0.0, 0.0], 90, harness_height_m=0.9)]
    data["patient"] = {"stance": {"pos": [0.5, 0.0, 0.2], "quat": yaw(90)}, "affected_side": "left",
                       "handedness": "right"}
    data["goals"] = [{"id": "steps", "type": "gait_steps", "object": "treadmill", "steps": 20,
                      "min_toe_clearance_m": 0.05}]
    data["difficulty"] = _levels("default", default=("the treadmill as built", {}))
    return data
