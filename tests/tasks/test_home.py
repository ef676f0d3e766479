"""The robot's start configuration: clear of every task object, at its start point, held still by
an idle run, stated by the document or derived, falling back when out of reach."""

import mujoco
import numpy as np
import pytest

import tasks
from haptics.robot import SIA5
from tasks.compile import compile_task, tool_site
from tasks.editing import EditError, TaskEditor
from tasks.schema import ARM_JOINTS
from tasks.simulate import simulate
from tasks.templates import make, names


def tool_contacts(scene, data):
    """(tool geom, other geom) names of MuJoCo contacts between the tool and anything outside the arm."""
    model = scene.model
    tool = {model.geom(g).id for g in scene.tool_geoms}
    mount = model.body("robot/mount").id
    outside = model.body_rootid[model.geom_bodyid] != mount
    return [(model.geom(a).name, model.geom(b).name) for a, b in data.contact.geom[:data.ncon]
            if (a in tool and outside[b]) or (b in tool and outside[a])]


def tool_position(scene, data):
    return data.site_xpos[scene.model.site(tool_site(scene.task)).id].copy()


@pytest.mark.parametrize("name", names())
def test_template_start_is_clear_and_at_its_start_point(name):
    scene = compile_task(make(name))
    data = scene.make_data()
    assert scene.home.source == "derived" and scene.home.clear, scene.home.reason
    assert tool_contacts(scene, data) == []
    # MuJoCo's forward kinematics of the keyframe puts the tool where pinocchio's IK aimed it
    assert np.linalg.norm(tool_position(scene, data) - scene.home.tool_frame[:3, 3]) < 0.02
    for name_, q, lo, hi in zip(SIA5.joint_names, scene.home.q, SIA5.lower, SIA5.upper):
        assert lo <= q <= hi, name_
    key = scene.model.key("home")
    arm_ctrl = [key.ctrl[scene.model.actuator(f"robot/{j}").id] for j in SIA5.joint_names]
    assert np.allclose(arm_ctrl, scene.home.q)


def test_idle_painting_paints_nothing_and_holds_still():
    scene = compile_task(make("painting_wall"))
    start = tool_position(scene, scene.make_data())
    summary = simulate(scene, 2.0, "idle")
    assert not summary.nan and summary.goals["paint"]["coverage"] == 0.0
    last = None
    for last in tasks.simulate.frames(scene, 1.0, "idle", every=500):
        pass
    assert np.linalg.norm(tool_position(scene, last.data) - start) < 0.01


def test_scripted_painting_still_paints():
    summary = simulate(compile_task(make("painting_wall")), 3.0, "scripted")
    assert not summary.nan and summary.goals["paint"]["coverage"] > 0.2


def test_unreachable_start_falls_back_and_still_compiles():
    task = make("painting_wall")
    task.data["objects"][1]["pose"]["pos"] = [2.0, 0.0, 0.5]
    scene = compile_task(task)
    assert scene.home.source == "default" and scene.home.fallback
    assert "out of reach" in scene.home.reason and "paint_face" in scene.home.reason
    assert any(w.startswith("home: default") for w in simulate(scene, 0.2, "idle").warnings)


def test_stated_joint_angles_are_the_keyframe():
    task = make("drawer")
    q = [0.1, 0.2, -0.1, 0.3, 0.0, 0.2, -0.1]
    task.data["robot"]["home"] = {"joints_rad": q}
    scene = compile_task(tasks.loads(tasks.dumps(task)))
    assert scene.home.source == "document" and list(scene.home.q) == q
    data = scene.make_data()
    assert np.allclose([data.qpos[scene.model.joint(f"robot/{j}").qposadr[0]] for j in SIA5.joint_names], q)


def test_stated_tool_pose_is_solved_and_an_unreachable_one_falls_back():
    task = make("drawer")
    derived = compile_task(task).home
    pose = {"pos": [0.45, -0.2, 0.7], "quat": [0.7071068, 0.0, 0.7071068, 0.0]}  # tool pointing along +x
    task.data["robot"]["home"] = {"tool_pose": pose}
    scene = compile_task(task)
    assert scene.home.source == "document_pose" and not scene.home.fallback
    assert np.allclose(tool_position(scene, scene.make_data()), pose["pos"], atol=1e-3)
    task.data["robot"]["home"] = {"tool_pose": {"pos": [3.0, 0.0, 0.7], "quat": pose["quat"]}}
    far = compile_task(task).home
    assert far.source == "derived" and far.fallback and "robot.home.tool_pose: out of reach" in far.reason
    assert far.q == derived.q


@pytest.mark.parametrize("home, path, rule", [
    ({"joints_rad": [0, 0, 0, 0, 0, 0]}, "robot.home.joints_rad", "exactly 7 items"),
    ({"joints_rad": [0, 0, 0, 2.5, 0, 0, 0]}, "robot.home.joints_rad[3]", "joint U's limits"),
    ({}, "robot.home", "exactly one of joints_rad, tool_pose"),
    ({"joints_rad": [0] * 7, "tool_pose": {"pos": [0, 0, 1], "quat": [1, 0, 0, 0]}}, "robot.home",
     "exactly one of joints_rad, tool_pose"),
    ({"tool_pose": {"pos": [0, 0, 1], "quat": [2, 0, 0, 0]}}, "robot.home.tool_pose.quat", "unit norm"),
    ({"angles": [0] * 7}, "robot.home.angles", "unknown field"),
])
def test_bad_home_is_rejected_with_its_path(home, path, rule):
    data = make("drawer").to_json()
    data["robot"]["home"] = home
    errors = tasks.validation_errors(data)
    assert any(p == path and rule in r for p, r in errors), errors


def test_schema_publishes_home_and_old_documents_need_no_migration():
    home = tasks.task_schema()["properties"]["robot"]["properties"]["home"]
    assert set(home["properties"]) == {"joints_rad", "tool_pose"} and ARM_JOINTS == SIA5.nq
    assert "home" not in tasks.task_schema()["properties"]["robot"]["required"]
    for name in names():
        assert "home" not in make(name).data["robot"]


def test_editor_sets_and_clears_home_with_undo():
    editor = TaskEditor(make("drawer"))
    editor.set_robot_home(joints_rad=[0.0] * 7)
    assert editor.task.data["robot"]["home"] == {"joints_rad": [0.0] * 7}
    with pytest.raises(EditError, match=r"robot.home.joints_rad\[1\]"):
        editor.set_robot_home(joints_rad=[0.0, 3.0, 0, 0, 0, 0, 0])
    editor.set_robot_home()
    assert "home" not in editor.task.data["robot"]
    editor.undo()
    assert editor.task.data["robot"]["home"] == {"joints_rad": [0.0] * 7}
    editor.undo()
    assert "home" not in editor.task.data["robot"]
