"""Task documents: schema, validation messages, load/save, migrations."""

import json
import math

import jsonschema
import pytest

import tasks
from tasks.document import MIGRATIONS, dumps
from tasks.schema import TASK_SCHEMA
from tasks.templates import make, names


def _walk(schema, path="$"):
    if isinstance(schema, dict):
        yield path, schema
        for k, v in schema.items():
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(schema, list):
        for i, v in enumerate(schema):
            yield from _walk(v, f"{path}[{i}]")


def test_schema_is_a_valid_draft_2020_12_schema():
    cls = jsonschema.validators.validator_for(TASK_SCHEMA)
    assert cls is jsonschema.Draft202012Validator
    cls.check_schema(TASK_SCHEMA)


def test_every_object_schema_forbids_unknown_fields():
    objects = [(p, s) for p, s in _walk(TASK_SCHEMA) if s.get("type") == "object" and "properties" in s]
    assert len(objects) > 10
    for path, schema in objects:
        assert schema.get("additionalProperties") is False, path


def errors_of(data):
    return tasks.validation_errors(data)


def drawer_doc():
    return make("drawer").to_json()


def test_out_of_range_parameter_names_path_and_range():
    doc = make("crate_lift").to_json()
    doc["objects"][0]["params"]["mass_kg"] = 40
    assert errors_of(doc) == [("objects[0].params.mass_kg", "must be between 0.5 and 25")]
    with pytest.raises(tasks.TaskValidationError) as info:
        tasks.validate(doc)
    assert str(info.value) == "objects[0].params.mass_kg: must be between 0.5 and 25"
    assert isinstance(info.value, ValueError)


def test_all_errors_are_collected_with_json_paths():
    doc = drawer_doc()
    doc["metadata"].pop("name")
    doc["objects"][0]["pose"]["pos"][1] = "x"
    doc["objects"][0]["colour"] = "red"
    doc["goals"][0]["min_distance_m"] = -1
    doc["robot"]["admittance"]["mass_kg"] = [1, 2]
    paths = dict(errors_of(doc))
    assert paths == {
        "metadata.name": "is required",
        "objects[0].pose.pos[1]": "must be a number",
        "objects[0].colour": "unknown field (allowed: id, asset, pose, params)",
        "goals[0].min_distance_m": "must be > 0",
        "robot.admittance.mass_kg": "must have exactly 3 items",
    }


@pytest.mark.parametrize("mutate, expected", [
    (lambda d: d["objects"].append(dict(d["objects"][0])), ("objects[1].id", "duplicate id 'drawer'")),
    (lambda d: d["objects"][0].update(asset="piano"), ("objects[0].asset", "unknown asset 'piano'")),
    (lambda d: d["objects"][0].update(asset="paint_roller"), ("objects[0].asset", "'paint_roller' is a tool")),
    (lambda d: d["robot"]["tool"].update(asset="table"), ("robot.tool.asset", "'table' is not a tool")),
    (lambda d: d["goals"][0].update(object="ghost"), ("goals[0].object", "no object with id 'ghost'")),
    (lambda d: d["objects"][0]["pose"].update(quat=[1, 1, 0, 0]), ("objects[0].pose.quat", "must have unit norm")),
    (lambda d: d["objects"][0]["params"].update(spin_rate=3), ("objects[0].params.spin_rate", "unknown parameter")),
    (lambda d: d["difficulty"].update(active="insane"), ("difficulty.active", "no level 'insane'")),
    (lambda d: d["difficulty"]["levels"]["light"]["overrides"].update(ghost={}),
     ("difficulty.levels.light.overrides.ghost", "no object with id 'ghost'")),
    (lambda d: d["difficulty"]["levels"]["heavy"]["overrides"]["drawer"].update(load_mass_kg=50),
     ("difficulty.levels.heavy.overrides.drawer.load_mass_kg", "must be between 0 and 20")),
    (lambda d: d.update(version=9), ("version", "must be 1")),
    (lambda d: d["patient"].update(affected_side="both"), ("patient.affected_side", "must be one of left, right, none")),
])
def test_semantic_and_schema_rules(mutate, expected):
    doc = drawer_doc()
    mutate(doc)
    errors = errors_of(doc)
    assert any(p == expected[0] and r.startswith(expected[1]) for p, r in errors), errors


