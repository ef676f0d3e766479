"""Where a new item from the palette goes: the free floor spot nearest the middle of the view from
which the arm reaches the item.

Free: the item's footprint (its meshes' bounding box, turned to face the robot) keeps a gap from
every other object's footprint, from the standing patient and from the robot's base. Reachable:
the flange poses the item's targets need (one of its grasps, every other target) are within the arm's reach bound
(`haptics.robot.SIA5.max_reach_m`), and then, for the first few such spots, the arm reaches them
within its joint limits (`tasks.compile.reachability`, IK). An item without targets is reachable
when its nearest point is within the bound plus the tool. Candidates lie on rings around the
centre, nearest first.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache

import numpy as np

import assets
from tasks.frames import quat_to_matrix

from studio.editor.scene_view import PATIENT_RADIUS_M
from studio.editor.spec_view import params_by_object, spec_of

GAP_M = 0.05  # kept between footprints
ROBOT_BASE_RADIUS_M = 0.2  # the arm's base (or pedestal) on the floor
RING_STEP_M = 0.1
MAX_RADIUS_M = 1.5
DEFAULT_CENTRE_M = (0.7, 0.0)  # in front of the robot, when the view's centre is not known
TURNS = (0.0, math.pi / 2, -math.pi / 2, math.pi)  # yaws tried at a spot, from facing the robot
IK_TRIES = 2  # spots within the reach bound tried with IK (a failed IK costs ~0.5 s) before the nearest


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
    return _world_box(asset_id, json.dumps(params, sort_keys=True), tuple(pos), tuple(quat))


@lru_cache(maxsize=4096)
def _world_box(asset_id: str, params_json: str, pos: tuple, quat: tuple) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = local_box(asset_id, params_json)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    world = corners @ quat_to_matrix(quat).T + np.asarray(pos, float)
    return world.min(axis=0), world.max(axis=0)


def _footprints(task) -> tuple[np.ndarray, np.ndarray]:
    """Every object's footprint on the floor (lower, upper xy corners; (M, 2) each)."""
    params = params_by_object(task)
    boxes = [world_box(o["asset"], params[o["id"]], o["pose"]["pos"], o["pose"]["quat"]) for o in task.objects]
    return (np.array([b[0][:2] for b in boxes]).reshape(-1, 2), np.array([b[1][:2] for b in boxes]).reshape(-1, 2))


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def shoulder_world(task) -> np.ndarray:
    from haptics.robot import SIA5

    base = spec_of(task).robot.base
    return np.asarray(base.pos, float) + quat_to_matrix(base.quat) @ SIA5.shoulder_m


def reach_m(task) -> float:
    """How far from the shoulder the tool's working point can be: the arm's reach bound plus the
    tool's length."""
    from haptics.robot import SIA5

    return float(SIA5.max_reach_m) + _tool_length(json.dumps(spec_of(task).robot.tool.to_json(), sort_keys=True))


@lru_cache(maxsize=64)
def _tool_length(tool_json: str) -> float:
    """Flange to the tool's working point (m), from a task holding only the tool (resolving the
    task under edit would resolve all its objects)."""
    from tasks.compile import tool_point

    try:
        return float(np.linalg.norm(np.asarray(tool_point(_tool_only(tool_json))[0])[:3, 3]))
    except (ValueError, KeyError):
        return 0.0


def _tool_only(tool_json: str):
    import tasks

    data = tasks.new_task_data()
    data["robot"]["tool"] = json.loads(tool_json)
    return tasks.Task(data)


def candidates(centre, step: float = RING_STEP_M, max_radius: float = MAX_RADIUS_M) -> np.ndarray:
    """Points (N, 2) on rings around `centre` (x, y), nearest first; the first is the centre."""
    points = [np.zeros((1, 2))]
    for ring in range(1, int(max_radius / step) + 1):
        radius = ring * step
        angles = np.linspace(0.0, 2 * np.pi, max(6, int(2 * np.pi * radius / step)), endpoint=False)
        points.append(radius * np.column_stack([np.cos(angles), np.sin(angles)]))
    return np.concatenate(points) + np.asarray(centre, float)[:2]


