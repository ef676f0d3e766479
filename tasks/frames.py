"""Frames shared by the scene compiler, the robot's start (`tasks.home`) and the simulator: pose
matrices and quaternions (wxyz), the tool's working point, and where the robot holds an object.

A leaf module: it imports nothing of `tasks`, so the compiler, `tasks.home` and the resolver all
import it (the names stay importable from `tasks.compile` too). The task helpers are thin views of
`task.resolved`.
"""

from __future__ import annotations

import numpy as np

from haptics.robot.rotations import matrix_to_quat, pose_matrix, quat_to_matrix  # noqa: F401 (also imported from here)

TOOL_PREFIX = "tool/"
ROBOT_PREFIX = "robot/"
FLIP_ABOUT_X = np.diag([1.0, -1.0, -1.0, 1.0])  # a face frame turned to look into the face


# ---------------------------------------------------------------- the tool and held objects
# Thin views of `task.resolved` (tasks.resolved.ResolvedTask): each takes a Task or a ResolvedTask.

def _rt(task):
    return getattr(task, "resolved", task)  # a Task (tasks.document) has one; a ResolvedTask is one


def resolved_params(task) -> dict[str, dict]:
    """object id -> the object's parameters with the active difficulty level applied, each resolved
    through its asset (raises TaskValidationError naming the path when a combination is invalid)."""
    return _rt(task).params


def tool_site(task) -> str | None:
    """The site of the tool's working point (its contact, else its grasp affordance)."""
    return _rt(task).tool_site


def tool_point(task) -> tuple[np.ndarray, str]:
    """The tool's working point in the flange frame (4x4, axes = the flange's, so +z is the approach)
    and its name: the tool's contact affordance, else its grasp, else the flange itself."""
    return _rt(task).tool_point


def held_grasp(task, object_id: str, params: dict[str, dict] | None = None):
    """The grasp affordance the robot holds a carried object by: the one nearest the robot's base."""
    return _rt(task).held_grasp(object_id)


def held_affordance(task, object_id: str, params: dict[str, dict] | None = None):
    """Where the robot holds an object: its first mount, else the grasp nearest the robot."""
    return _rt(task).held_affordance(object_id)
