"""Frames shared by the scene compiler, the robot's start (`tasks.home`) and the simulator: pose
matrices and quaternions (wxyz), the tool's working point, and where the robot holds an object.

A leaf module: it imports the task document only, never `tasks.compile` or `tasks.home`, so both
of those import it (the names stay importable from `tasks.compile` too). The task helpers are thin
views of `task.resolved`.
"""

from __future__ import annotations

import numpy as np

from tasks.document import Task

TOOL_PREFIX = "tool/"
ROBOT_PREFIX = "robot/"
FLIP_ABOUT_X = np.diag([1.0, -1.0, -1.0, 1.0])  # a face frame turned to look into the face


# ---------------------------------------------------------------- poses

def quat_to_matrix(quat) -> np.ndarray:
    """Rotation matrix (3x3) of a quaternion wxyz (normalised first)."""
    w, x, y, z = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion wxyz of a rotation matrix (MuJoCo's conversion)."""
    import mujoco

    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, dtype=float).ravel())
    return quat


def pose_matrix(pos, quat) -> np.ndarray:
    """Homogeneous transform (4x4) of a position (m) and quaternion wxyz."""
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(quat)
    out[:3, 3] = pos
    return out


# ---------------------------------------------------------------- the tool and held objects
# Thin views of `task.resolved` (tasks.resolved.ResolvedTask): each takes a Task or a ResolvedTask.

def _rt(task):
    return task.resolved if isinstance(task, Task) else task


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
