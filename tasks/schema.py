"""The JSON Schema (draft 2020-12) of a task document, version 1.

Every object forbids unknown fields (`additionalProperties: false`). Rules that need the asset
library (parameter ranges, paintable faces, support levels) are semantic checks in
`tasks.validation`, not here. Units are SI; poses are `pos` (m) + `quat` (wxyz).
"""

from __future__ import annotations

import copy
from typing import Any

SCHEMA_ID = "rehab-studio/task"
VERSION = 1
SCHEMA_URI = "https://rehab-studio.example/schemas/task-v1.json"

PURPOSES = ("FCE", "ADL", "gait")
SIDES = ("left", "right", "none")
HANDS = ("left", "right")
ROBOT_MODELS = ("sia5",)
GOAL_TYPES = ("paint_coverage", "drawer_open", "crate_transfer", "bar_hold", "gait_steps")

ID_PATTERN = "^[a-z][a-z0-9_]{0,63}$"


def _obj(properties: dict[str, Any], required: list[str] | tuple[str, ...] = (), **extra) -> dict:
    schema = {"type": "object", "properties": properties, "additionalProperties": False}
    if required:
        schema["required"] = list(required)
    schema.update(extra)
    return schema


def _num(minimum: float | None = None, maximum: float | None = None, exclusive_min: float | None = None,
         description: str = "") -> dict:
    schema: dict[str, Any] = {"type": "number"}
    if minimum is not None:
        schema["minimum"] = minimum
    if maximum is not None:
        schema["maximum"] = maximum
    if exclusive_min is not None:
        schema["exclusiveMinimum"] = exclusive_min
    if description:
        schema["description"] = description
    return schema


def _vec(n: int, item: dict | None = None, description: str = "") -> dict:
    schema = {"type": "array", "items": item or {"type": "number"}, "minItems": n, "maxItems": n}
    if description:
        schema["description"] = description
    return schema


def _text(max_length: int = 200, **extra) -> dict:
    return {"type": "string", "maxLength": max_length, **extra}


POSE = _obj({"pos": _vec(3, description="position [m]"),
             "quat": _vec(4, description="orientation, unit quaternion wxyz")}, ["pos", "quat"])
PARAMS = {"type": "object", "propertyNames": {"pattern": "^[a-z][a-z0-9_]{0,63}$"},
          "additionalProperties": {"type": ["number", "boolean", "string"]},
          "description": "parameter overrides by name; ranges come from the asset's ParamSpec"}
REF = {"type": "string", "pattern": ID_PATTERN}
LEVEL = {"type": "string", "pattern": "^(floor|[a-z][a-z0-9_]{0,63}(/[A-Za-z0-9_]{1,64})?)$",
         "description": "'floor', an object id (its first support surface) or 'object_id/support_name'"}

_META = _obj({
    "name": _text(120, minLength=1),
    "author": _text(120),
    "purpose": {"enum": list(PURPOSES)},
    "notes": _text(5000),
}, ["name", "author", "purpose", "notes"])

_ADMITTANCE = _obj({
    "mass_kg": _vec(3, _num(exclusive_min=0), "virtual mass per axis x, y, z [kg]"),
    "damping_n_s_per_m": _vec(3, _num(minimum=0), "damping per axis [N s/m]"),
    "stiffness_n_per_m": _vec(3, _num(minimum=0), "stiffness per axis [N/m]"),
    "inertia_kg_m2": _vec(3, _num(exclusive_min=0), "virtual inertia about x, y, z [kg m^2]"),
    "rot_damping_n_m_s_per_rad": _vec(3, _num(minimum=0), "rotational damping [N m s/rad]"),
    "rot_stiffness_n_m_per_rad": _vec(3, _num(minimum=0), "rotational stiffness [N m/rad]"),
}, ["mass_kg", "damping_n_s_per_m", "stiffness_n_per_m", "inertia_kg_m2", "rot_damping_n_m_s_per_rad",
    "rot_stiffness_n_m_per_rad"])

ARM_JOINTS = 7  # the SIA5's joints S, L, E, U, R, B, T

_HOME = _obj({
    "joints_rad": _vec(ARM_JOINTS, description="joint angles S, L, E, U, R, B, T [rad], within the joint limits"),
    "tool_pose": {**POSE, "description": "world pose of the tool's working point; the compiler solves IK"},
}, minProperties=1, maxProperties=1,
    description="the robot's start configuration (one of joints_rad, tool_pose); when absent the compiler "
                "derives a start clear of every object from the task's goals")

_ROBOT = _obj({
    "model": {"enum": list(ROBOT_MODELS)},
    "base": POSE,
    "tool": _obj({"asset": _text(64, minLength=1), "params": PARAMS}, ["asset", "params"]),
    "admittance": _ADMITTANCE,
    "home": _HOME,
}, ["model", "base", "tool", "admittance"])

_PATIENT = _obj({
    "stance": POSE,
    "affected_side": {"enum": list(SIDES)},
    "handedness": {"enum": list(HANDS)},
}, ["stance", "affected_side", "handedness"])

