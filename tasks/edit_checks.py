"""The checks `tasks.editing.TaskEditor` runs before an edit: one pose, one goal, one asset's
parameters, a new object's id; each refusal an `EditError` naming the path and the rule."""

from __future__ import annotations

import math
import re
from typing import Any

from tasks.document import copy_json
from tasks.schema import GOAL_SCHEMAS, ID_PATTERN
from tasks.validation import TaskValidationError, param_errors, validation_errors


class EditError(TaskValidationError):
    """An edit was refused; `errors` = [(path, rule)]. The document and history are unchanged."""

    def __init__(self, path: str, rule: str):
        super().__init__([(path, rule)])
        self.path, self.rule = path, rule


def check_params(item, params: dict, path: str) -> None:
    if item is None:
        raise EditError(path, "the object's asset is not in the library")
    errors = param_errors(item, params, path)
    if errors:
        raise EditError(*errors[0])


def new_object_id(task, wanted: str | None, asset_id: str) -> str:
    """`wanted` when it is a free, well-formed id, else the first free "{asset}_{n}"."""
    taken = {o["id"] for o in task.objects}
    if wanted is not None:
        if not isinstance(wanted, str) or not re.fullmatch(ID_PATTERN, wanted):
            raise EditError("objects[].id", "must be lowercase letters, digits and _, starting with a letter")
        if wanted in taken:
            raise EditError("objects[].id", f"duplicate id {wanted!r}")
        return wanted
    base = re.sub(r"[^a-z0-9_]+", "_", asset_id.lower()).strip("_") or "object"
    if not base[0].isalpha():
        base = "o_" + base
    base = base[:56]
    n = 1
    while f"{base}_{n}" in taken:
        n += 1
    return f"{base}_{n}"


def check_goal(task, goal: dict, index: int) -> None:
    """Refuse `goal` (at `index` of the goals) for its own errors only."""
    path = f"goals[{index}]"
    kind = goal.get("type")
    if kind not in GOAL_SCHEMAS:
        raise EditError(f"{path}.type", "must be one of " + ", ".join(GOAL_SCHEMAS))
    trial = copy_json(task.data)
    goals = trial["goals"]
    if index < len(goals):
        goals[index] = goal
    else:
        goals.append(goal)
    # only the goal's own errors: the rest of the document is not this edit's business
    errors = [e for e in validation_errors(trial) if e[0].startswith(path)]
    if errors:
        raise EditError(*errors[0])


def level_objects(goal: dict) -> set[str]:
    return {goal[k].split("/")[0] for k in ("from_level", "to_level") if isinstance(goal.get(k), str)} - {"floor"}


def finite_vector(value: Any, n: int, path: str) -> list[float]:
    try:
        vec = [float(v) for v in value]
    except (TypeError, ValueError):
        raise EditError(path, f"must be {n} numbers") from None
    if len(vec) != n or any(isinstance(v, bool) for v in value):
        raise EditError(path, f"must be {n} numbers")
    if not all(math.isfinite(v) for v in vec):
        raise EditError(path, "must be finite numbers")
    return vec


def normalize_pose(pose: Any, path: str = "pose") -> dict:
    """A pose as {"pos": [x, y, z], "quat": [w, x, y, z]} with a normalised quaternion, from None
    (origin), a dict with `pos` and optional `quat`, or a (pos, quat) pair. Raises EditError."""
    if pose is None:
        return {"pos": [0.0, 0.0, 0.0], "quat": [1.0, 0.0, 0.0, 0.0]}
    if isinstance(pose, dict):
        pos, quat = pose.get("pos"), pose.get("quat", (1.0, 0.0, 0.0, 0.0))
    elif isinstance(pose, (list, tuple)) and len(pose) == 2:
        pos, quat = pose
    else:
        raise EditError(path, "must be (pos, quat) or {pos, quat}")
    pos = finite_vector(pos, 3, f"{path}.pos")
    quat = finite_vector(quat, 4, f"{path}.quat")
    norm = math.sqrt(sum(q * q for q in quat))
    if norm < 1e-9:
        raise EditError(f"{path}.quat", "must not be zero")
    return {"pos": pos, "quat": [q / norm for q in quat]}
