"""The Task tab's goals: one form per goal, its inputs generated from the goal type's declaration
in the registry (`tasks.goals`: its JSON schema for numbers with their ranges, its form hints for
labels and widgets: object references as a list of the scene's objects, paintable faces of the
chosen object), and a picker that adds a goal of any registered type, listed by its title and
starting on one that fits the selected object. Angles are shown in degrees (the document keeps
radians); numbers are typed as text and refused in words when they are not numbers. A refused goal
keeps the document as it was and shows the rule under its form, the field's label first.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from typing import Any

import assets
import tasks
from tasks import goals as goal_registry
from tasks.editing import EditError

from studio.editor.fields import FieldError, NumberField, refusal, rule_text
from studio.editor.labels import friendly_label

NO_OBJECT = "(none)"


def goal_fields(kind: str) -> list[tuple[str, dict, bool]]:
    """(name, schema, required) of every field of a goal of type `kind` a therapist sets."""
    schema = goal_registry.goal_type(kind).schema()
    required = set(schema.get("required", ()))
    return [(name, sub, name in required) for name, sub in schema["properties"].items() if name not in ("id", "type")]


def field_rule(sub: dict) -> str:
    """The schema's rule for a value, in words (what the validator will enforce)."""
    parts = [sub["description"]] if sub.get("description") else []
    lo = sub.get("minimum")
    lo_open = sub.get("exclusiveMinimum")
    hi = sub.get("maximum")
    if lo_open is not None:
        parts.append(f"more than {lo_open:g}")
    elif lo is not None:
        parts.append(f"at least {lo:g}")
    if hi is not None:
        parts.append(f"at most {hi:g}")
    if sub.get("type") == "integer":
        parts.append("a whole number")
    return "; ".join(parts)


@lru_cache(maxsize=1024)
def _affordances(asset_id: str, params_json: str) -> tuple:
    item = assets.get(asset_id)
    try:
        return tuple(item.affordances(item.resolve(json.loads(params_json))))
    except ValueError:
        return ()


def affordances_of(task: tasks.Task, object_id: str) -> tuple:
    """The object's affordances at its current parameters (() when it has none or they do not
    resolve). One object is resolved, not the whole document: a form is built on every add."""
    if object_id not in task.object_ids():
        return ()
    asset_id = task.object(object_id)["asset"]
    return _affordances(asset_id, json.dumps(task.object_params(object_id), sort_keys=True))


def paintable_faces(task: tasks.Task, object_id: str) -> list[str]:
    """The paintable faces of an object at its current parameters."""
    return [a.name for a in affordances_of(task, object_id) if a.kind == "paintable"]


@lru_cache(maxsize=1)
def _template_kinds() -> dict[str, str]:
    """Library item -> the goal type the built-in templates set on it (the bar: bar_hold)."""
    kinds: dict[str, str] = {}
    for name in tasks.templates.names():
        task = tasks.templates.make(name)
        for goal in task.goals:
            if goal.get("object") in task.object_ids():
                kinds.setdefault(task.object(goal["object"])["asset"], goal["type"])
    return kinds


def fitting_kind(task: tasks.Task, object_id: str | None) -> str:
    """A goal type that fits the object (else the task's first object that one fits): the one the
    templates set on its library item, else the first whose needed affordance it has (a joint for
    drawer_open), else the first type."""
    kinds = goal_types()
    candidates = [object_id] if object_id is not None else task.object_ids()
    for oid in candidates:
        usual = _template_kinds().get(task.object(oid)["asset"]) if oid in task.object_ids() else None
        if usual in kinds:
            return usual
        have = {a.kind for a in affordances_of(task, oid)}
        for kind in kinds:
            needed = goal_registry.goal_type(kind).needs.affordance
            if needed is not None and needed in have:
                return kind
    return kinds[0]


def _is_angle(name: str) -> bool:
    return name.endswith("_rad")


