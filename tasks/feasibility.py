"""Can a task's goals be met at all with its objects as parameterised? (`rehab-studio validate`)

A goal that asks more than its object's joint allows can never be scored as reached:
`min_distance_m: 5` on a drawer with 0.3 m of travel, or a bar held at an angle beyond its hinge
limit. Each finding is (JSON path of the goal field, rule), in the validation errors' style.
"""

from __future__ import annotations

import math

import assets

from tasks.document import Task


def goal_problems(task: Task) -> list[tuple[str, str]]:
    """(path, rule) for every goal its object's joint cannot reach (active difficulty level)."""
    problems = []
    for i, goal in enumerate(task.goals):
        check = _CHECKS.get(goal.get("type"))
        oid = goal.get("object")
        if check is None or oid not in task.object_ids():
            continue
        item = assets.get(task.object(oid)["asset"])
        joints = [a.data for a in item.affordances(item.resolve(task.object_params(oid))) if a.kind == "joint"]
        problem = check(goal, oid, joints)
        if problem:
            problems.append((f"goals[{i}].{problem[0]}", problem[1]))
    return problems


def _drawer_open(goal: dict, oid: str, joints: list[dict]):
    travel = max((j["range"][1] for j in joints if j.get("type") == "slide"), default=None)
    if travel is None:
        return "object", f"{oid} has no sliding joint to open"
    if goal["min_distance_m"] > travel:
        return ("min_distance_m", f"{goal['min_distance_m']:g} m is more than {oid}'s travel of {travel:g} m: "
                                  "the goal can never be reached")
    return None


def _bar_hold(goal: dict, oid: str, joints: list[dict]):
    hinges = [j for j in joints if j.get("type") == "hinge"]
    if not hinges:
        return "object", f"{oid} has no hinge to tilt"
    low, high = min(j["range"][0] for j in hinges), max(j["range"][1] for j in hinges)
    if not low <= goal["angle_rad"] <= high:
        return ("angle_rad", f"{math.degrees(goal['angle_rad']):.1f} deg is outside {oid}'s tilt range "
                             f"{math.degrees(low):.1f}..{math.degrees(high):.1f} deg: the goal can never be reached")
    return None


_CHECKS = {"drawer_open": _drawer_open, "bar_hold": _bar_hold}
