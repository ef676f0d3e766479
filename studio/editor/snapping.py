"""Snapping a dragged object: position to a grid, rotation to angle steps, and the object's origin
(which sits on the floor or support surface under the item, see `assets.base`) onto the highest
support surface below it: the floor, a table top, a shelf level.

Pure geometry on poses (position m + quaternion wxyz) so it is testable without a browser.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from haptics.robot.rotations import quat_from_scipy as _wxyz
from haptics.robot.rotations import quat_to_matrix as _matrix
from haptics.robot.rotations import scipy_rotation as _rotation

# How far above a surface an origin may be dropped from, and how far below it may already sit,
# and still land on it (m).
DROP_HEIGHT_M = 0.6
SINK_TOLERANCE_M = 0.05


@dataclass(frozen=True)
class Surface:
    """A horizontal rectangle that items can stand on, in world coordinates."""

    name: str
    center: tuple[float, float, float]
    yaw_rad: float
    size: tuple[float, float]  # full extent along the surface's own x and y (m); inf for the floor

    def contains_xy(self, point) -> bool:
        dx, dy = np.asarray(point[:2], float) - np.asarray(self.center[:2], float)
        c, s = np.cos(-self.yaw_rad), np.sin(-self.yaw_rad)
        local = (c * dx - s * dy, s * dx + c * dy)
        return abs(local[0]) <= self.size[0] / 2 and abs(local[1]) <= self.size[1] / 2


FLOOR = Surface("floor", (0.0, 0.0, 0.0), 0.0, (float("inf"), float("inf")))


def snap_to_grid(pos, grid_m: float) -> tuple[float, float, float]:
    """Round x and y to multiples of `grid_m` (height is left to surface snapping)."""
    if grid_m <= 0:
        return tuple(float(v) for v in pos)
    x, y = (round(float(v) / grid_m) * grid_m for v in pos[:2])
    return (x + 0.0, y + 0.0, float(pos[2]))


def snap_angles(quat_wxyz, step_deg: float) -> tuple[float, float, float, float]:
    """Round the rotation's extrinsic x-y-z Euler angles to multiples of `step_deg`."""
    if step_deg <= 0:
        return tuple(float(v) for v in quat_wxyz)
    angles = _rotation(quat_wxyz).as_euler("xyz", degrees=True)
    snapped = np.round(angles / step_deg) * step_deg
    return _wxyz(Rotation.from_euler("xyz", snapped, degrees=True))


def yaw_of(quat_wxyz) -> float:
    """Rotation about world z (rad) of the item's x axis."""
    x_axis = _rotation(quat_wxyz).apply([1.0, 0.0, 0.0])
    return float(np.arctan2(x_axis[1], x_axis[0]))


def surfaces_of(pos, quat_wxyz, supports) -> list[Surface]:
    """World-frame surfaces of an item placed at (pos, quat) from its `support` affordances
    (`assets.Affordance` with pose in the item frame and `size` = (x, y) extent)."""
    supports = [a for a in supports if a.kind == "support" and len(a.size) >= 2]
    if not supports:
        return []
    rotation = _matrix(quat_wxyz)
    result = []
    for affordance in supports:
        center = rotation @ np.asarray(affordance.pos, float) + np.asarray(pos, float)
        x_axis = (rotation @ _matrix(affordance.quat))[:, 0]
        yaw = float(np.arctan2(x_axis[1], x_axis[0]))
        result.append(Surface(affordance.name, tuple(float(v) for v in center), yaw,
                              (float(affordance.size[0]), float(affordance.size[1]))))
    return result


def drop_height(pos, surfaces: list[Surface]) -> tuple[float, str]:
    """Height (m) and name of the surface the origin at `pos` lands on: the highest one under it
    that is at most `DROP_HEIGHT_M` below and `SINK_TOLERANCE_M` above the origin; else the floor."""
    best = (FLOOR.center[2], FLOOR.name)
    for surface in surfaces:
        height = surface.center[2]
        below = pos[2] - height
        if -SINK_TOLERANCE_M <= below <= DROP_HEIGHT_M and surface.contains_xy(pos) and height > best[0]:
            best = (height, surface.name)
    return best


@dataclass(frozen=True)
class SnapSettings:
    grid_m: float = 0.05
    angle_deg: float = 15.0
    to_surfaces: bool = True


def snap_pose(pos, quat_wxyz, surfaces: list[Surface], settings: SnapSettings):
    """The snapped pose and the name of the surface it rests on (None when surface snapping is off)."""
    pos = snap_to_grid(pos, settings.grid_m)
    quat = snap_angles(quat_wxyz, settings.angle_deg)
    if not settings.to_surfaces:
        return pos, quat, None
    height, name = drop_height(pos, surfaces)
    return (pos[0], pos[1], height), quat, name