def _in_degrees(sub: dict) -> dict:
    """A schema fragment with its bounds in degrees (for the rule shown beside an angle)."""
    return {k: (round(math.degrees(v), 2) if k in ("minimum", "maximum", "exclusiveMinimum") else v)
            for k, v in sub.items()}


class KindChoice:
    """The goal-type picker: the page lists titles ("Open a drawer"); `value` and `options` are the
    types' names."""

    def __init__(self, gui, kinds: tuple[str, ...], initial: str):
        self._titles = {kind: goal_registry.goal_type(kind).title for kind in kinds}
        self.handle = gui.add_dropdown("Goal type", tuple(self._titles.values()), initial_value=self._titles[initial],
                                       hint="what the patient is asked to do, about the selected object")

    @property
    def options(self) -> tuple[str, ...]:
        return tuple(self._titles)

    @property
    def value(self) -> str:
        return next(kind for kind, title in self._titles.items() if title == self.handle.value)

    @value.setter
    def value(self, kind: str) -> None:
        if self.handle.value != self._titles[kind]:
            self.handle.value = self._titles[kind]


def goal_types() -> tuple[str, ...]:
    """The goal types the picker offers: every registered one."""
    return goal_registry.names()


def new_goal(task: tasks.Task, kind: str, object_id: str | None) -> dict:
    """A goal of type `kind` about `object_id`, from the type's starting values fitted to the task
    (`GoalType.new_goal`); the id is unique in the task."""
    if kind not in goal_registry.names():
        raise EditError("goals", "goal type must be one of " + ", ".join(goal_registry.names()))
    goal_kind = goal_registry.goal_type(kind)
    if object_id is None and "object" in goal_kind.required:
        raise EditError("goals", f"select the object the {kind} goal is about first")
    goal = {"id": goal_kind.id_stem, "type": kind, **goal_kind.defaults}
    if object_id is not None and "object" in goal_kind.properties:
        goal["object"] = object_id
    try:
        goal = goal_kind.new_goal(goal, task, object_id)
    except ValueError as exc:
        raise EditError("goals", str(exc)) from None
    taken = {g["id"] for g in task.goals}
    stem = f"{goal['id']}_{object_id}"[:60] if object_id else goal["id"]
    goal["id"] = next(c for c in [stem, *(f"{stem}_{i}" for i in range(2, 1000))] if c not in taken)
    return goal


