"""The robot's start configuration: clear of every task object, at its start point, stated by the
document or derived, falling back when out of reach. (Held still by an idle session run:
tests/session/test_simulate.py.)"""

import mujoco
import numpy as np
import pytest

import tasks
from haptics.robot import SIA5
from tasks.compile import compile_task, tool_site
from tasks.editing import EditError, TaskEditor
from tasks.schema import ARM_JOINTS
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


def test_unreachable_start_falls_back_and_still_compiles():
    task = make("painting_wall")
    task.data["objects"][1]["pose"]["pos"] = [2.0, 0.0, 0.5]
    scene = compile_task(task)
    assert scene.home.source == "default" and scene.home.fallback
    assert "out of reach" in scene.home.reason and "paint_face" in scene.home.reason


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


# ---------------------------------------------------------------- review: imports, drawer, posture, smooth start

def test_shared_frames_live_in_one_module_that_compile_and_home_both_import():
    """No import cycle: each module imports first in a fresh interpreter, and the old names in
    tasks.compile are the very objects of tasks.frames."""
    import ast
    import pathlib
    import subprocess
    import sys

    import tasks.compile as compile_module
    import tasks.frames as frames

    for name in ("pose_matrix", "matrix_to_quat", "quat_to_matrix", "tool_point", "tool_site", "held_affordance",
                 "held_grasp", "resolved_params", "FLIP_ABOUT_X", "ROBOT_PREFIX", "TOOL_PREFIX"):
        assert getattr(compile_module, name) is getattr(frames, name), name
    root = pathlib.Path(frames.__file__).parent
    for module, forbidden in (("home", {"tasks.compile"}),
                              ("frames", {"tasks.compile", "tasks.home"})):
        tree = ast.parse((root / f"{module}.py").read_text())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not imported & forbidden, (module, imported & forbidden)
    for module in ("tasks.home", "tasks.frames", "tasks.compile"):
        proc = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr


def _arm_or_tool_contacts(scene, data):
    model = scene.model
    mount = model.body("robot/mount").id
    on_arm = model.body_rootid[model.geom_bodyid] == mount
    return [(model.geom(a).name, model.geom(b).name) for a, b in data.contact.geom[:data.ncon] if on_arm[a] != on_arm[b]]


def test_drawer_start_is_clear_of_the_drawer_at_its_goal_opening():
    """The arm waits out of the drawer's way: with the drawer pulled out to the goal opening (and to
    its full travel), MuJoCo finds no contact between it and the arm or tool at the start."""
    scene = compile_task(make("drawer"))
    goal = scene.task.goals[0]
    assert scene.home.source == "derived" and not scene.home.fallback, scene.home.reason
    slide = scene.model.joint("drawer/slide")
    for opening in (0.0, goal["min_distance_m"]):
        data = scene.make_data()
        data.qpos[slide.qposadr[0]] = opening
        mujoco.mj_forward(scene.model, data)
        assert _arm_or_tool_contacts(scene, data) == [], opening
    # the start lies on the handle's approach axis beyond the goal opening
    handle = scene.make_data().site_xpos[scene.model.site(scene.goals["open"].held_site).id]
    tool = tool_position(scene, scene.make_data())
    assert np.linalg.norm(handle - tool) > goal["min_distance_m"]


def test_a_start_in_the_drawers_way_is_rejected_naming_the_goal_opening():
    task = make("drawer")
    scene = compile_task(task)
    from tasks.home import ClearanceCheck, goal_states

    states = goal_states(task, scene.params, scene.model)
    assert states == (("at the goal opening", {"drawer/slide": 0.28}),)
    # the pose that was derived before the drawer's goal opening was checked: 5 cm in front of the handle
    from tasks.home import _Solver, _back_off
    from tasks.frames import pose_matrix
    import assets

    obj = task.object("drawer")
    aff = next(a for a in assets.get("drawer_cabinet").affordances(scene.params["drawer"]) if a.kind == "grasp")
    q, _ = _Solver(task).solve(_back_off(pose_matrix(obj["pose"]["pos"], obj["pose"]["quat"]) @ pose_matrix(aff.pos, aff.quat), 0.05))
    assert q is not None
    assert ClearanceCheck(scene.model).touching(q) == []  # clear of the closed drawer ...
    assert ClearanceCheck(scene.model, states).touching(q) == ["drawer (at the goal opening)"]  # ... not of the open one


def passive_run(scene, seconds: float, goal_id: str) -> dict:
    """Step the compiled scene itself (the arm's servos holding the home keyframe, the scene's own
    springs acting) for `seconds`, with the goal's live tracker: its score as JSON."""
    from tasks.goals import GoalState, make_trackers

    model, data = scene.model, scene.make_data()
    tracker = make_trackers(scene)[goal_id]
    state = GoalState(model, data)
    for _ in range(int(round(seconds / model.opt.timestep))):
        mujoco.mj_step(model, data)
        tracker.update(state, float(data.time))
    return tracker.score().to_json()


def test_idle_drawer_opens_as_far_as_the_patient_spring_alone():
    """With the robot idle at its start, the drawer moves exactly as without any robot: the patient
    spring pulls it to the springs' balance, k_p r / (k_p + k_r) = 0.1 m (within the rail friction's
    band F / (k_p + k_r)), overshooting on the way, and never to the goal."""
    task = make("drawer")
    with_robot = passive_run(compile_task(task), 5.0, "open")
    without = passive_run(compile_task(task, robot=False), 5.0, "open")
    assert abs(with_robot["max_opening_m"] - without["max_opening_m"]) < 1e-3
    assert abs(with_robot["final_opening_m"] - without["final_opening_m"]) < 1e-3
    params = compile_task(task).params["drawer"]
    k_p, k_r = params["patient_spring_n_per_m"], params["return_spring_n_per_m"]
    balance = k_p * params["patient_spring_rest_m"] / (k_p + k_r)
    band = params["rail_friction_n"] / (k_p + k_r)
    assert abs(with_robot["final_opening_m"] - balance) <= band + 1e-3
    assert 0.09 < with_robot["max_opening_m"] < task.goals[0]["min_distance_m"] and not with_robot["done"]


@pytest.mark.parametrize("name, tolerance_deg", [("painting_wall", 30), ("drawer", 10), ("bar_lift", 10)])
def test_start_posture_is_natural(name, tolerance_deg):
    """Joint S faces the work (within a few degrees of the start point's bearing from the base), not
    turned away with the elbow and wrist making up for it."""
    scene = compile_task(make(name))
    base = np.asarray(scene.task.data["robot"]["base"]["pos"])
    point = scene.home.tool_frame[:3, 3] - base
    bearing = np.degrees(np.arctan2(point[1], point[0]))
    assert abs(np.degrees(scene.home.q[0]) - bearing) < tolerance_deg, np.degrees(scene.home.q)
    assert compile_task(make(name)).home.q == scene.home.q  # deterministic


@pytest.mark.parametrize("name", names())
def test_cold_start_solve_gives_the_same_start_and_mjcf_as_a_cached_one(name):
    """The start is solved afresh (the IK cache cleared, as for a new layout) and from the cache:
    the same angles, within limits, and byte-identical MJCF."""
    from tasks.home import _solve_cached

    cached = compile_task(make(name))
    _solve_cached.cache_clear()
    cold = compile_task(make(name))
    assert cold.home.q == cached.home.q and cold.home.target == cached.home.target
    assert cold.xml == cached.xml
    assert all(lo <= q <= hi for q, lo, hi in zip(cold.home.q, SIA5.lower, SIA5.upper))
