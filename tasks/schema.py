"""The JSON Schema (draft 2020-12) of a task document, version 1: the one statement of its rules.

Every object forbids unknown fields (`additionalProperties: false`). Rules that need the asset
library (parameter ranges, paintable faces, support levels) are semantic checks in
`tasks.validation`, not here. Units are SI; poses are `pos` (m) + `quat` (wxyz).

Each goal type states its own fields (`tasks.goals`); the schema gathers the registered types, so
`task_schema()`, `GOAL_SCHEMAS` and `GOAL_TYPES` follow the registry (`tasks.goals.generation()`).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any, Iterator

from tasks.goals import registry as goal_registry
from tasks.schema_blocks import ID_PATTERN, PARAMS, POSE, REF, obj as _obj, num as _num, text as _text, vec as _vec

SCHEMA_ID = "rehab-studio/task"
VERSION = 1
SCHEMA_URI = "https://rehab-studio.example/schemas/task-v1.json"

PURPOSES = ("FCE", "ADL", "gait")
SIDES = ("left", "right", "none")
HANDS = ("left", "right")
ROBOT_MODELS = ("sia5",)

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


class _GoalSchemas(Mapping):
    """goal type -> the JSON Schema of one goal of that type, live from the registry."""

    def __getitem__(self, kind: str) -> dict:
        if kind not in goal_registry.names():
            raise KeyError(kind)
        return goal_registry.goal_type(kind).schema()

    def __iter__(self) -> Iterator[str]:
        return iter(goal_registry.names())

    def __len__(self) -> int:
        return len(goal_registry.names())


GOAL_SCHEMAS: Mapping[str, dict] = _GoalSchemas()


def _goals_schema() -> dict:
    schemas = {kind: GOAL_SCHEMAS[kind] for kind in GOAL_SCHEMAS}
    return {"type": "array", "maxItems": 200, "items": {
        "type": "object", "required": ["type"], "additionalProperties": False,
        "properties": {"type": {"enum": list(schemas)},
                       **{k: True for g in schemas.values() for k in g["properties"] if k != "type"}},
        "allOf": [{"if": {"properties": {"type": {"const": k}}, "required": ["type"]}, "then": v}
                  for k, v in schemas.items()],
    }}


_CACHE: dict[int, dict] = {}


def current_schema() -> dict[str, Any]:
    """The published JSON Schema for the goal types registered now (shared: do not modify)."""
    generation = goal_registry.generation()
    if generation not in _CACHE:
        _CACHE.clear()
        _CACHE[generation] = {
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
                "goals": _goals_schema(),
                "difficulty": _DIFFICULTY,
                "ar": _AR,
            }, ["schema", "version", "metadata", "robot", "patient", "objects", "goals", "difficulty"]),
        }
    return _CACHE[generation]


def task_schema() -> dict[str, Any]:
    """A copy of the published JSON Schema (safe to modify)."""
    return copy.deepcopy(current_schema())


def __getattr__(name: str):
    # TASK_SCHEMA and GOAL_TYPES as module attributes, current with the goal registry
    if name == "TASK_SCHEMA":
        return current_schema()
    if name == "GOAL_TYPES":
        return goal_registry.names()
    raise AttributeError(f"module 'tasks.schema' has no attribute {name!r}")
