"""The typed task model: it round-trips every document byte for byte, agrees with the JSON Schema
field by field, is parsed once per document version, and resolves each object's asset once."""

import collections.abc
import dataclasses
import types
import typing

import pytest

import assets
import tasks
from tasks import goals as goal_registry
from tasks.compile import compile_task
from tasks.document import Task, dumps, loads
from tasks.editing import TaskEditor
from tasks.model import GoalList, Section, TaskSpec
from tasks.schema import current_schema
from tasks.templates import make, names


def every_optional_field() -> dict:
    """A document with every optional section and field present (ar in full, a stated home, a level
    without a description, a gait goal without an object, ints where the schema allows them)."""
    doc = make("treadmill_gait").to_json()
    doc["robot"]["home"] = {"tool_pose": {"pos": [0.5, 0, 1], "quat": [1, 0, 0, 0]}}
    doc["goals"].append({"id": "walk", "type": "gait_steps", "steps": 3, "min_toe_clearance_m": 0})
    doc["difficulty"]["levels"]["bare"] = {"overrides": {}}
    doc["ar"] = make("painting_wall").to_json()["ar"]
    return doc


def documents():
    for name in names():
        task = make(name)
        for level in task.spec.difficulty.levels:
            doc = task.to_json()
            doc["difficulty"]["active"] = level
            yield f"{name}@{level}", doc
    yield "every optional field", every_optional_field()
    joints = make("bar_lift").to_json()
    joints["robot"]["home"] = {"joints_rad": [0, 0.1, 0, 0.2, 0, 0, 0]}
    yield "home joints", joints
    yield "new task", tasks.new_task_data()
    editor = TaskEditor(make("crate_lift"))
    editor.add_object("shelf", pose=([0.3, 0.7, 0.0], [1, 0, 0, 0]))
    editor.set_param("crate", "mass_kg", 7)
    yield "edited", editor.task.to_json()


@pytest.mark.parametrize("label, doc", list(documents()), ids=[label for label, _ in documents()])
def test_to_json_round_trips_byte_for_byte(label, doc):
    text = dumps(doc)
    spec = loads(text).spec
    assert dumps(spec.to_json()) == text
    assert TaskSpec.from_json(spec.to_json()) == spec


def test_round_trip_keeps_json_types():
    doc = every_optional_field()
    spec = Task.from_json(doc).spec
    out = spec.to_json()
    assert type(out["goals"][-1]["steps"]) is int and type(out["goals"][-1]["min_toe_clearance_m"]) is int
    assert out["robot"]["home"]["tool_pose"]["pos"] == [0.5, 0, 1] and "description" not in out["difficulty"]["levels"]["bare"]


def test_sections_are_typed_and_frozen():
    spec = make("painting_wall").spec
    goal = spec.goals[0]
    assert type(goal).__name__ == "PaintCoverage" and goal.min_fraction == 0.9 and goal.face == "paint_face"
    assert spec.robot.base.pos == (0.0, 0.0, 0.6) and spec.object("wall").params["width_m"] == 0.56
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.robot.base = None
    with pytest.raises(TypeError):
        spec.object("wall").params["width_m"] = 1.0  # a read-only mapping


# ---------------------------------------------------------------- the types and the schema agree

def _schema_kind(sub: dict) -> str:
    if "const" in sub:
        return "const"
    if "enum" in sub:
        return "enum"
    return sub.get("type") if isinstance(sub.get("type"), str) else "scalar"


