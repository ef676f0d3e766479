"""Where a new item from the palette goes: the free floor spot nearest the middle of the view from
which the arm reaches the item.

Free: the item's footprint (its meshes' bounding box, turned to face the robot) keeps a gap from
every other object's footprint, from the standing patient and from the robot's base. Reachable:
the point of the item nearest the arm's shoulder is within the arm's reach bound
(`haptics.robot.SIA5.max_reach_m`). Candidates lie on rings around the centre, nearest first.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache

import numpy as np

import assets

from studio.editor import snapping
from studio.editor.scene_view import PATIENT_RADIUS_M

GAP_M = 0.05  # kept between footprints
ROBOT_BASE_RADIUS_M = 0.2  # the arm's base (or pedestal) on the floor
RING_STEP_M = 0.1
MAX_RADIUS_M = 3.0
DEFAULT_CENTRE_M = (0.7, 0.0)  # in front of the robot, when the view's centre is not known


@lru_cache(maxsize=1024)
def local_box(asset_id: str, params_json: str) -> tuple[np.ndarray, np.ndarray]:
    """The item's bounding box in its own frame (lower, upper corners, m)."""
    item = assets.get(asset_id)
    try:
        meshes = list(item.meshes(item.resolve(json.loads(params_json))).values())
    except ValueError:
        meshes = []
    if not meshes:
        return np.zeros(3), np.zeros(3)
    corners = np.concatenate([np.asarray(m.bounds) for m in meshes])
    return corners.min(axis=0), corners.max(axis=0)


def world_box(asset_id: str, params: dict, pos, quat) -> tuple[np.ndarray, np.ndarray]:
    """The item's world-aligned bounding box at pose (pos, quat wxyz)."""
    lo, hi = local_box(asset_id, json.dumps(params, sort_keys=True))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    world = corners @ snapping._matrix(quat).T + np.asarray(pos, float)
    return world.min(axis=0), world.max(axis=0)


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def _overlaps_any(lo, hi, boxes_lo: np.ndarray, boxes_hi: np.ndarray) -> bool:
    """True if the footprint lo..hi comes closer than the gap to any footprint (rows of the boxes)."""
    if not len(boxes_lo):
        return False
    return bool(np.any(np.all((lo[:2] < boxes_hi + GAP_M) & (boxes_lo < hi[:2] + GAP_M), axis=1)))


def _overlaps_disc(lo, hi, centre, radius: float) -> bool:
    nearest = np.clip(np.asarray(centre[:2], float), lo[:2], hi[:2])
    return float(np.linalg.norm(nearest - np.asarray(centre[:2], float))) < radius + GAP_M


def shoulder_world(task) -> np.ndarray:
    from haptics.robot import SIA5

    base = task.data["robot"]["base"]
    return np.asarray(base["pos"], float) + snapping._matrix(base["quat"]) @ SIA5.shoulder_m


def reach_m() -> float:
    from haptics.robot import SIA5

    return float(SIA5.max_reach_m)


def candidates(centre, step: float = RING_STEP_M, max_radius: float = MAX_RADIUS_M):
    """Points on rings around `centre` (x, y), nearest first; the first is the centre itself."""
    yield float(centre[0]), float(centre[1])
    for ring in range(1, int(max_radius / step) + 1):
        radius = ring * step
        count = max(6, int(2 * math.pi * radius / step))
        for k in range(count):
            angle = 2 * math.pi * k / count
            yield float(centre[0] + radius * math.cos(angle)), float(centre[1] + radius * math.sin(angle))


def free_spot(task, asset_id: str, near=None, angle_step_deg: float = 0.0):
    """(x, y, quat wxyz) for a new `asset_id` with default parameters: free, reachable, facing the
    robot (its front, +x, towards the base), as near `near` (x, y) as there is such a spot. When
    none is found within `MAX_RADIUS_M`, the nearest free spot, else `near` itself."""
    centre = DEFAULT_CENTRE_M if near is None else near
    base = np.asarray(task.data["robot"]["base"]["pos"], float)
    shoulder, reach = shoulder_world(task), reach_m()
    taken = [world_box(o["asset"], task.object_params(o["id"]), o["pose"]["pos"], o["pose"]["quat"])
             for o in task.objects]
    taken_lo = np.array([box[0][:2] for box in taken]).reshape(-1, 2)
    taken_hi = np.array([box[1][:2] for box in taken]).reshape(-1, 2)
    patient = task.data["patient"]["stance"]["pos"]
    first_free = None
    for x, y in candidates(centre):
        yaw = math.atan2(base[1] - y, base[0] - x)
        quat = snapping.snap_angles(_yaw_quat(yaw), angle_step_deg)
        lo, hi = world_box(asset_id, {}, (x, y, 0.0), quat)
        if _overlaps_any(lo, hi, taken_lo, taken_hi) or _overlaps_disc(lo, hi, patient, PATIENT_RADIUS_M) \
                or _overlaps_disc(lo, hi, base, ROBOT_BASE_RADIUS_M):
            continue
        if float(np.linalg.norm(np.clip(shoulder, lo, hi) - shoulder)) <= reach:
            return x, y, quat
        first_free = first_free or (x, y, quat)
    if first_free is not None:
        return first_free
    return float(centre[0]), float(centre[1]), snapping.snap_angles(_yaw_quat(0.0), angle_step_deg)