def _disc_clear(lo, hi, centre, radius: float) -> np.ndarray:
    """Which footprints (rows of lo, hi; xy) keep the gap from a disc on the floor."""
    centre = np.asarray(centre, float)[:2]
    nearest = np.clip(centre, lo, hi)
    return np.linalg.norm(nearest - centre, axis=1) >= radius + GAP_M


def _with_only(task, asset_id: str, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0)):
    """A copy of `task` (robot, tool, patient) holding only the new item, at (pos, quat)."""
    import tasks

    spec = spec_of(task)
    return tasks.Task({
        **tasks.new_task_data(), "metadata": spec.metadata.to_json(),
        "robot": spec.robot.to_json(), "patient": spec.patient.to_json(),
        "objects": [{"id": "placed", "asset": asset_id, "pose": {"pos": list(pos), "quat": list(quat)}, "params": {}}],
        "goals": [], "difficulty": {"active": "default", "levels": {"default": {"description": "", "overrides": {}}}}})


def flange_points(task, asset_id: str) -> tuple[np.ndarray, np.ndarray]:
    """Where the flange must be (K, 3; the item's frame, item at the origin) for each of the item's
    grasp and contact targets with the task's tool, and which of them are grasps (K,)."""
    return _flange_points(asset_id, json.dumps(spec_of(task).robot.tool.to_json(), sort_keys=True))


@lru_cache(maxsize=256)
def _flange_points(asset_id: str, tool_json: str) -> tuple[np.ndarray, np.ndarray]:
    """`flange_points` of an item with default parameters for a tool: the same in any task."""
    from tasks.compile import contact_targets, flange_pose_for

    alone = _with_only(_tool_only(tool_json), asset_id)
    try:
        frames = contact_targets(alone)
    except (ValueError, KeyError):
        return np.zeros((0, 3)), np.zeros(0, bool)
    points = np.array([flange_pose_for(alone, frame)[:3, 3] for _, frame in frames]).reshape(-1, 3)
    return points, np.array([_is_grasp(name) for name, _ in frames], bool)


def _is_grasp(target_name: str) -> bool:
    return "/grasp/" in target_name


def reached(results) -> bool:
    """Reach results of one item's targets: the arm needs one of its grasps (it holds it by one)
    and every other target (a paint face's centre and corners, a mount)."""
    grasps = [r.reachable for r in results if _is_grasp(r.name)]
    return all(r.reachable for r in results if not _is_grasp(r.name)) and (not grasps or any(grasps))


def _reached(task, asset_id: str, x: float, y: float, quat) -> bool:
    from tasks.compile import reachability

    try:
        return reached(reachability(_with_only(task, asset_id, (x, y, 0.0), quat)))
    except (ValueError, KeyError):
        return False