def _unwrap(hint):
    """(inner hint, optional?) of `X | None`."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in typing.get_args(hint):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        return args[0], True
    return hint, False


def _check_agree(cls, schema: dict, path: str, seen: list):
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    props = schema["properties"]
    assert set(fields) == set(props), (path, set(fields) ^ set(props))
    required = set(schema.get("required", ()))
    for name, sub in props.items():
        hint, optional = _unwrap(hints[name])
        where = f"{path}.{name}"
        seen.append(where)
        has_default = fields[name].default is not dataclasses.MISSING
        assert optional == (name not in required) == has_default, where
        _check_value(hint, sub, where, seen)


def _check_value(hint, sub: dict, where: str, seen: list):
    kind = _schema_kind(sub)
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and issubclass(hint, Section):
        assert kind == "object", where
        _check_agree(hint, sub, where, seen)
    elif hint is GoalList:
        assert kind == "array", where
        for goal_kind in goal_registry.all_types():
            _check_agree(goal_kind.spec, current_schema_goal(goal_kind.name), f"{where}[{goal_kind.name}]", seen)
    elif origin is tuple:
        args = typing.get_args(hint)
        assert kind == "array", where
        if len(args) == 2 and args[1] is Ellipsis:
            assert "minItems" not in sub or sub.get("minItems") != sub.get("maxItems"), where
            _check_value(args[0], sub["items"], where + "[]", seen)
        else:  # a fixed-length vector: exactly n items, each of the item kind
            assert sub["minItems"] == sub["maxItems"] == len(args), where
            for arg in set(args):
                _check_value(arg, sub["items"], where + "[]", seen)
    elif origin in (collections.abc.Mapping,):
        assert kind in ("object",) and "properties" not in sub, where
        _check_value(typing.get_args(hint)[1], sub["additionalProperties"], where + "{}", seen)
    elif origin is typing.Literal:
        values = list(typing.get_args(hint))
        assert (sub.get("enum") or [sub.get("const")]) == values, where
    elif hint is bool:
        assert kind == "boolean", where
    elif hint is int:
        assert kind == "integer", where
    elif hint is float:
        assert kind == "number", where
    elif hint is str:  # a goal's `type` is its own name
        assert kind == "string" or (kind == "const" and isinstance(sub["const"], str)), where
    else:  # a union of JSON scalars (parameter values)
        allowed = {float: "number", bool: "boolean", str: "string"}
        assert sorted(allowed[a] for a in typing.get_args(hint)) == sorted(sub["type"]), where


def current_schema_goal(kind: str) -> dict:
    return next(v["then"] for v in current_schema()["properties"]["goals"]["items"]["allOf"]
                if v["if"]["properties"]["type"]["const"] == kind)


def test_every_field_is_in_the_types_and_in_the_schema_alike():
    seen = []
    _check_agree(TaskSpec, current_schema(), "", seen)
    assert len(seen) > 60 and ".goals[paint_coverage].min_force_n" in seen


def _numeric_bounds(schema, path=()):
    """(path of keys, bound name, bound value) of every number with a bound in a schema (list items
    as index 0)."""
    if schema.get("type") in ("number", "integer"):
        for bound in ("minimum", "maximum", "exclusiveMinimum"):
            if bound in schema:
                yield path, bound, schema[bound]
    for name, sub in schema.get("properties", {}).items():
        if isinstance(sub, dict):
            yield from _numeric_bounds(sub, path + (name,))
    if isinstance(schema.get("items"), dict):
        yield from _numeric_bounds(schema["items"], path + (0,))


def _bound_cases():
    """(document, path, bound, value) for every bounded number of the schema that a document with
    every optional field (or a template with that goal type first) holds."""
    base = every_optional_field()
    for path, bound, value in _numeric_bounds(current_schema()):
        if path[0] != "goals":
            yield base, path, bound, value
    for kind in goal_registry.names():
        doc = next(make(n).to_json() for n in names() if make(n).spec.goals[0].type == kind)
        for path, bound, value in _numeric_bounds(current_schema_goal(kind)):
            yield doc, ("goals", 0) + path, bound, value


def _get(value, path):
    for key in path:
        value = value[key] if isinstance(key, int) or isinstance(value, (dict, collections.abc.Mapping)) \
            else getattr(value, key)
    return value


def _holds(doc, path) -> bool:
    try:
        _get(doc, path)
        return True
    except (KeyError, IndexError):
        return False


def _set(doc, path, value):
    _get(doc, path[:-1])[path[-1]] = value


def test_the_typed_model_accepts_exactly_the_schemas_bounds():
    """Every bounded number: at its bound the document types and round-trips that very value; just
    beyond it no spec is made and the refusal names the field."""
    from tasks.validation import json_path

    checked = []
    for doc, path, bound, value in _bound_cases():
        if not _holds(doc, path):
            continue
        doc = tasks.copy_json(doc)
        at = value + 1e-9 if bound == "exclusiveMinimum" else value
        beyond = value if bound == "exclusiveMinimum" else value - 1e-6 if bound == "minimum" else value + 1e-6
        _set(doc, path, at)
        if tasks.validation_errors(doc):  # a rule beyond the schema refuses the bound too (a drawer's travel)
            continue
        assert _get(Task.from_json(doc).spec, path) == at, path
        _set(doc, path, beyond)
        with pytest.raises(tasks.TaskValidationError) as refused:
            Task.from_json(doc).spec
        assert json_path(path) in [p for p, _ in refused.value.errors], path
        checked.append(json_path(path))
    assert len(checked) >= 25 and "goals[0].min_fraction" in checked and "ar.viewer.ipd_m" in checked


# ---------------------------------------------------------------- parsed and resolved once per version

def test_spec_is_built_once_and_follows_every_change():
    task = make("drawer")
    spec = task.spec
    assert task.spec is spec and task.resolved is task.resolved
    editor = TaskEditor(task)
    editor.set_param("drawer", "patient_spring_rest_m", 0.15)
    assert task.spec is not spec and task.spec.object("drawer").params["patient_spring_rest_m"] == 0.15
    assert task.resolved.objects["drawer"].params["patient_spring_rest_m"] == 0.15
    editor.undo()
    assert task.resolved.objects["drawer"].params["patient_spring_rest_m"] == 0.2
    assert task.resolved.objects["drawer"].params["load_mass_kg"] == 0.0  # the active level's ("light")
    task.data["difficulty"]["active"] = "heavy"  # changed in place, not through the editor
    assert task.resolved.objects["drawer"].params["load_mass_kg"] == 5.0
    assert task.copy().spec is task.spec  # a copy of the same document shares its views


def test_an_invalid_document_has_no_spec():
    task = make("drawer")
    task.data["objects"][0]["params"]["travel_m"] = -1
    with pytest.raises(tasks.TaskValidationError, match="objects\\[0\\].params.travel_m"):
        task.spec


def test_compile_resolves_each_object_once(monkeypatch):
    """One compile resolves each object's parameters once (besides what validation checks), and a
    second compile of the unchanged document resolves none."""
    calls = collections.Counter()
    depth = [0]

    def counted(inner):
        def resolve(self, overrides=None):
            depth[0] += 1
            try:
                return inner(self, overrides)
            finally:
                depth[0] -= 1
                if depth[0] == 0:  # the outermost call (LayoutAsset.resolve calls Asset.resolve)
                    calls[self.id] += 1
        return resolve

    for cls in {assets.Asset, *(c for a in assets.all_assets() for c in type(a).__mro__)}:
        if "resolve" in vars(cls):
            monkeypatch.setattr(cls, "resolve", counted(vars(cls)["resolve"]))
    task = make("crate_lift")
    calls.clear()
    tasks.validation_errors(task.data)
    by_validation = collections.Counter(calls)
    calls.clear()
    compile_task(task)
    outside = calls - by_validation
    expected = collections.Counter(o["asset"] for o in task.objects) + collections.Counter([task.spec.robot.tool.asset])
    assert {k: v for k, v in outside.items() if k in expected} == dict(expected)
    calls.clear()
    compile_task(task)
    assert {k: v for k, v in calls.items() if k in expected} == {}
