"""Rotations and poses, the one home for them in tasks, haptics and studio (assets, which imports
none of ours, uses trimesh.transformations, whose quaternions are wxyz too).

Quaternions are w, x, y, z (MuJoCo's and viser's order) at every interface; scipy's Rotation is
x, y, z, w, so `scipy_rotation` / `quat_from_scipy` convert at that edge. Matrices rotate column
vectors (world = R @ local); a pose matrix is 4x4 homogeneous.

`rotation_rows` is the 1 kHz path: plain float arithmetic (on one 4-vector, each numpy call costs
more than the work), no checks, so a NaN quaternion gives a NaN rotation rather than an exception
in the middle of a tick. Everything else checks its input.
"""
from __future__ import annotations

import math

import numpy as np


def rotation_rows(quat_wxyz) -> tuple:
    """The rows of the 3x3 rotation of a quaternion wxyz (normalised), as tuples of floats. Unchecked."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float).tolist()
    scale = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * scale, x * scale, y * scale, z * scale
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _checked_quat(quat) -> np.ndarray:
    q = np.asarray(quat, dtype=float)
    norm = float(np.linalg.norm(q)) if q.shape == (4,) else math.nan
    if q.shape != (4,) or not math.isfinite(norm) or norm < 1e-9:
        raise ValueError("quat_wxyz: must be 4 finite numbers with a non-zero norm")
    return q / norm


def quat_to_matrix(quat_wxyz) -> np.ndarray:
    """The 3x3 rotation matrix of a quaternion wxyz (normalised first); ValueError for a bad one."""
    return np.array(rotation_rows(_checked_quat(quat_wxyz)))


def matrix_to_quat(rotation) -> np.ndarray:
    """The unit quaternion wxyz (w >= 0) of a 3x3 rotation matrix (Shepperd's method: from the
    largest of the trace and the diagonal, so it is accurate for every rotation)."""
    m = np.asarray(rotation, dtype=float)
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        raise ValueError("rotation: must be a finite 3x3 matrix")
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    i = int(np.argmax([trace, m[0, 0], m[1, 1], m[2, 2]]))
    if i == 0:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif i == 1:
        s = 2.0 * math.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif i == 2:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q) / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def pose_matrix(pos, quat_wxyz) -> np.ndarray:
    """The 4x4 homogeneous transform of a position (m) and a quaternion wxyz."""
    out = np.eye(4)
    out[:3, :3] = quat_to_matrix(quat_wxyz)
    out[:3, 3] = np.asarray(pos, dtype=float)
    return out


def axis_angle_matrix(axis, angle_rad: float) -> np.ndarray:
    """The rotation by `angle_rad` about the unit vector `axis` (Rodrigues' formula)."""
    x, y, z = np.asarray(axis, dtype=float)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1 - math.cos(angle_rad)) * (k @ k)


def scipy_rotation(quat_wxyz):
    """A scipy.spatial.transform.Rotation of a quaternion wxyz."""
    from scipy.spatial.transform import Rotation

    w, x, y, z = _checked_quat(quat_wxyz)
    return Rotation.from_quat([x, y, z, w])


def quat_from_scipy(rotation) -> tuple[float, float, float, float]:
    """The quaternion wxyz (w >= 0, one canonical sign, so equal rotations compare equal) of a
    scipy Rotation."""
    x, y, z, w = rotation.as_quat()
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    return (float(w), float(x), float(y), float(z))
