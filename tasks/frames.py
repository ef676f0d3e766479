"""Frames shared by the scene compiler, the robot's start (`tasks.home`) and the simulator: pose
matrices and quaternions (wxyz), the tool's working point, and where the robot holds an object.

A leaf module: it imports `assets` and the task document, never `tasks.compile` or `tasks.home`,
so both of those import it (the names stay importable from `tasks.compile` too).
"""

from __future__ import annotations

import numpy as np

import assets
from assets.layout import site_name
from tasks.document import Task
from haptics.robot.rotations import matrix_to_quat, pose_matrix, quat_to_matrix  # noqa: F401 (also imported from here)
from tasks.validation import TaskValidationError

TOOL_PREFIX = "tool/"
ROBOT_PREFIX = "robot/"
FLIP_ABOUT_X = np.diag([1.0, -1.0, -1.0, 1.0])  # a face frame turned to look into the face


# ---------------------------------------------------------------- poses

# ---------------------------------------------------------------- the tool and held objects

def resolved_params(task: Task) -> dict[str, dict]:
    """object id -> the object's parameters with the active difficulty level applied, each resolved
    through its asset (raises TaskValidationError naming the path when a combination is invalid)."""
    out = {}
    overrides = task.active_overrides()
    for i, obj in enumerate(task.objects):
        asset = assets.get(obj["asset"])
        params = {**obj.get("params", {}), **overrides.get(obj["id"], {})}
        try:
            out[obj["id"]] = asset.resolve(params)
        except assets.ParamError as exc:
            raise TaskValidationError([(f"objects[{i}].params.{exc.path}", exc.rule)]) from None
    return out


def _working_affordance(task: Task):
    """The tool's working point: its contact affordance, else its grasp, else None."""
    tool = task.data["robot"]["tool"]
    asset = assets.get(tool["asset"])
    affs = asset.affordances(asset.resolve(tool.get("params", {})))
    for kind in ("contact", "grasp"):
        for aff in affs:
            if aff.kind == kind:
                return aff
    return None


def tool_site(task: Task) -> str | None:
    """The site of the tool's working point (its contact, else its grasp affordance)."""
    aff = _working_affordance(task)
    return None if aff is None else site_name(TOOL_PREFIX, aff)


def tool_point(task: Task) -> tuple[np.ndarray, str]:
    """The tool's working point in the flange frame (4x4, axes = the flange's, so +z is the approach)
    and its name: the tool's contact affordance, else its grasp, else the flange itself."""
    aff = _working_affordance(task)
    if aff is None:
        return np.eye(4), "flange"
    out = np.eye(4)
    out[:3, 3] = aff.pos
    return out, aff.name


def held_grasp(task: Task, object_id: str, params: dict[str, dict] | None = None):
    """The grasp affordance the robot holds a carried object by: the one nearest the robot's base."""
    params = params or resolved_params(task)
    obj = task.object(object_id)
    world = pose_matrix(obj["pose"]["pos"], obj["pose"]["quat"])
    base = np.asarray(task.data["robot"]["base"]["pos"], float)
    grasps = [a for a in assets.get(obj["asset"]).affordances(params[object_id]) if a.kind == "grasp"]
    if not grasps:
        return None
    return min(grasps, key=lambda a: float(np.linalg.norm((world @ np.append(a.pos, 1.0))[:3] - base)))


def held_affordance(task: Task, object_id: str, params: dict[str, dict]):
    """Where the robot holds an object: its first mount, else the grasp nearest the robot."""
    affs = assets.get(task.object(object_id)["asset"]).affordances(params[object_id])
    mounts = [a for a in affs if a.kind == "mount"]
    return mounts[0] if mounts else held_grasp(task, object_id, params)
