"""Compile a task into a MuJoCo scene with `mujoco.MjSpec` (no XML templates).

The scene: a floor, lights, the robot at its base pose (`haptics.robot.add_arm`, on a pedestal when
raised), the tool built on the flange by its asset (names `tool/...`), every object built by its
asset in a body named by its id at its pose (inner names `{object_id}/...`), the patient's stance
marker, with the active difficulty level's overrides applied. The same task always gives the same
MJCF text.

Also here, for the editor's live checks: `reachability(task)` (grasp and contact targets of the
objects, as flange poses, through `haptics.robot.reachability`) and `collisions(task)` (pairs of
objects whose geometry overlaps at their initial poses, via `mujoco.mj_geomDistance`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

import assets
from tasks.document import Task
# the shared frames live in tasks.frames (imported by tasks.home too); re-exported here
from tasks.frames import (FLIP_ABOUT_X, ROBOT_PREFIX, TOOL_PREFIX, held_affordance, held_grasp, matrix_to_quat,
                          pose_matrix, quat_to_matrix, resolved_params, tool_point, tool_site)
from tasks.goals.registry import goal_type
from tasks.home import HomeConfiguration, home_configuration
from tasks.scene_ids import GoalTargets, SceneIds, resolve_ids
from tasks.validation import TaskValidationError

__all__ = ["FLIP_ABOUT_X", "ROBOT_PREFIX", "TOOL_PREFIX", "CompiledScene", "GoalTargets",
           "HomeConfiguration", "SceneIds", "activate_attachment", "add_robot", "compile_task",
           "contact_targets", "flange_pose_for", "held_affordance", "held_grasp", "home_configuration",
           "loose_objects", "matrix_to_quat", "pose_matrix", "quat_to_matrix", "reachability", "resolved_params",
           "robot_spec", "support_frames", "tool_point", "tool_site"]

TIMESTEP_S = 0.002
FLOOR_HALF_SIZE_M = 4.0
STANCE_ASSET = "stance_marker"


@dataclass
class CompiledScene:
    """A task compiled for MuJoCo. `model` is compiled from `mjspec`; `xml` is `mjspec.to_xml()`.

    task: the document compiled; resolved: what it was compiled from (`tasks.resolved.ResolvedTask`,
    so later edits of `task` do not change it), with `spec` its typed document;
    bodies: object id -> body name; params: object id -> resolved parameters (difficulty applied);
    goals: goal id -> GoalTargets (names, and their MuJoCo ids); tool_geoms: geoms of the tool;
    ids: the MuJoCo ids of the arm's joints, actuators, sites and sensors and of the objects
    (`tasks.scene_ids.SceneIds`), resolved once so nothing at run time looks a name up."""

    task: Task
    mjspec: Any
    model: Any
    xml: str
    bodies: dict[str, str]
    params: dict[str, dict]
    tool_params: dict
    goals: dict[str, GoalTargets]
    tool_geoms: list[str]
    has_robot: bool = True
    home: HomeConfiguration | None = None  # the arm's start and why it was chosen (tasks.home)
    resolved: Any = None
    ids: SceneIds | None = None

    @property
    def spec(self):
        """The typed document this scene was compiled from (`tasks.model.TaskSpec`)."""
        return self.resolved.spec

    def make_data(self):
        """A fresh `mujoco.MjData` at the initial state, forward kinematics done."""
        import mujoco

        data = mujoco.MjData(self.model)
        if self.has_robot:
            home = self.model.key("home").id if _has_key(self.model, "home") else -1
            if home >= 0:
                mujoco.mj_resetDataKeyframe(self.model, data, home)
        mujoco.mj_forward(self.model, data)
        return data


def _has_key(model, name: str) -> bool:
    return any(model.key(i).name == name for i in range(model.nkey))


def compile_task(task: Task, *, robot: bool = True, tool: bool = True) -> CompiledScene:
    """Build the scene of `task` (validated first). `robot=False` leaves out the arm and its tool
    (e.g. for object-only collision checks)."""
    import mujoco

    rt = task.resolved  # validated and resolved once per document version
    spec = mujoco.MjSpec()
    spec.modelname = _model_name(task)
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    _add_room(spec)
    tool_params: dict = {}
    tool_geoms: list[str] = []
    if robot:
        tool_params, tool_geoms = add_robot(spec, rt.spec.robot, tool, rt.tool)
    bodies = {}
    for obj in rt.objects.values():
        pose = obj.spec.pose
        body = spec.worldbody.add_body(name=obj.id, pos=list(pose.pos), quat=list(pose.quat))
        if obj.id in rt.loose_objects:
            body.add_freejoint(name=f"{obj.id}/free")
        obj.asset.build(spec, body, obj.params, f"{obj.id}/")
        bodies[obj.id] = obj.id
    _add_stance(spec, rt.spec.patient)
    goals = {g.id: _goal_targets(g, rt) for g in rt.spec.goals}
    if robot and tool:
        _add_attachments(spec, rt, goals)
        for goal in rt.spec.goals:
            goal_type(goal.type).add_sensors(spec, goal, goals[goal.id])
    try:
        model = spec.compile()
    except ValueError as exc:  # MuJoCo's compiler reports a bad combination as ValueError
        raise RuntimeError(f"MuJoCo could not compile the scene: {exc}") from exc
    home = None
    if robot:
        home = home_configuration(rt, rt.params, model)
        _add_home_key(spec, model, home.q)
        model = spec.compile()
    ids = resolve_ids(model, rt, goals, tool_geoms, robot)
    return CompiledScene(task, spec, model, spec.to_xml(), bodies, rt.params, tool_params, goals, tool_geoms, robot,
                         home, rt, ids)


def loose_objects(task) -> set[str]:
    """Objects that move freely in the room (a free joint): those a goal carries between levels.
    Everything else stands where it is placed."""
    return set(_rt(task).loose_objects)


def _rt(task):
    """The resolved task of a `Task` (or the `ResolvedTask` itself)."""
    return task.resolved if isinstance(task, Task) else task


def _model_name(task: Task) -> str:
    name = "".join(c if c.isalnum() else "_" for c in task.name.lower()).strip("_")
    return name or "task"


def _add_room(spec) -> None:
    import mujoco

    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[FLOOR_HALF_SIZE_M, FLOOR_HALF_SIZE_M, 0.05], rgba=[0.82, 0.83, 0.85, 1.0])
    spec.worldbody.add_light(name="key_light", pos=[1.5, -1.5, 3.0], dir=[-0.4, 0.4, -0.8], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             diffuse=[0.6, 0.6, 0.6], castshadow=False)
    spec.worldbody.add_light(name="fill_light", pos=[-1.5, 1.5, 3.0], dir=[0.4, -0.4, -0.8], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             diffuse=[0.3, 0.3, 0.3], castshadow=False)


def add_robot(spec, robot, with_tool: bool = True, tool=None) -> tuple[dict, list[str]]:
    """Add the arm of a task's `robot` section (a `tasks.model.Robot`, or its JSON dict) to `spec`:
    mounted at its base (on a pedestal when raised), all joints at zero, names `robot/...`, and with
    `with_tool` the tool built on the flange by its asset (names `tool/...`; `tool` is the task's
    `ResolvedTool` when known). Returns (the tool's resolved parameters, its geom names). An unknown
    tool raises `assets.UnknownAssetError`, bad tool parameters `TaskValidationError` (both ValueErrors)."""
    import mujoco

    from haptics.robot import SIA5, add_arm
    from tasks.model import Robot

    if isinstance(robot, dict):
        robot = Robot.from_json(robot)
    pos, quat = list(robot.base.pos), list(robot.base.quat)
    mount = spec.worldbody.add_body(name=f"{ROBOT_PREFIX}mount", pos=pos, quat=quat)
    if pos[2] > 0.01:  # a pedestal carries a raised arm down to the floor
        spec.worldbody.add_geom(name=f"{ROBOT_PREFIX}pedestal", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                fromto=[pos[0], pos[1], 0.0, *pos],
                                size=[SIA5.base_radius_m * 1.2, 0, 0], rgba=[0.35, 0.36, 0.4, 1.0],
                                contype=0, conaffinity=0)
    flange = add_arm(spec, mount, SIA5, prefix=ROBOT_PREFIX)
    if not with_tool:
        return {}, []
    if tool is None:
        asset = assets.get(robot.tool.asset)
        try:
            tool_params = asset.resolve(dict(robot.tool.params))
        except assets.ParamError as exc:
            raise TaskValidationError([(f"robot.tool.params.{exc.path}", exc.rule)]) from None
    else:
        asset, tool_params = tool.asset, tool.params
    before = {g.name for g in spec.geoms}
    asset.build(spec, flange, tool_params, TOOL_PREFIX)
    return tool_params, sorted(g.name for g in spec.geoms if g.name not in before)


def robot_spec(robot, with_tool: bool = True):
    """A `mujoco.MjSpec` holding only what `compile_task` builds for a task's `robot` section (arm,
    pedestal, tool; `add_robot`): the editor draws the robot from it, so both show the same arm."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    add_robot(spec, robot, with_tool)
    return spec


