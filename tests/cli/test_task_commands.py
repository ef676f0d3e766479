"""The task commands through the real CLI entry, and a generated corruption fuzz: every corrupted
document gives exit code 2 and one line naming the field, never a traceback."""

import copy
import json
import random
import subprocess
import sys

import mujoco
import pytest

from studio.cli import main
from tasks.document import dumps
from tasks.templates import make, names


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_templates_lists_five(capsys):
    code, out, _ = run(capsys, "templates", "--json")
    assert code == 0 and [t["name"] for t in json.loads(out)] == names()
    code, out, _ = run(capsys, "templates")
    assert code == 0 and "painting_wall" in out


def test_new_validate_compile_simulate(capsys, tmp_path):
    task_file, scene_file = tmp_path / "paint.json", tmp_path / "scene.xml"
    assert run(capsys, "new", "painting_wall", "-o", str(task_file))[0] == 0
    code, out, _ = run(capsys, "validate", str(task_file), "--json")
    assert code == 0 and json.loads(out)["valid"] is True
    assert run(capsys, "compile", str(task_file), "-o", str(scene_file))[0] == 0
    model = mujoco.MjModel.from_xml_path(str(scene_file))
    assert model.nu == 7
    code, out, _ = run(capsys, "simulate", str(task_file), "--seconds", "0.5", "--json")
    summary = json.loads(out)
    assert code == 0 and summary["steps"] == 500 and not summary["nan"] and "paint" in summary["goals"]
    code, out, _ = run(capsys, "simulate", "--template", "drawer", "--seconds", "0.2", "--mode", "idle")
    assert code == 0 and "open (drawer_open)" in out
    # refuses to overwrite without --force
    code, _, err = run(capsys, "new", "drawer", "-o", str(task_file))
    assert code == 2 and "already exists" in err
    assert run(capsys, "new", "drawer", "-o", str(task_file), "--force")[0] == 0


def test_schema_prints_the_json_schema(capsys):
    code, out, _ = run(capsys, "schema")
    schema = json.loads(out)
    assert code == 0 and schema["$schema"].endswith("2020-12/schema") and schema["additionalProperties"] is False


def test_bad_template_and_bad_seconds(capsys):
    code, _, err = run(capsys, "new", "castle", "-o", "/tmp/never.json")
    assert code == 2 and "unknown template 'castle'" in err
    code, _, err = run(capsys, "simulate", "--template", "drawer", "--seconds", "nan")
    assert code == 2 and "--seconds" in err


def test_validate_json_lists_every_error(capsys, tmp_path):
    doc = make("crate_lift").to_json()
    doc["objects"][0]["params"]["mass_kg"] = 30
    doc["metadata"]["purpose"] = "fun"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    code, out, err = run(capsys, "validate", str(path), "--json")
    report = json.loads(out)
    assert code == 2 and report["valid"] is False
    assert {(e["path"], e["rule"]) for e in report["errors"]} == {
        ("metadata.purpose", "must be one of FCE, ADL, gait"),
        ("objects[0].params.mass_kg", "must be between 0.5 and 25")}
    assert err.count("\n") == 1 and "metadata.purpose" in err


# ---------------------------------------------------------------- corruption fuzz

def _leaves(value, path=()):
    yield path, value
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _leaves(v, path + (i,))


def _set(doc, path, value):
    target = doc
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value


def _delete(doc, path):
    target = doc
    for key in path[:-1]:
        target = target[key]
    del target[path[-1]]


def _json_path(path):
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


WRONG = {dict: ["text", 3, None, []], list: [{}, "text", 7], str: [5, None, [], {}, True],
         bool: ["yes", 1.5], int: ["12", None, [], 2.5], float: ["1.0", None, {}, True]}


