"""Undoable editing of a task document: the operations the browser editor calls.

    editor = TaskEditor(tasks.templates.make("crate_lift"))
    editor.subscribe(lambda change: print(change.label, change.object_ids))
    cid = editor.add_object("crate", pose=([0.5, 0.2, 0.0], [1, 0, 0, 0]))   # -> "crate_2"
    editor.set_param(cid, "mass_kg", 12.0)      # refused with EditError if out of range
    with editor.batch("drag crate"):              # many moves, one undo step
        editor.move_object(cid, [0.6, 0.2, 0.0])
    editor.undo(); editor.redo()

Every operation checks only what it touches (an asset's ParamSpec, one pose, one goal), so edits stay
cheap with hundreds of objects; `validate()` runs the full document check on demand. A refused
operation raises `EditError` (a `TaskValidationError`, so a ValueError naming the JSON path and the
rule) and leaves the document and the history unchanged.

Internally a command is a list of primitive changes to the JSON dict (set a key / insert into or
delete from a list) with the old values kept, so undo and redo cost what the edit cost.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Sequence

from tasks.document import Task, copy_json, new_task_data
from tasks.edit_checks import EditError, check_goal, check_params, new_object_id, normalize_pose
from tasks.edit_checks import finite_vector as _finite_vector, level_objects as _level_object
from tasks.schema import HANDS, PURPOSES, SIDES
from tasks.validation import Error, json_path, lookup_asset, validation_errors

__all__ = ["ACTIONS", "Change", "EditError", "TaskEditor", "normalize_pose"]

DUPLICATE_OFFSET_M = (0.1, 0.1, 0.0)
_MISSING = object()


@dataclass(frozen=True)
class Change:
    """What a listener is told after every edit, undo and redo.

    kind: "do", "undo" or "redo"; label: the command's name ("add crate_2", "move crate_2", ...);
    object_ids: ids of objects added/removed/changed (empty for metadata-only edits);
    sections: top-level document keys touched ("objects", "goals", "metadata", ...; "*" = everything);
    counter: the editor's change counter after this change;
    actions: what the command did, read off its primitive changes (a subset of `ACTIONS`; undo and
    redo report the command's own actions, e.g. undoing an "add" reports "add").
    """

    kind: str
    label: str
    object_ids: frozenset[str]
    sections: frozenset[str]
    counter: int
    actions: frozenset[str] = frozenset()

    @property
    def action(self) -> str:
        """The most far-reaching of `actions` (in `ACTIONS` order): "replace" beats "add", ..."""
        return next((a for a in ACTIONS if a in self.actions), "edit")


# What a command can do, most far-reaching first; `_action_of` tells one primitive change's.
ACTIONS = ("replace", "add", "remove", "rename", "param", "move", "difficulty", "goal", "tool", "robot",
           "patient", "metadata", "edit")
_SECTION_ACTIONS = {"goals": "goal", "difficulty": "difficulty", "patient": "patient", "metadata": "metadata"}


def _action_of(op: "_Op") -> str:
    path = op.path
    if not path:
        return "replace"
    if path[0] == "objects":
        if len(path) == 1:
            return "add" if op.kind == "insert" else "remove"
        return {"pose": "move", "params": "param", "id": "rename"}.get(path[2] if len(path) > 2 else "", "edit")
    if path[0] == "robot":
        return "tool" if path[1:2] == ("tool",) else "robot"
    return _SECTION_ACTIONS.get(path[0], "edit")


@dataclass
class _Op:
    """One primitive change: `set` a dict key/list item (old or new may be _MISSING = absent), or
    `insert`/`delete` a list item at `index`."""

    kind: str
    path: tuple
    old: Any = _MISSING
    new: Any = _MISSING
    index: int = 0

    def inverse(self) -> "_Op":
        if self.kind == "set":
            return _Op("set", self.path, self.new, self.old)
        return _Op("delete" if self.kind == "insert" else "insert", self.path, self.new, self.old, self.index)


@dataclass
class _Command:
    label: str
    ops: list[_Op] = field(default_factory=list)
    object_ids: set[str] = field(default_factory=set)
    serial: int = 0


class TaskEditor:
    """A command history over one `Task`. Read the document through `editor.task` (never mutate it
    directly); change it only through the methods below."""

    def __init__(self, task: Task | None = None, max_history: int = 500):
        self._task = task if task is not None else Task(new_task_data())
        self._undo: list[_Command] = []
        self._redo: list[_Command] = []
        self._listeners: list[Callable[[Change], None]] = []
        self._batch: _Command | None = None
        self._batch_depth = 0
        self._serial = 0
        self._saved_serial = 0
        self.counter = 0  # increases on every edit, undo and redo
        self.max_history = max_history

    # ------------------------------------------------------------ state
    @property
    def task(self) -> Task:
        return self._task

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    @property
    def modified(self) -> bool:
        """True when the document differs (by history) from the last `mark_saved()` / the start."""
        return (self._undo[-1].serial if self._undo else 0) != self._saved_serial

    def mark_saved(self) -> None:
        self._saved_serial = self._undo[-1].serial if self._undo else 0

    def undo_label(self) -> str | None:
        return self._undo[-1].label if self._undo else None

    def redo_label(self) -> str | None:
        return self._redo[-1].label if self._redo else None

    def subscribe(self, listener: Callable[[Change], None]) -> Callable[[], None]:
        """Call `listener(change)` after every change; returns a function that unsubscribes it."""
        self._listeners.append(listener)
        return lambda: self._listeners.remove(listener) if listener in self._listeners else None

    def validate(self) -> list[Error]:
        """The full document check (schema + semantics): [(path, rule)], empty when valid."""
        return validation_errors(self._task.data)

    # ------------------------------------------------------------ objects
    def add_object(self, asset: str, pose: Any = None, params: dict | None = None, id: str | None = None) -> str:
        """Add an instance of library item `asset`; returns its id (given, or auto like "crate_2")."""
        item = lookup_asset(asset)
        if item is None:
            raise EditError("objects[].asset", f"unknown asset {asset!r}")
        if item.is_tool:
            raise EditError("objects[].asset", f"{asset!r} is a tool; use set_tool")
        object_id = self._new_id(id, item.id)
        params = dict(params or {})
        self._check_params(item, params, f"objects[{len(self._task.objects)}].params")
        obj = {"id": object_id, "asset": item.id, "pose": normalize_pose(pose, "pose"), "params": params}
        self._run(f"add {object_id}", [_Op("insert", ("objects",), new=obj, index=len(self._task.objects))],
                  {object_id})
        return object_id

    def remove_object(self, object_id: str) -> None:
        """Remove an object, and the goals and difficulty overrides that refer to it (one undo step)."""
        index = self._index(object_id)
        ops = [_Op("delete", ("objects",), old=copy_json(self._task.objects[index]), index=index)]
        goals = self._task.goals
        for i in reversed(range(len(goals))):
            if goals[i].get("object") == object_id or _level_object(goals[i]) & {object_id}:
                ops.append(_Op("delete", ("goals",), old=copy_json(goals[i]), index=i))
        for name, level in self._task.data["difficulty"]["levels"].items():
            if object_id in level.get("overrides", {}):
                ops.append(_Op("set", ("difficulty", "levels", name, "overrides", object_id),
                               old=copy_json(level["overrides"][object_id])))
        self._run(f"remove {object_id}", ops, {object_id})

    def move_object(self, object_id: str, pos: Sequence[float], quat: Sequence[float] | None = None) -> None:
        """Set an object's position (m) and, if given, orientation (wxyz; normalised)."""
        index = self._index(object_id)
        old = self._task.objects[index]["pose"]
        new = normalize_pose((pos, old["quat"] if quat is None else quat), f"objects[{index}].pose")
        self._run(f"move {object_id}", [_Op("set", ("objects", index, "pose"), copy_json(old), new)], {object_id})

    def duplicate_object(self, object_id: str) -> str:
        """Copy an object (same asset and params) next to it; returns the new id."""
        src = self._task.objects[self._index(object_id)]
        pos = [p + d for p, d in zip(src["pose"]["pos"], DUPLICATE_OFFSET_M)]
        return self.add_object(src["asset"], (pos, src["pose"]["quat"]), copy_json(src["params"]))

    def rename_object(self, object_id: str, new_id: str) -> None:
        """Change an object's id, and every goal/override that refers to it."""
        index = self._index(object_id)
        new_id = self._new_id(new_id, "")
        ops = [_Op("set", ("objects", index, "id"), object_id, new_id)]
        for i, goal in enumerate(self._task.goals):
            if goal.get("object") == object_id:
                ops.append(_Op("set", ("goals", i, "object"), object_id, new_id))
            for key in ("from_level", "to_level"):
                level = goal.get(key, "")
                if level.split("/")[0] == object_id:
                    ops.append(_Op("set", ("goals", i, key), level, new_id + level[len(object_id):]))
        for name, level in self._task.data["difficulty"]["levels"].items():
            if object_id in level.get("overrides", {}):
                value = level["overrides"][object_id]
                base = ("difficulty", "levels", name, "overrides")
                ops += [_Op("set", base + (object_id,), copy_json(value)), _Op("set", base + (new_id,), new=copy_json(value))]
        self._run(f"rename {object_id} to {new_id}", ops, {object_id, new_id})

    def set_param(self, object_id: str, name: str, value: Any) -> None:
        """Override one parameter (checked against the asset's ParamSpec range); `None` removes the
        override (back to the asset's default)."""
        index = self._index(object_id)
        obj = self._task.objects[index]
        if value is not None:
            self._check_params(lookup_asset(obj["asset"]), {name: value}, f"objects[{index}].params")
        old = obj["params"].get(name, _MISSING)
        new = _MISSING if value is None else value
        if old is _MISSING and new is _MISSING:
            return
        self._run(f"set {object_id}.{name}", [_Op("set", ("objects", index, "params", name), old, new)], {object_id})

    # ------------------------------------------------------------ robot, patient, metadata
    def set_metadata(self, **fields: Any) -> None:
        """name=, author=, purpose= ("FCE", "ADL", "gait"), notes=."""
        rules = {"name": None, "author": None, "notes": None, "purpose": PURPOSES}
        self._set_fields(("metadata",), fields, rules, "metadata")

    def set_patient(self, **fields: Any) -> None:
        """stance= (pos, quat) or {"pos", "quat"}, affected_side= left/right/none, handedness= left/right."""
        if "stance" in fields:
            fields["stance"] = normalize_pose(fields["stance"], "patient.stance")
        rules = {"stance": None, "affected_side": SIDES, "handedness": HANDS}
        self._set_fields(("patient",), fields, rules, "patient")

    def set_robot_base(self, pos: Sequence[float], quat: Sequence[float] = (1.0, 0.0, 0.0, 0.0)) -> None:
        new = normalize_pose((pos, quat), "robot.base")
        self._run("move robot", [_Op("set", ("robot", "base"), copy_json(self._task.data["robot"]["base"]), new)])

    def set_robot_home(self, joints_rad: Sequence[float] | None = None, tool_pose: Any = None) -> None:
        """State the robot's start: joint angles (rad, S..T) or a world pose of the tool's working
        point; neither clears it (the compiler then derives the start from the goals)."""
        from tasks.validation import home_errors

        if joints_rad is not None and tool_pose is not None:
            raise EditError("robot.home", "must give exactly one of joints_rad, tool_pose")
        if joints_rad is not None:
            new: Any = {"joints_rad": _finite_vector(joints_rad, 7, "robot.home.joints_rad")}
            errors = home_errors({"home": new})
            if errors:
                raise EditError(*errors[0])
        elif tool_pose is not None:
            new = {"tool_pose": normalize_pose(tool_pose, "robot.home.tool_pose")}
        else:
            new = _MISSING
        old = copy_json(self._task.data["robot"].get("home", _MISSING))
        self._run("robot home", [_Op("set", ("robot", "home"), old, new)])

    def set_tool(self, asset: str, params: dict | None = None) -> None:
        """Put library tool `asset` on the flange with parameter overrides `params`."""
        item = lookup_asset(asset)
        if item is None or not item.is_tool:
            raise EditError("robot.tool.asset", f"{asset!r} is not a tool in the library")
        params = dict(params or {})
        self._check_params(item, params, "robot.tool.params")
        old = copy_json(self._task.data["robot"]["tool"])
        self._run(f"tool {asset}", [_Op("set", ("robot", "tool"), old, {"asset": item.id, "params": params})])

    def set_admittance(self, **fields: Sequence[float]) -> None:
        """mass_kg=[x, y, z], damping_n_s_per_m=[...], stiffness_n_per_m=[...], inertia_kg_m2=[...],
        rot_damping_n_m_s_per_rad=[...], rot_stiffness_n_m_per_rad=[...] (SI units)."""
        current = self._task.data["robot"]["admittance"]
        ops = []
        for key, value in fields.items():
            path = f"robot.admittance.{key}"
            if key not in current:
                raise EditError(path, f"unknown field (allowed: {', '.join(current)})")
            vec = _finite_vector(value, 3, path)
            positive = key in ("mass_kg", "inertia_kg_m2")
            if any(v < 0 or (positive and v == 0) for v in vec):
                raise EditError(path, "must be > 0" if positive else "must be >= 0")
            ops.append(_Op("set", ("robot", "admittance", key), list(current[key]), vec))
        self._run("admittance", ops)

    # ------------------------------------------------------------ goals and difficulty
    def set_goal(self, goal: dict) -> None:
        """Add a goal, or replace the goal with the same `id` (validated against its type's schema and
        the objects it refers to)."""
        goal = copy_json(goal)
        goals = self._task.goals
        index = next((i for i, g in enumerate(goals) if g.get("id") == goal.get("id")), len(goals))
        self._check_goal(goal, index)
        if index < len(goals):
            op = _Op("set", ("goals", index), copy_json(goals[index]), goal)
        else:
            op = _Op("insert", ("goals",), new=goal, index=index)
        self._run(f"goal {goal['id']}", [op], {goal["object"]} if "object" in goal else set())

    def remove_goal(self, goal_id: str) -> None:
        goals = self._task.goals
        index = next((i for i, g in enumerate(goals) if g.get("id") == goal_id), None)
        if index is None:
            raise EditError("goals", f"no goal with id {goal_id!r}")
        self._run(f"remove goal {goal_id}", [_Op("delete", ("goals",), old=copy_json(goals[index]), index=index)])

    def set_difficulty(self, level: str, overrides: dict[str, dict] | None = None, *,
                       description: str | None = None, activate: bool = False) -> None:
        """Create or replace difficulty `level` = parameter overrides by object id (each checked against
        the object's asset); `activate=True` also makes it the active level."""
        if not isinstance(level, str) or not 1 <= len(level) <= 64:
            raise EditError("difficulty.levels", "a level name must be 1-64 characters")
        levels = self._task.data["difficulty"]["levels"]
        base = json_path(["difficulty", "levels", level, "overrides"])
        overrides = copy_json(overrides if overrides is not None else levels.get(level, {}).get("overrides", {}))
        for oid, params in overrides.items():
            if not isinstance(params, dict):
                raise EditError(f"{base}.{oid}", "must be an object of parameter values")
            self._check_params(lookup_asset(self._task.objects[self._index(oid)]["asset"]), params, f"{base}.{oid}")
        old_level = levels.get(level, {})
        new_level = {"description": description if description is not None else old_level.get("description", ""),
                     "overrides": overrides}
        ops = [_Op("set", ("difficulty", "levels", level), copy_json(levels.get(level, _MISSING)), new_level)]
        if activate:
            ops.append(_Op("set", ("difficulty", "active"), self._task.data["difficulty"]["active"], level))
        self._run(f"difficulty {level}", ops, set(overrides))

    def set_active_difficulty(self, level: str) -> None:
        if level not in self._task.data["difficulty"]["levels"]:
            raise EditError("difficulty.active", f"no level {level!r}")
        self._run(f"difficulty {level}", [_Op("set", ("difficulty", "active"),
                                              self._task.data["difficulty"]["active"], level)],
                  set(self._task.active_overrides()) | set(self._task.data["difficulty"]["levels"][level]["overrides"]))

    def remove_difficulty(self, level: str) -> None:
        difficulty = self._task.data["difficulty"]
        if level not in difficulty["levels"]:
            raise EditError("difficulty.levels", f"no level {level!r}")
        if difficulty["active"] == level or len(difficulty["levels"]) == 1:
            raise EditError(json_path(["difficulty", "levels", level]), "cannot remove the active or the only level")
        self._run(f"remove difficulty {level}",
                  [_Op("set", ("difficulty", "levels", level), copy_json(difficulty["levels"][level]))])

    # ------------------------------------------------------------ whole document
    def apply_template(self, name: str) -> None:
        """Replace the whole document by template `name` (undoable)."""
        from tasks import templates

        self.replace(templates.make(name), f"template {name}")

    def replace(self, task: Task, label: str = "replace") -> None:
        """Replace the whole document (e.g. after loading a file) as one undoable step."""
        self._run(label, [_Op("set", (), self._task.data, copy_json(task.data))])

    # ------------------------------------------------------------ history
    def undo(self) -> bool:
        """Undo the last command; False if there is none."""
        if not self._undo or self._batch is not None:
            return False
        command = self._undo.pop()
        for op in reversed(command.ops):
            self._apply(op.inverse())
        self._redo.append(command)
        self._notify("undo", command)
        return True

    def redo(self) -> bool:
        if not self._redo or self._batch is not None:
            return False
        command = self._redo.pop()
        for op in command.ops:
            self._apply(op)
        self._undo.append(command)
        self._notify("redo", command)
        return True

    @contextmanager
    def batch(self, label: str):
        """Group every edit inside the block into one undo step (e.g. a drag). If the block raises,
        its edits are rolled back."""
        outer = self._batch is None
        if outer:
            self._batch = _Command(label)
        try:
            yield self
        except BaseException:
            if outer:
                command, self._batch = self._batch, None
                for op in reversed(command.ops):
                    self._apply(op.inverse())
                if command.ops:
                    self._notify("undo", command)
            raise
        if outer:
            command, self._batch = self._batch, None
            if command.ops:
                self._push(command)

    # ------------------------------------------------------------ internals
    def _run(self, label: str, ops: list[_Op], object_ids: Iterable[str] = ()) -> None:
        for op in ops:
            self._apply(op)
        command = _Command(label, ops, set(object_ids))
        if self._batch is not None:
            self._batch.ops += ops
            self._batch.object_ids |= command.object_ids
            self._notify("do", command)
        else:
            self._push(command)

    def _push(self, command: _Command) -> None:
        self._serial += 1
        command.serial = self._serial
        self._undo.append(command)
        if len(self._undo) > self.max_history:
            del self._undo[0]
        self._redo.clear()
        self._notify("do", command)

    def _notify(self, kind: str, command: _Command) -> None:
        self.counter += 1
        sections = frozenset(op.path[0] if op.path else "*" for op in command.ops)
        actions = frozenset(_action_of(op) for op in command.ops)
        change = Change(kind, command.label, frozenset(command.object_ids), sections, self.counter, actions)
        for listener in list(self._listeners):
            listener(change)

    def _apply(self, op: _Op) -> None:
        self._task.touch()  # the typed view (task.spec) is rebuilt on next use
        if not op.path:
            self._task.data = op.new
            return
        parent = self._task.data
        for key in op.path[:-1]:
            parent = parent[key]
        key = op.path[-1]
        if op.kind == "set":
            if op.new is _MISSING:
                del parent[key]
            else:
                parent[key] = op.new
        elif op.kind == "insert":
            parent[key].insert(op.index, op.new)
        else:
            del parent[key][op.index]

    def _index(self, object_id: str) -> int:
        for i, obj in enumerate(self._task.objects):
            if obj["id"] == object_id:
                return i
        raise EditError("objects", f"no object with id {object_id!r}")

    def _set_fields(self, section: tuple, fields: dict, rules: dict, path: str) -> None:
        current = self._task.data
        for key in section:
            current = current[key]
        ops = []
        for key, value in fields.items():
            if key not in rules:
                raise EditError(f"{path}.{key}", f"unknown field (allowed: {', '.join(rules)})")
            choices = rules[key]
            if choices is not None and value not in choices:
                raise EditError(f"{path}.{key}", "must be one of " + ", ".join(choices))
            if choices is None and key != "stance" and not isinstance(value, str):
                raise EditError(f"{path}.{key}", "must be a string")
            if key == "name" and not value.strip():
                raise EditError(f"{path}.{key}", "must not be empty")
            ops.append(_Op("set", section + (key,), copy_json(current.get(key, _MISSING)), value))
        self._run(f"edit {path}", ops)

    def _new_id(self, wanted: str | None, asset_id: str) -> str:
        return new_object_id(self._task, wanted, asset_id)

    _check_params = staticmethod(check_params)

    def _check_goal(self, goal: dict, index: int) -> None:
        check_goal(self._task, goal, index)
