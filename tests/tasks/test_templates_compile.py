"""Templates validate and compile deterministically; reachability and collisions. (Their runs on the
session runtime: tests/session/test_simulate.py.)"""

import subprocess
import sys

import mujoco
import pytest

import tasks
from tasks.collisions import collisions
from tasks.compile import compile_task, reachability
from tasks.templates import make, names

NAMES = names()


def test_five_templates():
    assert NAMES == ["bar_lift", "crate_lift", "drawer", "painting_wall", "treadmill_gait"]
    with pytest.raises(ValueError, match="unknown template 'nope'"):
        make("nope")


@pytest.mark.parametrize("name", NAMES)
def test_template_validates_and_compiles(name):
    task = make(name)
    assert tasks.validation_errors(task.data) == []
    scene = compile_task(task)
    assert scene.xml == compile_task(make(name)).xml
    model = scene.model
    for sensor in ("robot/ft_force", "robot/ft_torque"):
        assert model.sensor(sensor).id >= 0
    assert model.site("robot/ft_site").id >= 0
    for obj in task.objects:
        assert model.body(scene.bodies[obj["id"]]).id > 0
    # the MJCF text is a complete model by itself
    reloaded = mujoco.MjModel.from_xml_string(scene.xml)
    assert (reloaded.nbody, reloaded.ngeom, reloaded.nu) == (model.nbody, model.ngeom, model.nu)


def test_mjcf_is_identical_across_processes(tmp_path):
    code = ("import sys, tasks; from tasks.compile import compile_task; "
            "sys.stdout.write(compile_task(tasks.templates.make(sys.argv[1])).xml)")
    for name in ("painting_wall", "crate_lift"):
        out = subprocess.run([sys.executable, "-c", code, name], capture_output=True, text=True, check=True).stdout
        assert out == compile_task(make(name)).xml


def test_difficulty_level_reaches_the_compiled_model():
    task = make("crate_lift")
    light = compile_task(task)
    task.data["difficulty"]["active"] = "stage_6"
    heavy = compile_task(task)
    mass = lambda scene: scene.model.body_subtreemass[scene.model.body("crate").id]  # noqa: E731
    assert mass(light) == pytest.approx(2.5) and mass(heavy) == pytest.approx(20.0)


@pytest.mark.parametrize("name", NAMES)
def test_template_targets_are_reachable_and_nothing_overlaps(name):
    task = make(name)
    results = reachability(task)
    assert results and all(r.reachable for r in results), [(r.name, r.reason) for r in results]
    assert collisions(task) == []


def test_reachability_reports_an_out_of_reach_target():
    task = make("painting_wall")
    task.data["objects"][1]["pose"]["pos"] = [2.0, 0.0, 0.5]
    results = reachability(task)
    far = [r for r in results if not r.reachable]
    assert len(far) == 5 and all("out of reach" in r.reason for r in far)
    assert all(r.name.startswith("wall/paintable/paint_face/") for r in far)


def test_overlapping_objects_are_reported():
    task = make("crate_lift")
    task.data["objects"].append({"id": "crate_2", "asset": "crate", "pose": {"pos": [0.4, -0.25, 0.0],
                                 "quat": [0.7071068, 0, 0, 0.7071068]}, "params": {}})
    found = collisions(task)
    assert [(c.a, c.b) for c in found] == [("crate", "crate_2")] and found[0].depth_m > 0.002