def _wrong_type_cases(doc, rng):
    for path, value in _leaves(doc):
        if not path:
            continue
        for bad in WRONG.get(type(value), []):
            # a number where a number is allowed, or params (number|bool|string) taking a string: skip
            if "params" in path or "overrides" in path or "levels" in path and len(path) <= 3:
                continue
            if isinstance(value, float) and isinstance(bad, int) and not isinstance(bad, bool):
                continue
            yield path, ("set", bad)


def _missing_cases(doc):
    for path, value in _leaves(doc):
        if path and isinstance(path[-1], str) and "params" not in path and "overrides" not in path \
                and path[-1] not in ("ar", "description", "refresh_hz", "stereo", "tracker_pose", "object") \
                and not (len(path) == 3 and path[:2] == ("difficulty", "levels")) \
                and not (len(path) >= 2 and path[0] == "ar" and path[-1] in ("screen", "projector", "viewer")):
            yield path, ("delete", None)


def _extra_field_cases(doc):
    for path, value in _leaves(doc):
        if isinstance(value, dict) and "params" not in path and "overrides" not in path and \
                not (path[-1:] == ("levels",)):
            yield path + ("surprise",), ("set", 1)


def _range_cases():
    """Out-of-range parameter values, from the assets' own ranges."""
    import assets

    for name in names():
        task = make(name)
        for i, obj in enumerate(task.objects):
            for spec in assets.get(obj["asset"]).params:
                if spec.maximum is not None:
                    yield name, ("objects", i, "params", spec.name), ("set", spec.maximum * 2 + 1)
                if spec.minimum is not None:
                    yield name, ("objects", i, "params", spec.name), ("set", spec.minimum - 1)


def corruptions(seed=7):
    rng = random.Random(seed)
    cases = []
    for name in names():
        doc = make(name).to_json()
        for path, action in _wrong_type_cases(doc, rng):
            cases.append((name, path, action))
        for path, action in _missing_cases(doc):
            cases.append((name, path, action))
        for path, action in _extra_field_cases(doc):
            cases.append((name, path, action))
    cases += list(_range_cases())
    rng.shuffle(cases)
    return cases


CASES = corruptions()


def test_there_are_hundreds_of_corruptions():
    assert len(CASES) > 500


def _apply(name, path, action):
    doc = copy.deepcopy(make(name).to_json())
    kind, value = action
    if kind == "set":
        _set(doc, path, value)
    else:
        _delete(doc, path)
    return doc


def _check_one_line_naming(code, out, err, field_path):
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("rehab-studio validate: error: "), err
    assert field_path in err, (field_path, err)


@pytest.mark.parametrize("chunk", range(8))
def test_corrupted_documents_give_exit_2_and_the_field(capsys, tmp_path, chunk):
    path = tmp_path / "task.json"
    for name, field, action in CASES[chunk::8]:
        doc = _apply(name, field, action)
        path.write_text(json.dumps(doc))
        code, out, err = run(capsys, "validate", str(path))
        _check_one_line_naming(code, out, err, _json_path(field))


@pytest.mark.parametrize("cut", [1, 2, 10, 57, 200, 611, 1000, -30, -4, -2])  # -1 only drops the newline
def test_truncated_json(capsys, tmp_path, cut):
    text = dumps(make("painting_wall"))
    path = tmp_path / "task.json"
    path.write_text(text[:cut])
    code, _, err = run(capsys, "validate", str(path))
    assert code == 2 and err.count("\n") == 1 and "not valid JSON" in err


@pytest.mark.parametrize("seed", range(40))
def test_garbage_bytes(capsys, tmp_path, seed):
    rng = random.Random(seed)
    blob = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))
    path = tmp_path / "task.json"
    path.write_bytes(blob)
    code, _, err = run(capsys, "validate", str(path))
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("command", ["validate", "compile", "simulate"])
def test_missing_file_and_folder(capsys, tmp_path, command):
    extra = ["-o", str(tmp_path / "x.xml")] if command == "compile" else []
    code, _, err = run(capsys, command, str(tmp_path / "absent.json"), *extra)
    assert code == 2 and "absent.json" in err and err.count("\n") == 1
    code, _, err = run(capsys, command, str(tmp_path), *extra)
    assert code == 2 and err.count("\n") == 1


