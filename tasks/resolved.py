"""A task resolved against the asset library, once per document version (`task.resolved`): each
object's parameters with the active difficulty level applied and checked by its asset, its
affordances and world pose; the tool's; and what follows from them (where the robot holds an
object, the support levels). The compiler, the robot's start (`tasks.home`), the simulator and the
editor all read this one result instead of resolving again.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Mapping

import numpy as np

import assets
from assets.layout import site_name
from tasks.frames import TOOL_PREFIX, pose_matrix
from tasks.model import TaskObject, TaskSpec
from tasks.validation import TaskValidationError


@dataclass(frozen=True, eq=False)
class ResolvedObject:
    """One object: `params` resolved (difficulty applied), its `affordances` at them, `world` (4x4)."""

    index: int
    spec: TaskObject
    asset: Any
    params: dict
    affordances: tuple
    world: np.ndarray

    @property
    def id(self) -> str:
        return self.spec.id

    def frame(self, aff) -> np.ndarray:
        """World frame (4x4) of one of this object's affordances."""
        return self.world @ pose_matrix(aff.pos, aff.quat)

    def of_kind(self, kind: str) -> list:
        return [a for a in self.affordances if a.kind == kind]


@dataclass(frozen=True, eq=False)
class ResolvedTool:
    asset: Any
    params: dict
    affordances: tuple


@dataclass(frozen=True, eq=False)
class ResolvedTask:
    """`spec` resolved: `objects` by id (in document order), the `tool`, the robot's `base` (4x4)."""

    spec: TaskSpec
    objects: Mapping[str, ResolvedObject]
    tool: ResolvedTool
    base: np.ndarray

    @property
    def params(self) -> dict[str, dict]:
        """object id -> resolved parameters."""
        return {oid: obj.params for oid, obj in self.objects.items()}

    # ---------------------------------------------------------------- the tool
    @cached_property
    def working_affordance(self):
        """The tool's working point: its contact affordance, else its grasp, else None."""
        for kind in ("contact", "grasp"):
            for aff in self.tool.affordances:
                if aff.kind == kind:
                    return aff
        return None

    @property
    def tool_site(self) -> str | None:
        aff = self.working_affordance
        return None if aff is None else site_name(TOOL_PREFIX, aff)

    @cached_property
    def tool_point(self) -> tuple[np.ndarray, str]:
        """The working point in the flange frame (4x4) and its name ("flange" without one)."""
        aff = self.working_affordance
        if aff is None:
            return np.eye(4), "flange"
        out = np.eye(4)
        out[:3, 3] = aff.pos
        return out, aff.name

    @cached_property
    def tool_footprint(self) -> tuple[float, float]:
        """(width, height) m of the tool's contact patch, (0, 0) without one."""
        return next((tuple(a.size[:2]) for a in self.tool.affordances if a.kind == "contact" and len(a.size) >= 2),
                    (0.0, 0.0))

    # ---------------------------------------------------------------- holding objects
    @cached_property
    def loose_objects(self) -> frozenset[str]:
        """Objects that move freely in the room (a free joint): those a goal carries between levels."""
        from tasks.goals.registry import goal_type

        return frozenset(g.object for g in self.spec.goals if goal_type(g.type).needs.loose)

    def held_grasp(self, object_id: str):
        """The grasp affordance the robot holds a carried object by: the one nearest the robot's base."""
        obj = self.objects[object_id]
        base = self.base[:3, 3]
        grasps = obj.of_kind("grasp")
        if not grasps:
            return None
        return min(grasps, key=lambda a: float(np.linalg.norm((obj.world @ np.append(a.pos, 1.0))[:3] - base)))

    def held_affordance(self, object_id: str):
        """Where the robot holds an object: its first mount, else the grasp nearest the robot."""
        mounts = self.objects[object_id].of_kind("mount")
        return mounts[0] if mounts else self.held_grasp(object_id)

    # ---------------------------------------------------------------- support levels
    @cached_property
    def support_frames(self) -> dict[str, np.ndarray]:
        """Level name ("table/top", and "table" for an item's first support) -> world frame (4x4) of
        the support surface's centre; "floor" is the world origin."""
        frames = {"floor": np.eye(4)}
        for obj in self.objects.values():
            for aff in obj.of_kind("support"):
                frame = obj.frame(aff)
                frames.setdefault(obj.id, frame)
                frames[f"{obj.id}/{aff.name}"] = frame
        return frames

    @cached_property
    def support_sizes(self) -> dict[str, tuple]:
        sizes = {}
        for obj in self.objects.values():
            for aff in obj.of_kind("support"):
                if len(aff.size) >= 2:
                    sizes.setdefault(obj.id, aff.size[:2])
                    sizes[f"{obj.id}/{aff.name}"] = aff.size[:2]
        return sizes

    def level_height(self, level: str) -> float:
        """Height (m) of a support level; 0 (the floor) for one the task does not have."""
        frame = self.support_frames.get(level)
        return 0.0 if frame is None else float(frame[2, 3])


def resolve(spec: TaskSpec) -> ResolvedTask:
    """Resolve every object and the tool of a (validated) spec; a combination of overrides that is
    invalid only together raises `TaskValidationError` naming the path."""
    overrides = spec.active_level.overrides
    objects = {}
    for i, obj in enumerate(spec.objects):
        asset = assets.get(obj.asset)
        try:
            params = asset.resolve({**obj.params, **overrides.get(obj.id, {})})
        except assets.ParamError as exc:
            raise TaskValidationError([(f"objects[{i}].params.{exc.path}", exc.rule)]) from None
        world = pose_matrix(obj.pose.pos, obj.pose.quat)
        world.flags.writeable = False
        objects[obj.id] = ResolvedObject(i, obj, asset, params, tuple(asset.affordances(params)), world)
    tool_asset = assets.get(spec.robot.tool.asset)
    try:
        tool_params = tool_asset.resolve(dict(spec.robot.tool.params))
    except assets.ParamError as exc:
        raise TaskValidationError([(f"robot.tool.params.{exc.path}", exc.rule)]) from None
    tool = ResolvedTool(tool_asset, tool_params, tuple(tool_asset.affordances(tool_params)))
    base = pose_matrix(spec.robot.base.pos, spec.robot.base.quat)
    base.flags.writeable = False
    return ResolvedTask(spec, objects, tool, base)