_OBJECT = _obj({
    "id": REF,
    "asset": _text(64, minLength=1),
    "pose": POSE,
    "params": PARAMS,
}, ["id", "asset", "pose", "params"])


def _goal(kind: str, properties: dict, required: list[str]) -> dict:
    props = {"id": REF, "type": {"const": kind}, **properties}
    return _obj(props, ["id", "type", *required])


GOAL_SCHEMAS = {
    "paint_coverage": _goal("paint_coverage", {
        "object": REF, "face": _text(64, minLength=1),
        "min_fraction": _num(0, 1, description="fraction of the face to paint"),
        "min_force_n": _num(minimum=0, description="normal force a touch needs to count [N]"),
    }, ["object", "face", "min_fraction", "min_force_n"]),
    "drawer_open": _goal("drawer_open", {
        "object": REF, "min_distance_m": _num(exclusive_min=0),
    }, ["object", "min_distance_m"]),
    "crate_transfer": _goal("crate_transfer", {
        "object": REF, "from_level": LEVEL, "to_level": LEVEL,
        "repetitions": {"type": "integer", "minimum": 1, "maximum": 1000},
    }, ["object", "from_level", "to_level", "repetitions"]),
    "bar_hold": _goal("bar_hold", {
        "object": REF, "angle_rad": _num(-3.1416, 3.1416), "tolerance_rad": _num(exclusive_min=0, maximum=1.0),
        "seconds": _num(exclusive_min=0, maximum=600),
    }, ["object", "angle_rad", "tolerance_rad", "seconds"]),
    "gait_steps": _goal("gait_steps", {
        "object": REF, "steps": {"type": "integer", "minimum": 1, "maximum": 100000},
        "min_toe_clearance_m": _num(minimum=0, maximum=0.5),
    }, ["steps", "min_toe_clearance_m"]),
}

_DIFFICULTY = _obj({
    "active": {"type": "string", "minLength": 1, "maxLength": 64},
    "levels": {"type": "object", "minProperties": 1,
               "propertyNames": {"minLength": 1, "maxLength": 64},
               "additionalProperties": _obj({
                   "description": _text(500),
                   "overrides": {"type": "object", "propertyNames": {"pattern": ID_PATTERN},
                                 "additionalProperties": PARAMS},
               }, ["overrides"])},
}, ["active", "levels"])

_AR = _obj({
    "screen": _obj({
        "width_m": _num(exclusive_min=0, maximum=10), "height_m": _num(exclusive_min=0, maximum=10),
        "depth_m": _num(minimum=0, maximum=10, description="depth of a curved screen (0 = flat) [m]"),
        "pose": POSE,
    }, ["width_m", "height_m", "depth_m", "pose"]),
    "projector": _obj({
        "pose": POSE,
        "resolution": _vec(2, {"type": "integer", "minimum": 16, "maximum": 16384}, "width, height [px]"),
        "throw_ratio": _num(exclusive_min=0, maximum=10),
        "refresh_hz": _num(exclusive_min=0, maximum=1000),
        "stereo": {"type": "boolean"},
    }, ["pose", "resolution", "throw_ratio"]),
    "viewer": _obj({
        "eye_height_m": _num(exclusive_min=0, maximum=3),
        "ipd_m": _num(minimum=0, maximum=0.1, description="interpupillary distance [m]"),
        "tracker_pose": POSE,
    }, ["eye_height_m", "ipd_m"]),
    "calibration_file": _text(255, minLength=1, pattern="^[^/\\\\].*\\.json$",
                              description="projector calibration written by `rehab-studio calibrate`, relative "
                                          "to the task file (.json)"),
})

TASK_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": SCHEMA_URI,
    "title": "Rehab Studio task",
    "description": "A therapy or FCE task: robot, patient, objects, goals, difficulty, AR settings.",
    **_obj({
        "schema": {"const": SCHEMA_ID},
        "version": {"const": VERSION},
        "metadata": _META,
        "robot": _ROBOT,
        "patient": _PATIENT,
        "objects": {"type": "array", "items": _OBJECT, "maxItems": 2000},
        "goals": {"type": "array", "maxItems": 200, "items": {
            "type": "object", "required": ["type"], "additionalProperties": False,
            "properties": {"type": {"enum": list(GOAL_TYPES)},
                           **{k: True for g in GOAL_SCHEMAS.values() for k in g["properties"] if k != "type"}},
            "allOf": [{"if": {"properties": {"type": {"const": k}}, "required": ["type"]}, "then": v}
                      for k, v in GOAL_SCHEMAS.items()],
        }},
        "difficulty": _DIFFICULTY,
        "ar": _AR,
    }, ["schema", "version", "metadata", "robot", "patient", "objects", "goals", "difficulty"]),
}


def task_schema() -> dict[str, Any]:
    """A copy of the published JSON Schema (safe to modify)."""
    return copy.deepcopy(TASK_SCHEMA)