def test_compile_and_simulate_reject_a_corrupt_file_the_same_way(capsys, tmp_path):
    doc = make("drawer").to_json()
    doc["objects"][0]["params"]["travel_m"] = 5
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    for argv in (["compile", str(path), "-o", str(tmp_path / "s.xml")], ["simulate", str(path)]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and "objects[0].params.travel_m: must be between 0.05 and 0.9" in err


@pytest.mark.parametrize("corrupt", [
    lambda d: d["objects"][0]["params"].update(mass_kg=100),
    lambda d: d.pop("robot"),
    lambda d: d.update(extra=True),
])
def test_subprocess_exit_codes(tmp_path, corrupt):
    doc = make("crate_lift").to_json()
    corrupt(doc)
    path = tmp_path / "t.json"
    path.write_text(json.dumps(doc))
    proc = subprocess.run([sys.executable, "-m", "studio", "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert any(word in proc.stderr for word in ("objects[0].params.mass_kg", "robot: is required", "extra: unknown"))


def test_subprocess_garbage_and_ok(tmp_path):
    path = tmp_path / "t.json"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    proc = subprocess.run([sys.executable, "-m", "studio", "validate", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    proc = subprocess.run([sys.executable, "-m", "studio", "new", "bar_lift", "-o", str(path), "--force"],
                          capture_output=True, text=True)
    assert proc.returncode == 0


# ---------------------------------------------------------------- review: reports and a newcomer's bad inputs

def test_compile_and_simulate_report_the_robot_start(capsys, tmp_path):
    task_file = tmp_path / "drawer.json"
    assert run(capsys, "new", "drawer", "-o", str(task_file))[0] == 0
    code, out, _ = run(capsys, "compile", str(task_file), "-o", str(tmp_path / "s.xml"), "--json")
    home = json.loads(out)["home"]
    assert code == 0 and home["source"] == "derived" and home["clear"] and home["reason"] == ""
    assert "beyond_goal" in home["target"] and len(home["q_rad"]) == 7
    code, out, _ = run(capsys, "compile", str(task_file), "-o", str(tmp_path / "s.xml"))
    assert code == 0 and "robot start: derived from the goals" in out
    code, out, _ = run(capsys, "simulate", str(task_file), "--seconds", "0.2", "--mode", "idle", "--json")
    summary = json.loads(out)
    assert summary["home"] == home  # the same start the compiled scene has
    # machine-friendly: plain numbers and booleans, one summary string per goal
    goal = summary["goals"]["open"]
    assert isinstance(goal["progress"], float) and isinstance(goal["done"], bool) and isinstance(goal["summary"], str)
    assert isinstance(summary["speed"], float) and summary["nan"] is False


def test_a_fallback_start_is_reported_with_its_reason(capsys, tmp_path):
    doc = make("painting_wall").to_json()
    doc["objects"][1]["pose"]["pos"] = [2.0, 0.0, 0.5]
    path = tmp_path / "far.json"
    path.write_text(json.dumps(doc))
    code, out, _ = run(capsys, "simulate", str(path), "--seconds", "0.1", "--mode", "idle", "--json")
    home = json.loads(out)["home"]
    assert code == 0 and home["source"] == "default" and home["fallback"] and "out of reach" in home["reason"]
    code, out, _ = run(capsys, "compile", str(path), "-o", str(tmp_path / "s.xml"))
    assert code == 0 and "safe default pose" in out and "out of reach" in out


def test_simulate_text_reads_as_words_and_percent(capsys):
    code, out, _ = run(capsys, "simulate", "--template", "drawer", "--seconds", "0.5", "--mode", "idle")
    lines = out.splitlines()
    assert code == 0 and lines[0].startswith("Drawer opening: idle robot, 0.5 s simulated (500 steps)")  # 1 kHz session ticks
    assert lines[1].startswith("robot start: derived from the goals")
    goal = next(line for line in lines if "open (drawer_open)" in line)
    opened = json.loads(run(capsys, "simulate", "--template", "drawer", "--seconds", "0.5", "--mode", "idle",
                            "--json")[1])["goals"]["open"]
    # the words carry the same figures as the JSON: % of the goal and the opening in cm
    assert f"{100 * opened['progress']:.0f}% of the goal" in goal
    assert f"drawer opened up to {100 * opened['max_opening_m']:.1f} cm of the 28 cm goal" in goal
    assert goal.endswith("not reached yet") and "state: finite (no NaN)" in out


@pytest.mark.parametrize("content, words", [
    (b"", "the document is empty"),
    (b"   \n", "the document is empty"),
    (b'{"schema": NaN}', "NaN is not a JSON number"),
    (b'{"schema": Infinity}', "Infinity is not a JSON number"),
    (b'{"schema": 1' + b"0" * 5000 + b"}", "a whole number with 5001 digits"),
    (b"\xff\xfe\x00garbage", "not a UTF-8 text file"),
])
def test_unusable_task_files_give_one_line_naming_the_file(capsys, tmp_path, content, words):
    path = tmp_path / "bad.json"
    path.write_bytes(content)
    for argv in (["validate", str(path)], ["compile", str(path), "-o", str(tmp_path / "s.xml")],
                 ["simulate", str(path), "--seconds", "0.1"]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and err.count("\n") == 1 and words in err and "bad.json" in err, (argv, err)


def test_nan_and_huge_values_inside_a_document_name_their_field(capsys, tmp_path):
    text = dumps(make("drawer"))
    for value, rule in (("NaN", "NaN is not a JSON number"), ("1e999", "must be a finite number"),
                        ("1e300", "must be between 0 and 20")):
        path = tmp_path / "t.json"
        path.write_text(text.replace('"load_mass_kg": 1.0', f'"load_mass_kg": {value}', 1))
        code, _, err = run(capsys, "validate", str(path))
        assert code == 2 and err.count("\n") == 1 and rule in err, err
        if value != "NaN":
            assert "objects[0].params.load_mass_kg" in err


def test_missing_file_message_is_plain(capsys, tmp_path):
    code, _, err = run(capsys, "validate", str(tmp_path / "absent.json"))
    assert code == 2 and err.strip().endswith("absent.json: no such file") and "Errno" not in err


@pytest.mark.parametrize("argv_of", [
    lambda d: ["new", "drawer", "-o", str(d)],  # a folder
    lambda d: ["new", "drawer", "-o", str(d / "no_such_folder" / "t.json")],
    lambda d: ["compile", "TASK", "-o", str(d)],
    lambda d: ["compile", "TASK", "-o", str(d / "no_such_folder" / "s.xml")],
])
def test_unwritable_outputs_give_exit_2_naming_the_path(capsys, tmp_path, argv_of):
    task = tmp_path / "task.json"
    assert run(capsys, "new", "drawer", "-o", str(task))[0] == 0
    argv = [str(task) if a == "TASK" else a for a in argv_of(tmp_path)]
    code, _, err = run(capsys, *argv)
    assert code == 2 and err.count("\n") == 1 and f"-o {argv[-1]}" in err and "Traceback" not in err
    assert not list(tmp_path.glob(".*.tmp"))  # no half-written file left behind


def test_bad_template_names_and_seconds_for_simulate(capsys):
    code, _, err = run(capsys, "simulate", "--template", "castle")
    assert code == 2 and "unknown template 'castle'" in err and "painting_wall" in err
    for seconds in ("1e9", "0", "-2", "inf"):
        code, _, err = run(capsys, "simulate", "--template", "drawer", "--seconds", seconds)
        assert code == 2 and err.count("\n") == 1 and "--seconds" in err