class GoalPanel:
    """Built inside the current GUI container; `refresh()` follows the document."""

    def __init__(self, gui, session, guarded):
        self.gui, self.session, self._guarded = gui, session, guarded
        self.folder = gui.add_folder("Goals")
        with gui.add_folder("Add a goal"):
            self.kind = KindChoice(gui, goal_types(), fitting_kind(session.task, session.selection))
            add = gui.add_button("Add goal for selected object")
        add.on_click(lambda e: self._guarded(e.client, lambda: self.add(self.kind.value)))
        self.forms: dict[str, dict[str, Any]] = {}  # goal id -> {"inputs": {...}, "error": handle}
        self._handles: list = []
        self._key = None

    def suggest(self) -> None:
        """Start the picker on a goal type that fits the selection (a new selection, or task)."""
        self.kind.value = fitting_kind(self.session.task, self.session.selection)

    def add(self, kind: str) -> None:
        with self.session.lock:
            self.session.editor.set_goal(new_goal(self.session.task, kind, self.session.selection))

    def refresh(self) -> None:
        """Rebuild the forms when the goals or the set of objects changed (not on a mere move, so a
        form someone is typing into stays)."""
        task = self.session.task
        key = (repr(task.goals), tuple(task.object_ids()))
        if key == self._key:
            return
        self._key = key
        for handle in self._handles:
            handle.remove()
        self._handles, self.forms = [], {}
        with self.folder:
            if not task.goals:
                self._handles.append(self.gui.add_markdown("No goals yet: pick a type below and add one."))
            for goal in task.goals:
                self._handles.append(self._form(goal))

    def _form(self, goal: dict):
        task = self.session.task
        inputs: dict[str, Any] = {}
        title = goal_registry.goal_type(goal["type"]).title
        with self.gui.add_folder(f"{goal['id']} ({title})") as form:
            for name, sub, required in goal_fields(goal["type"]):
                inputs[name] = self._input(task, goal, name, sub, required)
            apply = self.gui.add_button("Apply goal")
            remove = self.gui.add_button("Remove goal", color="red")
            error = self.gui.add_markdown("", visible=False)
        self.forms[goal["id"]] = {"inputs": inputs, "error": error}
        apply.on_click(lambda e: self.apply(goal["id"], e.client))
        remove.on_click(lambda e: self._guarded(e.client, lambda: self.session.editor.remove_goal(goal["id"])))
        return form

    def _input(self, task, goal: dict, name: str, sub: dict, required: bool):
        value = goal.get(name)
        hint = field_rule(sub) or None
        field = goal_registry.goal_type(goal["type"]).form.get(name)
        widget = field.widget if field else ("object" if name == "object" else "face" if name == "face" else None)
        label = field.label if field else friendly_label(name)
        if widget == "object":
            options = list(task.object_ids())
            if not required:
                options.insert(0, NO_OBJECT)
            if value is not None and value not in options:
                options.append(value)
            current = value if value is not None else options[0] if options else NO_OBJECT
            return self.gui.add_dropdown(label, tuple(options) or (NO_OBJECT,), initial_value=current, hint=hint)
        if widget == "face":
            faces = paintable_faces(task, goal.get("object", ""))
            options = tuple(dict.fromkeys([*(faces or []), *([value] if value else [])])) or ("",)
            return self.gui.add_dropdown(label, options, initial_value=value or options[0],
                                         hint="a paintable face of the object")
        if sub.get("type") in ("number", "integer"):
            # text, not a number widget: the browser would clamp or blank silently; the schema's rule refuses
            value = value if value is not None else 0
            if _is_angle(name):
                label, value = label.replace("[rad]", "[deg]"), round(math.degrees(value), 4)
                hint = f"{field_rule(_in_degrees(sub))} deg (the file keeps radians: {field_rule(sub)})"
            return NumberField(self.gui, label, value, integer=sub["type"] == "integer", hint=hint)
        return self.gui.add_text(label, "" if value is None else str(value), hint=hint)

    def values(self, goal_id: str) -> dict:
        """The goal as its form shows it now (the document's goal with the inputs' values)."""
        stored = next(g for g in self.session.task.goals if g["id"] == goal_id)
        goal = dict(stored)
        for name, handle in self.forms[goal_id]["inputs"].items():
            value = handle.value
            if name == "object" and value == NO_OBJECT:
                goal.pop("object", None)
                continue
            if _is_angle(name) and isinstance(value, (int, float)):
                shown = round(math.degrees(stored[name]), 4) if isinstance(stored.get(name), (int, float)) else None
                value = stored[name] if value == shown else math.radians(value)  # unchanged: exactly as stored
            elif goal_registry.goal_type(goal["type"]).properties[name].get("type") == "integer":
                value = int(value) if float(value).is_integer() else float(value)
            goal[name] = value
        return goal

    def apply(self, goal_id: str, client=None):
        """Store the form's goal; a refusal (the rule from `tasks`) is shown under the form."""
        with self.session.lock:
            if goal_id not in self.forms:
                return None
            error = self.forms[goal_id]["error"]
            result = self._guarded(client, lambda: self.session.editor.set_goal(self.values(goal_id)))
            if goal_id in self.forms and self.forms[goal_id]["error"] is error:
                if isinstance(result, FieldError):
                    error.content = f"**Refused:** {refusal(result, self.session.task)}"
                    error.visible = True
                elif isinstance(result, Exception):
                    error.content = (f"**Refused:** {refusal(result, self.session.task)} "
                                     f"(in the file: `{rule_text(result)}`)")
                    error.visible = True
                else:
                    error.visible = False
            return result