def test_paint_goal_must_name_a_paintable_face():
    doc = make("painting_wall").to_json()
    doc["goals"][0]["face"] = "back"
    (path, rule), = errors_of(doc)
    assert path == "goals[0].face" and "paint_face" in rule


def test_crate_levels_must_exist():
    doc = make("crate_lift").to_json()
    doc["goals"][0]["to_level"] = "table/level_9"
    (path, rule), = errors_of(doc)
    assert path == "goals[0].to_level" and "top" in rule


def test_nan_is_rejected_by_the_parser_and_by_validation():
    doc = drawer_doc()
    doc["objects"][0]["pose"]["pos"][0] = math.nan
    assert ("objects[0].pose.pos[0]", "must be a finite number") in errors_of(doc)
    text = dumps(drawer_doc()).replace('"pos": [0.95', '"pos": [NaN', 1)
    with pytest.raises(ValueError, match="NaN is not a JSON number"):
        tasks.loads(text)


@pytest.mark.parametrize("blob, words", [
    (b"", "empty"), (b"\xff\xfe\x00garbage", "UTF-8"), (b"{\"schema\": ", "not valid JSON"),
    (b"[1, 2]", "must be a JSON object"), (b"\x00\x00", "NUL"), (b"{} trailing", "not valid JSON"),
])
def test_unusable_bytes_give_one_line_messages(blob, words):
    with pytest.raises(ValueError) as info:
        tasks.loads(blob)
    assert words in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("name", names())
def test_save_load_round_trip_is_byte_stable(tmp_path, name):
    task = make(name)
    path = tasks.save(task, tmp_path / "t.json")
    first = path.read_bytes()
    again = tasks.load(path)
    assert again == task
    tasks.save(again, path)
    assert path.read_bytes() == first
    assert [p.name for p in tmp_path.iterdir()] == ["t.json"]  # no temporary file left behind
    assert json.loads(first) == task.data


def test_key_order_is_canonical_whatever_the_input_order():
    data = drawer_doc()
    shuffled = dict(reversed(list(data.items())))
    assert dumps(shuffled) == dumps(data)
    assert dumps(data).splitlines()[1].strip().startswith('"schema"')


def test_save_refuses_an_invalid_task_and_leaves_the_old_file(tmp_path):
    path = tasks.save(make("drawer"), tmp_path / "t.json")
    before = path.read_bytes()
    bad = make("drawer")
    bad.data["objects"][0]["params"]["load_mass_kg"] = 99
    with pytest.raises(tasks.TaskValidationError):
        tasks.save(bad, path)
    assert path.read_bytes() == before


def test_migration_hook_upgrades_an_older_version(monkeypatch):
    """A fake version 0 that called the metadata section `info`, upgraded on load."""
    calls = []

    def migrate_v0_to_v1(doc):
        calls.append(doc["version"])
        doc["metadata"] = doc.pop("info")
        doc["version"] = 1
        return doc

    monkeypatch.setitem(MIGRATIONS, 0, migrate_v0_to_v1)
    old = drawer_doc()
    old["info"] = old.pop("metadata")
    old["version"] = 0
    task = tasks.loads(json.dumps(old))
    assert calls == [0]
    assert task == make("drawer")


def test_a_version_without_migration_or_from_the_future_is_refused():
    doc = drawer_doc()
    doc["version"] = 0
    with pytest.raises(tasks.TaskValidationError, match="version: no migration from version 0"):
        tasks.loads(json.dumps(doc))
    doc["version"] = 5
    with pytest.raises(tasks.TaskValidationError, match="version: 5 is newer"):
        tasks.loads(json.dumps(doc))


def test_diff_and_copy():
    a = make("drawer")
    b = a.copy()
    assert list(tasks.diff(a, b)) == []
    b.data["objects"][0]["pose"]["pos"][2] = 0.1
    b.data["metadata"]["notes"] = "x"
    assert sorted(tasks.diff(a, b)) == [("metadata", "notes"), ("objects", 0, "pose", "pos", 2)]
    assert a.data["objects"][0]["pose"]["pos"][2] == 0.0  # the copy was deep