def _add_home_key(spec, model, arm_q) -> None:
    """A keyframe 'home': the arm's joints and their position actuators' targets at `arm_q` (the
    task's start, `tasks.home`), so an idle run holds it; other actuated joints at 0 clipped to their
    range, everything else at its model default."""
    from haptics.robot import SIA5

    start = {f"{ROBOT_PREFIX}{name}": float(v) for name, v in zip(SIA5.joint_names, arm_q)}
    qpos = model.qpos0.copy()
    ctrl = np.zeros(model.nu)
    for i in range(model.nu):
        joint_id = model.actuator_trnid[i, 0]
        adr = model.jnt_qposadr[joint_id]
        lo, hi = model.jnt_range[joint_id]
        value = float(np.clip(start.get(model.joint(joint_id).name, 0.0), lo, hi))
        qpos[adr] = value
        ctrl[i] = value
    spec.add_key(name="home", qpos=qpos.tolist(), ctrl=ctrl.tolist())


def _add_stance(spec, patient) -> None:
    import mujoco

    body = spec.worldbody.add_body(name="patient/stance", pos=list(patient.stance.pos),
                                   quat=list(patient.stance.quat))
    try:
        marker = assets.get(STANCE_ASSET)
    except ValueError:
        marker = None
    if marker is not None:
        wanted = {"affected_side": patient.affected_side} if "affected_side" in marker.param_specs() else {}
        try:
            params = marker.resolve(wanted)
        except assets.ParamError:
            params = marker.resolve({})
        marker.build(spec, body, params, "patient/")
        return
    for side, y in (("left", 0.12), ("right", -0.12)):  # two footprints, visual only
        body.add_geom(name=f"patient/foot_{side}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.0, y, 0.001],
                      size=[0.13, 0.05, 0.001], rgba=[0.2, 0.6, 0.9, 0.6], contype=0, conaffinity=0, group=1)


