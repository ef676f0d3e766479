"""Issue 15, items 11, 12, 18-20, 22, 23: what a new user hits across the CLI."""

import argparse
import json
import os
import stat
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from studio.cli import build_parser, main
from studio.private_files import open_private
from tasks.templates import make

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"


def run(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # usage errors leave through argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _task(tmp_path, name="drawer", edit=None, file="t.json"):
    doc = make(name).to_json()
    if edit:
        edit(doc)
    path = tmp_path / file
    path.write_text(json.dumps(doc))
    return path


# ---------------------------------------------------------------- 11: validate runs the checks

def test_validate_reports_what_simulate_would_refuse(capsys, tmp_path):
    far = _task(tmp_path, edit=lambda d: d["objects"][0]["pose"]["pos"].__setitem__(0, 100.0), file="far.json")
    code, _, err = run(capsys, "validate", far)
    assert code == 2 and "objects[0]: [reach] the robot cannot reach drawer/" in err and len(err.splitlines()) == 1
    assert run(capsys, "validate", far, "--schema-only")[0] == 0

    deep = _task(tmp_path, edit=lambda d: d["goals"][0].__setitem__("min_distance_m", 5), file="deep.json")
    code, _, err = run(capsys, "validate", deep, "--json")
    assert code == 2
    assert "goals[0].min_distance_m: [goal] 5 m is more than drawer's travel of 0.3 m" in err

    def second_drawer(doc):
        twin = json.loads(json.dumps(doc["objects"][0]))
        twin["id"] = "twin"
        doc["objects"].append(twin)
    code, out, err = run(capsys, "validate", _task(tmp_path, edit=second_drawer, file="twin.json"), "--json")
    report = json.loads(out)
    assert code == 2 and report["valid"] is False
    assert any(e["check"] == "collision" and "drawer" in e["rule"] and "twin" in e["rule"] for e in report["errors"])
    assert run(capsys, "validate", _task(tmp_path))[0] == 0


# ---------------------------------------------------------------- 12: each error once

def test_each_error_is_printed_once(capsys, tmp_path):
    path = tmp_path / "t.json"
    path.write_text(json.dumps(make("drawer").to_json()).replace('"travel_m": 0.3', '"travel_m": 1e999'))
    code, out, err = run(capsys, "validate", path)
    assert code == 2 and (out + err).count("travel_m") == 1
    code, out, err = run(capsys, "validate", path, "--json")
    errors = json.loads(out)["errors"]
    assert len(errors) == len({(e["path"], e["rule"]) for e in errors}) == 1


def test_several_errors_each_once_over_stdout_and_stderr(capsys, tmp_path):
    def two(doc):
        doc["objects"][0]["params"]["mass_kg"] = 30
        doc["metadata"]["purpose"] = "fun"
    code, out, err = run(capsys, "validate", _task(tmp_path, "crate_lift", two))
    assert code == 2 and len(err.splitlines()) == 1 and "1 more error, listed above" in err
    assert (out + err).count("mass_kg") == 1 and (out + err).count("metadata.purpose") == 1


# ---------------------------------------------------------------- 18: missing files and folders

@pytest.mark.parametrize("argv", [
    ["learn", "MISSING.csv", "--inputs", "a", "--outputs", "b"],
    ["learn", "--mode", "consecutive", "--assisted", "MISSING.csv", "--unassisted", "MISSING.csv",
     "--position", "p", "--force", "f"],
    ["reproduce", "MISSING.json", "MISSING.csv"],
    ["compare", "ff", "MISSING.csv", "MISSING.csv"],
    ["compare", "arm", "--real", "MISSING.csv", "--robot", "MISSING.csv", "-o", "OUT"],
    ["compare", "gait", "--a", "MISSING.trc", "--b", "MISSING.trc", "--toe", "t", "--treadmill", "a", "-o", "OUT"],
    ["validate", "MISSING.json"], ["compile", "MISSING.json", "-o", "OUT.xml"], ["simulate", "MISSING.json"],
])
def test_a_missing_input_file_is_one_plain_line(capsys, tmp_path, argv):
    argv = [str(tmp_path / a) if a.startswith(("MISSING", "OUT")) else a for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2 and len(err.splitlines()) == 1 and "Errno" not in err
    assert "MISSING" in err and err.strip().endswith(("no such file", "no such file or folder")), err


@pytest.mark.parametrize("argv", [
    ["new", "drawer", "-o", "NOFOLDER/t.json"],
    ["compile", "TASK", "-o", "NOFOLDER/s.xml"],
    ["schema", "-o", "NOFOLDER/schema.json"],
    ["learn", *map(str, sorted((EXAMPLES / "learn").glob("demo*.csv"))), "--inputs", "patient.position",
     "--outputs", "therapist.position", "-k", "2", "-o", "NOFOLDER/model.json"],
    ["reproduce", "MODEL", str(EXAMPLES / "learn" / "demo1.csv"), "--output", "NOFOLDER/out.csv"],
    ["compare", "arm", "--real", str(EXAMPLES / "compare" / "real.csv"), "--robot",
     str(EXAMPLES / "compare" / "robot.csv"), "-o", "NOFOLDER/report"],
    ["edit", "NOFOLDER/t.json"], ["edit", "--tasks-dir", "NOFOLDER"],
])
def test_a_missing_output_folder_is_refused_everywhere(capsys, tmp_path, argv):
    """One rule: a command never creates a folder named for its output; it says so in one line."""
    task = _task(tmp_path)
    model = tmp_path / "model.json"
    if "MODEL" in argv:
        assert run(capsys, "learn", *sorted((EXAMPLES / "learn").glob("demo*.csv")), "--inputs", "patient.position",
                   "--outputs", "therapist.position", "-k", "2", "-o", model)[0] == 0
    argv = [{"TASK": str(task), "MODEL": str(model)}.get(a, a.replace("NOFOLDER", str(tmp_path / "nofolder")))
            for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2 and len(err.splitlines()) == 1
    assert f"the folder {tmp_path / 'nofolder'} does not exist" in err
    assert not (tmp_path / "nofolder").exists()


# ---------------------------------------------------------------- 19: JSON on errors

FAILING_WITH_JSON = {  # a failing call of every command that has --json
    "assets": ["assets", "--category", "toys"],
    "compare ff": ["compare", "ff", "MISSING.csv", "MISSING.csv"],
    "compare arm": ["compare", "arm", "--real", "MISSING.csv", "--robot", "MISSING.csv", "-o", "OUT"],
    "compare gait": ["compare", "gait", "--a", "x.trc", "--b", "x.trc", "--toe", "t", "--treadmill", ",", "-o", "OUT"],
    "compile": ["compile", "MISSING.json", "-o", "OUT.xml"],
    "learn": ["learn", "MISSING.csv", "--inputs", "a", "--outputs", "b"],
    "new": ["new", "castle", "-o", "OUT.json"],
    "reproduce": ["reproduce", "MISSING.json", "MISSING.csv"],
    "simulate": ["simulate", "--template", "drawer", "--seconds", "abc"],  # a usage error
    "templates": ["templates", "--no-such-option"],
    "validate": ["validate", "MISSING.json"],
}


def _commands_with_json():
    found = set()

    def walk(parser, prefix):
        for action in parser._actions:
            if "--json" in action.option_strings:
                found.add(prefix.strip())
            if isinstance(action, argparse._SubParsersAction):  # a --flag may take a dict of choices too
                for name, sub in action.choices.items():
                    walk(sub, f"{prefix} {name}")
    walk(build_parser(), "")
    return found


def test_the_table_names_commands_that_have_json():
    assert set(FAILING_WITH_JSON) <= _commands_with_json()


@pytest.mark.parametrize("command", sorted(_commands_with_json()))
def test_json_is_printed_on_errors_too(capsys, tmp_path, command):
    """Every command with --json; one not in the table fails with a usage error."""
    argv = FAILING_WITH_JSON.get(command, [*command.split(), "--no-such-option"])
    argv = [str(tmp_path / a) if a.startswith(("MISSING", "OUT")) else a for a in argv]
    code, out, err = run(capsys, *argv, "--json")
    assert code == 2 and len(err.splitlines()) == 1
    result = json.loads(out)
    assert result.get("ok") is False or result.get("valid") is False
    assert result.get("error", err.strip()) == err.strip() or result.get("errors")


# ---------------------------------------------------------------- 20: typos

@pytest.mark.parametrize("argv, suggestion", [
    (["new", "painting_wal", "-o", "OUT.json"], "did you mean painting_wall?"),
    (["simulate", "--template", "drawr"], "did you mean drawer?"),
    (["lear"], "did you mean learn?"),
    (["learn", "--mode", "simultanous"], "did you mean simultaneous?"),
    (["assets", "--category", "furnitur"], "did you mean furniture?"),
])
def test_typos_get_a_suggestion(capsys, tmp_path, argv, suggestion):
    argv = [str(tmp_path / a) if a.startswith("OUT") else a for a in argv]
    code, _, err = run(capsys, *argv)
    assert code == 2 and suggestion in err and len(err.splitlines()) == 1


def test_category_and_template_names_ignore_case(capsys, tmp_path):
    assert main(["assets", "--category", "FCE", "--json"]) == 0
    upper = capsys.readouterr().out
    assert main(["assets", "--category", "fce", "--json"]) == 0
    assert capsys.readouterr().out == upper
    assert run(capsys, "new", "Painting_Wall", "-o", tmp_path / "p.json")[0] == 0


# ---------------------------------------------------------------- 22: permissions

@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_task_files_follow_the_umask(capsys, tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        assert run(capsys, "new", "drawer", "-o", tmp_path / "t.json")[0] == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "t.json").stat().st_mode) == mode


def test_patient_data_is_private(capsys, tmp_path):
    old = os.umask(0o022)
    try:
        report = tmp_path / "report"
        assert run(capsys, "compare", "arm", "--real", EXAMPLES / "compare" / "real.csv", "--robot",
                   EXAMPLES / "compare" / "robot.csv", "--voxel", "0.05", "-o", report)[0] == 0
        model, out = tmp_path / "m.json", tmp_path / "reproduced.csv"
        demos = sorted((EXAMPLES / "learn").glob("demo*.csv"))
        assert run(capsys, "learn", *demos, "--inputs", "patient.position", "--outputs", "therapist.position",
                   "-k", "2", "-o", model)[0] == 0
        assert run(capsys, "reproduce", model, demos[0], "--output", out)[0] == 0
        existing = tmp_path / "existing.csv"
        existing.write_text("old")
        with open_private(existing, "w") as f:
            f.write("new")
    finally:
        os.umask(old)
    assert stat.S_IMODE(report.stat().st_mode) == 0o700
    files = sorted(report.iterdir()) + [out, existing]
    assert len(files) >= 7 and {stat.S_IMODE(p.stat().st_mode) for p in files} == {0o600}
    assert existing.read_text() == "new"


# ---------------------------------------------------------------- 23: set-up output

def test_the_licence_is_an_spdx_string():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert project["project"]["license"] == "MIT"
    assert any(r.replace(" ", "").startswith("setuptools>=77") for r in project["build-system"]["requires"])


@pytest.mark.slow
def test_building_the_package_prints_no_deprecation_warning(tmp_path):
    """What `scripts/setup` runs (pip's isolated build with the newest setuptools), on a copy of the
    project's metadata: no setuptools deprecation warning in its output."""
    (tmp_path / "studio").mkdir()
    (tmp_path / "studio" / "__init__.py").write_text("")
    for name in ("pyproject.toml", "README.md"):
        (tmp_path / name).write_bytes((REPO / name).read_bytes())
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-v", "-w", str(tmp_path / "wheel"),
                            str(tmp_path)], capture_output=True, text=True, timeout=600)
    if build.returncode != 0 and "No matching distribution" in build.stderr + build.stdout:
        pytest.skip("no package index reachable")
    assert build.returncode == 0, build.stderr[-2000:]
    output = build.stdout + build.stderr
    assert "Deprecat" not in output and "deprecat" not in output
