"""The typed task model: one frozen dataclass per section of the task document.

    spec = task.spec                        # TaskSpec, parsed once per document version
    spec.robot.base.pos                     # (x, y, z) m
    spec.objects[0].params["mass_kg"]       # the object's own overrides (read-only mapping)
    spec.goals[0]                           # a goal type's own dataclass (tasks.goals), e.g. PaintCoverage
    spec.to_json()                          # the document again: dumps(...) gives the file byte for byte

A spec is parsed only from a document that has passed `tasks.validation` (the JSON Schema of
`tasks.schema` is the one statement of the rules: ranges, enums, lengths). The dataclasses state the
shape (field names, which are optional, scalar kinds, vector lengths); `tests/tasks/test_model.py`
proves the two agree. Values keep their JSON types (an int stays an int), so `to_json()` round-trips.
Field names are the document's keys. An absent optional field is None.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import typing
from functools import lru_cache
from types import MappingProxyType, UnionType
from typing import Any, ClassVar, Literal, Mapping

Vec2 = tuple[int, int]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Scalar = float | bool | str
Params = Mapping[str, Scalar]  # parameter overrides by name; ranges come from the asset's ParamSpec


@dataclasses.dataclass(frozen=True)
class Section:
    """Base of every section: `from_json` (of validated JSON) and `to_json`, driven by the fields'
    annotations (a nested Section, a tuple, a Mapping, an optional `X | None`, or a JSON scalar)."""

    @classmethod
    def from_json(cls, value: Mapping[str, Any]):
        hints = _hints(cls)
        kwargs = {}
        for f in dataclasses.fields(cls):
            if f.name in value:
                kwargs[f.name] = _parse(hints[f.name], value[f.name])
        return cls(**kwargs)

    def to_json(self) -> dict:
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = _emit(value)
        return out


@lru_cache(maxsize=None)
def _hints(cls) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _optional(hint) -> Any:
    """X for `X | None`, else None."""
    if typing.get_origin(hint) in (typing.Union, UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) < len(typing.get_args(hint)):
            return args[0] if len(args) == 1 else typing.Union[tuple(args)]
    return None


def _parse(hint, value):
    inner = _optional(hint)
    if inner is not None:
        return None if value is None else _parse(inner, value)
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and issubclass(hint, Section):
        return hint.from_json(value)
    if hint is GoalList:
        from tasks.goals.registry import goal_type
        return tuple(goal_type(g["type"]).spec.from_json(g) for g in value)
    if origin is tuple:
        args = typing.get_args(hint)
        item = args[0] if len(args) == 2 and args[1] is Ellipsis else None
        return tuple(v if item is None else _parse(item, v) for v in value)
    if origin in (collections.abc.Mapping, dict):
        _, item = typing.get_args(hint)
        return MappingProxyType({k: _parse(item, v) for k, v in value.items()})
    return value


def _emit(value):
    if isinstance(value, Section):
        return value.to_json()
    if isinstance(value, tuple):
        return [_emit(v) for v in value]
    if isinstance(value, Mapping):
        return {k: _emit(v) for k, v in value.items()}
    return value


class GoalList:
    """Annotation marker: a tuple of goals, each parsed by its goal type's own dataclass."""


# ---------------------------------------------------------------- sections

@dataclasses.dataclass(frozen=True)
class Pose(Section):
    pos: Vec3  # m
    quat: Quat  # unit quaternion wxyz


@dataclasses.dataclass(frozen=True)
class Metadata(Section):
    name: str
    author: str
    purpose: Literal["FCE", "ADL", "gait"]
    notes: str


@dataclasses.dataclass(frozen=True)
class Admittance(Section):
    mass_kg: Vec3
    damping_n_s_per_m: Vec3
    stiffness_n_per_m: Vec3
    inertia_kg_m2: Vec3
    rot_damping_n_m_s_per_rad: Vec3
    rot_stiffness_n_m_per_rad: Vec3


@dataclasses.dataclass(frozen=True)
class Home(Section):
    """The arm's stated start: exactly one of the two."""

    joints_rad: tuple[float, float, float, float, float, float, float] | None = None
    tool_pose: Pose | None = None


@dataclasses.dataclass(frozen=True)
class Tool(Section):
    asset: str
    params: Params


@dataclasses.dataclass(frozen=True)
class Robot(Section):
    model: Literal["sia5"]
    base: Pose
    tool: Tool
    admittance: Admittance
    home: Home | None = None


@dataclasses.dataclass(frozen=True)
class Patient(Section):
    stance: Pose
    affected_side: Literal["left", "right", "none"]
    handedness: Literal["left", "right"]


@dataclasses.dataclass(frozen=True)
class TaskObject(Section):
    id: str
    asset: str
    pose: Pose
    params: Params


@dataclasses.dataclass(frozen=True)
class Level(Section):
    overrides: Mapping[str, Params]  # object id -> parameter overrides
    description: str | None = None


@dataclasses.dataclass(frozen=True)
class Difficulty(Section):
    active: str
    levels: Mapping[str, Level]


@dataclasses.dataclass(frozen=True)
class Screen(Section):
    width_m: float
    height_m: float
    depth_m: float
    pose: Pose


@dataclasses.dataclass(frozen=True)
class Projector(Section):
    pose: Pose
    resolution: Vec2  # px
    throw_ratio: float
    refresh_hz: float | None = None
    stereo: bool | None = None


@dataclasses.dataclass(frozen=True)
class Viewer(Section):
    eye_height_m: float
    ipd_m: float
    tracker_pose: Pose | None = None


@dataclasses.dataclass(frozen=True)
class Ar(Section):
    screen: Screen | None = None
    projector: Projector | None = None
    viewer: Viewer | None = None
    calibration_file: str | None = None  # relative to the task file (studio.ar reads it)


@dataclasses.dataclass(frozen=True)
class TaskSpec(Section):
    """The whole document, typed. `goals` holds each goal type's own dataclass (`tasks.goals`)."""

    schema: Literal["rehab-studio/task"]
    version: Literal[1]
    metadata: Metadata
    robot: Robot
    patient: Patient
    objects: tuple[TaskObject, ...]
    goals: GoalList
    difficulty: Difficulty
    ar: Ar | None = None

    SECTIONS: ClassVar[tuple[str, ...]] = ("metadata", "robot", "patient", "objects", "goals", "difficulty", "ar")

    def object(self, object_id: str) -> TaskObject:
        for obj in self.objects:
            if obj.id == object_id:
                return obj
        raise KeyError(f"no object with id {object_id!r}")

    def object_index(self, object_id: str) -> int:
        for i, obj in enumerate(self.objects):
            if obj.id == object_id:
                return i
        raise KeyError(f"no object with id {object_id!r}")

    def goal(self, goal_id: str):
        for goal in self.goals:
            if goal.id == goal_id:
                return goal
        raise KeyError(f"no goal with id {goal_id!r}")

    @property
    def active_level(self) -> Level:
        return self.difficulty.levels[self.difficulty.active]

    def object_params(self, object_id: str) -> dict[str, Scalar]:
        """The object's own overrides with the active difficulty level's on top (not yet resolved)."""
        own = self.object(object_id).params
        return {**own, **self.active_level.overrides.get(object_id, {})}