def _clear_of_objects(boxes, foot_lo, foot_hi, wanted: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Indices of the `wanted` candidates whose footprint keeps the gap from every object's, the
    nearest first: tested a chunk at a time, stopping at the first chunk that has some (a spot is
    usually found in the first rings). `boxes`: the objects' footprints (`_footprints`)."""
    boxes_lo, boxes_hi = boxes
    for start in range(0, len(wanted), chunk):
        index = start + np.flatnonzero(wanted[start:start + chunk])
        if not len(index):
            continue
        lo, hi = foot_lo[index], foot_hi[index]
        # only the objects near this chunk's spots can touch them
        near = np.all((boxes_lo < hi.max(axis=0) + GAP_M) & (lo.min(axis=0) < boxes_hi + GAP_M), axis=1)
        if near.any():
            near_lo, near_hi = boxes_lo[near], boxes_hi[near]
            touching = np.all((lo[:, None] < near_hi[None] + GAP_M) & (near_lo[None] < hi[:, None] + GAP_M),
                              axis=2).any(axis=1)
            index = index[~touching]
        if len(index):
            return index
    return np.zeros(0, int)


def free_spot(task, asset_id: str, near=None, angle_step_deg: float = 0.0):
    """(x, y, quat wxyz) for a new `asset_id` with default parameters on the floor: free, reachable,
    facing the robot (its front, +x, towards the base), as near `near` (x, y) as there is such a
    spot (searched out to `MAX_RADIUS_M` around `near` and over the arm's reach around the robot; at
    each spot the item may also be turned by `TURNS`). When none is reachable, the nearest free spot, else `near`."""
    centre = DEFAULT_CENTRE_M if near is None else near
    base = np.asarray(spec_of(task).robot.base.pos, float)
    # spots around the centre, and around the robot (where the arm reaches), nearest the centre first
    spots = np.concatenate([candidates(centre), candidates(base[:2], max_radius=reach_m(task) + MAX_RADIUS_M / 2)])
    spots = spots[np.argsort(np.linalg.norm(spots - np.asarray(centre[:2], float), axis=1), kind="stable")]
    # at every spot: facing the robot, then turned a quarter either way (handles at the sides), then back
    points = np.repeat(spots, len(TURNS), axis=0)
    yaw = np.arctan2(base[1] - points[:, 1], base[0] - points[:, 0]) + np.tile(TURNS, len(spots))
    if angle_step_deg > 0:
        step = math.radians(angle_step_deg)
        yaw = np.round(yaw / step) * step
    # the item's footprint at every candidate: its box turned by the yaw (world-aligned bounds)
    lo, hi = local_box(asset_id, "{}")
    middle, half = (lo + hi) / 2, (hi - lo) / 2
    cos, sin = np.cos(yaw), np.sin(yaw)
    centres = points + np.column_stack([cos * middle[0] - sin * middle[1], sin * middle[0] + cos * middle[1]])
    halves = np.column_stack([np.abs(cos) * half[0] + np.abs(sin) * half[1], np.abs(sin) * half[0] + np.abs(cos) * half[1]])
    foot_lo, foot_hi = centres - halves, centres + halves
    free = _disc_clear(foot_lo, foot_hi, spec_of(task).patient.stance.pos, PATIENT_RADIUS_M)
    free &= _disc_clear(foot_lo, foot_hi, base, ROBOT_BASE_RADIUS_M)
    shoulder = shoulder_world(task)
    flange, grasp = flange_points(task, asset_id)
    if len(flange):  # the targets' flange poses within the reach bound (one grasp of them is enough)
        world = np.stack([cos[:, None] * flange[:, 0] - sin[:, None] * flange[:, 1] + points[:, :1],
                          sin[:, None] * flange[:, 0] + cos[:, None] * flange[:, 1] + points[:, 1:],
                          np.broadcast_to(flange[:, 2], (len(points), len(flange)))], axis=2)
        from haptics.robot import SIA5

        near_enough = np.linalg.norm(world - shoulder, axis=2) <= SIA5.max_reach_m
        within = np.all(near_enough[:, ~grasp], axis=1)
        if grasp.any():
            within &= np.any(near_enough[:, grasp], axis=1)
    else:  # nothing to grasp or touch: the item's nearest point within reach of the tool
        box3_lo = np.column_stack([foot_lo, np.full(len(points), lo[2])])
        box3_hi = np.column_stack([foot_hi, np.full(len(points), hi[2])])
        within = np.linalg.norm(np.clip(shoulder, box3_lo, box3_hi) - shoulder, axis=1) <= reach_m(task)
    boxes = _footprints(task)
    good = _clear_of_objects(boxes, foot_lo, foot_hi, free & within)
    if len(good) and len(flange):
        confirmed = next((i for i in good[:IK_TRIES] if _reached(task, asset_id, *points[i], _yaw_quat(float(yaw[i])))),
                         None)
        good = good if confirmed is None else np.asarray([confirmed])
    if not len(good):
        good = _clear_of_objects(boxes, foot_lo, foot_hi, free)
    index = int(good[0]) if len(good) else 0
    x, y = (float(v) for v in points[index])
    return x, y, _yaw_quat(float(yaw[index]))