def _goal_targets(goal, rt) -> GoalTargets:
    targets = GoalTargets()
    oid = getattr(goal, "object", None)
    if oid is None:
        return targets
    targets.object_body = oid
    goal_type(goal.type).targets(goal, rt, targets)
    return targets


def _add_attachments(spec, rt, goals: dict[str, GoalTargets]) -> None:
    """For goals the robot works by holding the object (its type's `needs.attach`: a drawer, a crate,
    a hoist), an inactive equality between the tool and the held object: a connect of the tool's
    working point to the held site, or for a carried object a weld of the flange to it
    (`activate_attachment` sets its relative pose). A session or the scripted virtual patient
    activates it once the tool is there."""
    import mujoco

    from assets.layout import site_name

    tcp = rt.tool_site
    if tcp is None:
        return
    for goal in rt.spec.goals:
        attach = goal_type(goal.type).needs.attach
        oid = getattr(goal, "object", None)
        if attach is None or oid is None:
            continue
        aff = rt.held_affordance(oid)
        if aff is None:
            continue
        held = site_name(f"{oid}/", aff)
        name = f"attach/{goal.id}"
        if attach == "weld":  # a carried object is held rigidly (weld set on activation)
            spec.add_equality(name=name, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1=f"{ROBOT_PREFIX}flange", name2=oid, active=False)
        else:  # a drawer handle or a rope end is held at a point
            spec.add_equality(name=name, type=mujoco.mjtEq.mjEQ_CONNECT, objtype=mujoco.mjtObj.mjOBJ_SITE,
                              name1=tcp, name2=held, active=False)
        goals[goal.id].attach, goals[goal.id].held_site = name, held


def activate_attachment(model, data, equality: str | int) -> None:
    """Switch an attachment on (by name or id); a weld first takes the bodies' current relative pose."""
    import mujoco

    eq = equality if isinstance(equality, (int, np.integer)) else model.equality(equality).id
    if model.eq_type[eq] == mujoco.mjtEq.mjEQ_WELD:
        b1, b2 = model.eq_obj1id[eq], model.eq_obj2id[eq]
        rot1 = data.xmat[b1].reshape(3, 3)
        neg, rel = np.zeros(4), np.zeros(4)
        mujoco.mju_negQuat(neg, data.xquat[b1])
        mujoco.mju_mulQuat(rel, neg, data.xquat[b2])
        model.eq_data[eq, 0:3] = 0.0
        model.eq_data[eq, 3:6] = rot1.T @ (data.xpos[b2] - data.xpos[b1])
        model.eq_data[eq, 6:10] = rel
        model.eq_data[eq, 10] = 1.0
    data.eq_active[eq] = 1


# the editor's reach checks, in a module of their own (re-exported: their old home)
from tasks.targets import contact_targets, flange_pose_for, reachability, support_frames  # noqa: E402
