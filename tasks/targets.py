"""Where the tool must get to, for the editor's live reach check: `contact_targets(task)` (grasp
and contact frames of the objects) and `reachability(task)` (through `haptics.robot.reachability`)."""

from __future__ import annotations

import math

import numpy as np

from assets.layout import site_name
from tasks.frames import FLIP_ABOUT_X, matrix_to_quat, pose_matrix, quat_to_matrix

PLACEMENT_INSET_M = 0.2
FACE_POINTS = ("centre", "top_left", "top_right", "bottom_left", "bottom_right")


def _rt(task):
    from tasks.document import Task

    return task.resolved if isinstance(task, Task) else task


def face_points(frame: np.ndarray, size, footprint) -> dict[str, np.ndarray]:
    """The centre and four corners of a paintable face (its world `frame`, `size` (w, h) m), inset by
    the tool's `footprint` (w, h) m so the tool stays on it: frames turned to look into the face
    (x along the width, y down the face, z into it), by name (`FACE_POINTS`)."""
    inward = frame @ FLIP_ABOUT_X
    hw = max(size[0] / 2 - footprint[0] / 2, 0.0)
    hh = max(size[1] / 2 - footprint[1] / 2, 0.0)
    out = {}
    for label, (u, v) in zip(FACE_POINTS, ((0.0, 0.0), (-hw, -hh), (hw, -hh), (-hw, hh), (hw, hh))):
        offset = np.eye(4)
        offset[:3, 3] = [u, v, 0.0]
        out[label] = inward @ offset
    return out


def contact_targets(task, params: dict[str, dict] | None = None) -> list[tuple[str, np.ndarray]]:
    """World frames (4x4) the tool's working point must reach, z pointing into the item: each frame
    where the robot holds an item (its mounts, else its grasps), and the centre and four inset
    corners of each paintable face (inset by the tool's footprint). `task`: a Task or ResolvedTask."""
    rt = _rt(task)
    targets = []
    for obj in rt.objects.values():
        # where an item has mounts, the robot holds it there (its grasps are the patient's); a carried
        # item is held by one grasp
        held = "mount" if obj.of_kind("mount") else "grasp"
        carried = rt.held_grasp(obj.id) if obj.id in rt.loose_objects else None
        for aff in obj.affordances:
            frame = obj.frame(aff)
            name = site_name(f"{obj.id}/", aff)
            if aff.kind == held and (carried is None or aff == carried):
                targets.append((name, frame))
            elif aff.kind == "paintable" and len(aff.size) >= 2:
                targets += [(f"{name}/{label}", f) for label, f in face_points(frame, aff.size, rt.tool_footprint).items()]
    return targets + _placement_targets(rt)


def support_frames(task, params: dict[str, dict] | None = None) -> dict[str, np.ndarray]:
    """Level name ("table/top", and "table" for an item's first support) -> world frame (4x4) of the
    support surface's centre; "floor" is the world origin."""
    return dict(_rt(task).support_frames)


def _placement_targets(rt) -> list[tuple[str, np.ndarray]]:
    """For each carried object: the grasp the robot holds it by (the one nearest the robot) at the
    point of the goal's destination support nearest the robot."""
    levels, sizes = rt.support_frames, rt.support_sizes
    base = rt.base[:3, 3]
    out = []
    for goal in rt.spec.goals:
        if goal.type != "crate_transfer" or goal.to_level not in levels:
            continue
        obj = rt.objects[goal.object]
        grasp = rt.held_grasp(obj.id)
        if grasp is None:
            continue
        dest = levels[goal.to_level]
        half = np.maximum(np.asarray(sizes.get(goal.to_level, (0.0, 0.0)), float) / 2 - PLACEMENT_INSET_M, 0.0)
        local = np.linalg.inv(dest) @ np.append(base, 1.0)
        placed = np.eye(4)
        placed[:3, :3] = quat_to_matrix(obj.spec.pose.quat)
        placed[:3, 3] = (dest @ np.array([*np.clip(local[:2], -half, half), 0.0, 1.0]))[:3]
        out.append((f"{site_name(obj.id + '/', grasp)}@{goal.to_level}", placed @ pose_matrix(grasp.pos, grasp.quat)))
    return out


def flange_pose_for(task, tool_frame_world: np.ndarray) -> np.ndarray:
    """The flange pose (4x4, world) that puts the tool's working frame at `tool_frame_world`."""
    tcp, _ = _rt(task).tool_point
    return tool_frame_world @ np.linalg.inv(tcp)


def reachability(task, approach_turns: int = 4) -> list:
    """Which of the task's grasp and contact targets the arm reaches with its tool, within joint limits:
    `haptics.robot.ReachResult`s named by target (`wall/paintable/paint_face/top_left`, ...). The tool
    may turn about the approach axis: each target is tried at `approach_turns` turns before giving up."""
    from haptics.robot import reachability as robot_reach

    rt = _rt(task)
    base = rt.spec.robot.base
    results = []
    for name, frame in contact_targets(rt):
        best = None
        for k in range(max(1, approach_turns)):
            turn = pose_matrix([0, 0, 0], [math.cos(math.pi * k / approach_turns), 0, 0,
                                           math.sin(math.pi * k / approach_turns)])
            flange = flange_pose_for(rt, frame @ turn)
            res = robot_reach([(name, flange[:3, 3], matrix_to_quat(flange[:3, :3]))],
                              base_pos=list(base.pos), base_quat=list(base.quat))[0]
            if best is None or res.reachable or res.position_error_m < best.position_error_m:
                best = res
            if res.reachable or res.reason.startswith("out of reach"):
                break
        results.append(best)
    return results
