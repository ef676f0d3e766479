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

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import assets
from assets.layout import site_name
from tasks.document import Task
# the shared frames live in tasks.frames (imported by tasks.home too); re-exported here
from tasks.frames import (FLIP_ABOUT_X, ROBOT_PREFIX, TOOL_PREFIX, held_affordance, held_grasp, matrix_to_quat,
                          pose_matrix, quat_to_matrix, resolved_params, tool_point, tool_site)
from tasks.home import HomeConfiguration, home_configuration
from tasks.validation import TaskValidationError

__all__ = ["FLIP_ABOUT_X", "ROBOT_PREFIX", "TOOL_PREFIX", "Collision", "CompiledScene", "GoalTargets",
           "HomeConfiguration", "activate_attachment", "add_robot", "collisions", "compile_task", "contact_targets",
           "flange_pose_for", "held_affordance", "held_grasp", "home_configuration", "loose_objects",
           "matrix_to_quat", "pose_matrix", "quat_to_matrix", "reachability", "resolved_params", "robot_spec",
           "support_frames", "tool_point", "tool_site"]

TIMESTEP_S = 0.002
FLOOR_HALF_SIZE_M = 4.0
STANCE_ASSET = "stance_marker"


@dataclass
class GoalTargets:
    """MuJoCo names a goal is scored on."""

    object_body: str | None = None
    geoms: list[str] = field(default_factory=list)
    sites: list[str] = field(default_factory=list)
    joints: list[str] = field(default_factory=list)
    attach: str | None = None  # an inactive connect equality: the tool's working point to the held site
    held_site: str | None = None  # the object's site the robot holds for this goal


@dataclass
class CompiledScene:
    """A task compiled for MuJoCo. `model` is compiled from `spec`; `xml` is `spec.to_xml()`.

    bodies: object id -> body name; params: object id -> resolved parameters (difficulty applied);
    goals: goal id -> GoalTargets; tool_geoms: geoms of the tool (for contact scoring)."""

    task: Task
    spec: Any
    model: Any
    xml: str
    bodies: dict[str, str]
    params: dict[str, dict]
    tool_params: dict
    goals: dict[str, GoalTargets]
    tool_geoms: list[str]
    has_robot: bool = True
    home: HomeConfiguration | None = None  # the arm's start and why it was chosen (tasks.home)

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

    task.validate()
    params = resolved_params(task)
    spec = mujoco.MjSpec()
    spec.modelname = _model_name(task)
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    _add_room(spec)
    tool_params: dict = {}
    tool_geoms: list[str] = []
    if robot:
        tool_params, tool_geoms = _add_robot(spec, task, tool)
    bodies = {}
    loose = loose_objects(task)
    for obj in task.objects:
        asset = assets.get(obj["asset"])
        body = spec.worldbody.add_body(name=obj["id"], pos=list(obj["pose"]["pos"]), quat=list(obj["pose"]["quat"]))
        if obj["id"] in loose:
            body.add_freejoint(name=f"{obj['id']}/free")
        asset.build(spec, body, params[obj["id"]], f"{obj['id']}/")
        bodies[obj["id"]] = obj["id"]
    _add_stance(spec, task)
    goals = {g["id"]: _goal_targets(g, task, params) for g in task.goals}
    if robot and tool:
        _add_attachments(spec, task, goals, params)
    try:
        model = spec.compile()
    except ValueError as exc:  # MuJoCo's compiler reports a bad combination as ValueError
        raise RuntimeError(f"MuJoCo could not compile the scene: {exc}") from exc
    home = None
    if robot:
        home = home_configuration(task, params, model)
        _add_home_key(spec, model, home.q)
        model = spec.compile()
    return CompiledScene(task, spec, model, spec.to_xml(), bodies, params, tool_params, goals, tool_geoms, robot,
                         home)


def loose_objects(task: Task) -> set[str]:
    """Objects that move freely in the room (a free joint): those a goal carries between levels.
    Everything else stands where it is placed."""
    return {g["object"] for g in task.goals if g["type"] == "crate_transfer"}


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


def _add_robot(spec, task: Task, with_tool: bool) -> tuple[dict, list[str]]:
    return add_robot(spec, task.data["robot"], with_tool)


def add_robot(spec, robot: dict, with_tool: bool = True) -> tuple[dict, list[str]]:
    """Add the arm of a task's `robot` section to `spec`: mounted at `robot["base"]` (on a pedestal
    when raised), all joints at zero, names `robot/...`, and with `with_tool` the tool built on the
    flange by its asset (names `tool/...`). Returns (the tool's resolved parameters, its geom names).
    An unknown tool raises `assets.UnknownAssetError`, bad tool parameters `TaskValidationError`
    (both ValueErrors)."""
    import mujoco

    from haptics.robot import SIA5, add_arm

    base = robot["base"]
    mount = spec.worldbody.add_body(name=f"{ROBOT_PREFIX}mount", pos=list(base["pos"]), quat=list(base["quat"]))
    if base["pos"][2] > 0.01:  # a pedestal carries a raised arm down to the floor
        spec.worldbody.add_geom(name=f"{ROBOT_PREFIX}pedestal", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                fromto=[base["pos"][0], base["pos"][1], 0.0, *base["pos"]],
                                size=[SIA5.base_radius_m * 1.2, 0, 0], rgba=[0.35, 0.36, 0.4, 1.0],
                                contype=0, conaffinity=0)
    flange = add_arm(spec, mount, SIA5, prefix=ROBOT_PREFIX)
    if not with_tool:
        return {}, []
    tool = robot["tool"]
    asset = assets.get(tool["asset"])
    try:
        tool_params = asset.resolve(tool.get("params", {}))
    except assets.ParamError as exc:
        raise TaskValidationError([(f"robot.tool.params.{exc.path}", exc.rule)]) from None
    before = {g.name for g in spec.geoms}
    asset.build(spec, flange, tool_params, TOOL_PREFIX)
    return tool_params, sorted(g.name for g in spec.geoms if g.name not in before)


def robot_spec(robot: dict, with_tool: bool = True):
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


def _add_stance(spec, task: Task) -> None:
    import mujoco

    stance = task.data["patient"]["stance"]
    body = spec.worldbody.add_body(name="patient/stance", pos=list(stance["pos"]), quat=list(stance["quat"]))
    try:
        marker = assets.get(STANCE_ASSET)
    except ValueError:
        marker = None
    if marker is not None:
        side = task.data["patient"]["affected_side"]
        wanted = {"affected_side": side} if "affected_side" in marker.param_specs() else {}
        try:
            params = marker.resolve(wanted)
        except assets.ParamError:
            params = marker.resolve({})
        marker.build(spec, body, params, "patient/")
        return
    for side, y in (("left", 0.12), ("right", -0.12)):  # two footprints, visual only
        body.add_geom(name=f"patient/foot_{side}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.0, y, 0.001],
                      size=[0.13, 0.05, 0.001], rgba=[0.2, 0.6, 0.9, 0.6], contype=0, conaffinity=0, group=1)


def _goal_targets(goal: dict, task: Task, params: dict[str, dict]) -> GoalTargets:
    targets = GoalTargets()
    oid = goal.get("object")
    if oid is None:
        return targets
    targets.object_body = oid
    asset = assets.get(task.object(oid)["asset"])
    prefix = f"{oid}/"
    for aff in asset.affordances(params[oid]):
        if goal["type"] == "paint_coverage" and aff.name == goal["face"] and aff.kind == "paintable":
            targets.sites.append(site_name(prefix, aff))
            if aff.data.get("geom"):
                targets.geoms.append(prefix + aff.data["geom"])
        elif aff.kind == "joint" and aff.joint and goal["type"] in ("drawer_open", "bar_hold", "gait_steps"):
            targets.joints.append(prefix + aff.joint)
        elif aff.kind in ("grasp", "support") and goal["type"] == "crate_transfer":
            targets.sites.append(site_name(prefix, aff))
    return targets


def _add_attachments(spec, task: Task, goals: dict[str, GoalTargets], params: dict[str, dict]) -> None:
    """For goals the robot works by holding the object (drawer, crate, hoist), an inactive equality
    between the tool and the held object: a connect of the tool's working point to the held site, or
    for a carried object a weld of the flange to it (`activate_weld` sets its relative pose). A
    session or the scripted virtual patient activates it once the tool is there."""
    import mujoco

    tcp = tool_site(task)
    if tcp is None:
        return
    for goal in task.goals:
        if goal["type"] not in ("drawer_open", "crate_transfer", "gait_steps") or "object" not in goal:
            continue
        aff = held_affordance(task, goal["object"], params)
        if aff is None:
            continue
        held = site_name(f"{goal['object']}/", aff)
        name = f"attach/{goal['id']}"
        if goal["type"] == "crate_transfer":  # a carried object is held rigidly (weld set on activation)
            spec.add_equality(name=name, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1=f"{ROBOT_PREFIX}flange", name2=goal["object"], active=False)
        else:  # a drawer handle or a rope end is held at a point
            spec.add_equality(name=name, type=mujoco.mjtEq.mjEQ_CONNECT, objtype=mujoco.mjtObj.mjOBJ_SITE,
                              name1=tcp, name2=held, active=False)
        goals[goal["id"]].attach, goals[goal["id"]].held_site = name, held


def activate_attachment(model, data, equality: str) -> None:
    """Switch an attachment on; a weld first takes the bodies' current relative pose."""
    import mujoco

    eq = model.equality(equality).id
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


def contact_targets(task: Task, params: dict[str, dict] | None = None) -> list[tuple[str, np.ndarray]]:
    """World frames (4x4) the tool's working point must reach, z pointing into the item: each frame
    where the robot holds an item (its mounts, else its grasps), and the centre and four inset corners of each paintable face (inset by the tool's footprint)."""
    params = params or resolved_params(task)
    tool_asset = assets.get(task.data["robot"]["tool"]["asset"])
    tool_affs = tool_asset.affordances(tool_asset.resolve(task.data["robot"]["tool"].get("params", {})))
    footprint = next((a.size for a in tool_affs if a.kind == "contact" and len(a.size) >= 2), (0.0, 0.0))
    targets = []
    for obj in task.objects:
        world = pose_matrix(obj["pose"]["pos"], obj["pose"]["quat"])
        affs = assets.get(obj["asset"]).affordances(params[obj["id"]])
        # where an item has mounts, the robot holds it there (its grasps are the patient's); a carried
        # item is held by one grasp
        held = "mount" if any(a.kind == "mount" for a in affs) else "grasp"
        carried = held_grasp(task, obj["id"], params) if obj["id"] in loose_objects(task) else None
        for aff in affs:
            frame = world @ pose_matrix(aff.pos, aff.quat)
            name = site_name(f"{obj['id']}/", aff)
            if aff.kind == held and (carried is None or aff == carried):
                targets.append((name, frame))
            elif aff.kind == "paintable" and len(aff.size) >= 2:
                inward = frame @ FLIP_ABOUT_X
                hw = max(aff.size[0] / 2 - footprint[0] / 2, 0.0)
                hh = max(aff.size[1] / 2 - footprint[1] / 2, 0.0)
                for label, (u, v) in {"centre": (0, 0), "top_left": (-hw, hh), "top_right": (hw, hh),
                                      "bottom_left": (-hw, -hh), "bottom_right": (hw, -hh)}.items():
                    offset = np.eye(4)
                    offset[:3, 3] = [u, -v, 0.0]  # flipped frame: its y runs down the face
                    targets.append((f"{name}/{label}", inward @ offset))
    targets += _placement_targets(task, params)
    return targets


def support_frames(task: Task, params: dict[str, dict] | None = None) -> dict[str, np.ndarray]:
    """Level name ("table/top", and "table" for an item's first support) -> world frame (4x4) of the
    support surface's centre; "floor" is the world origin."""
    params = params or resolved_params(task)
    frames = {"floor": np.eye(4)}
    for obj in task.objects:
        world = pose_matrix(obj["pose"]["pos"], obj["pose"]["quat"])
        for aff in assets.get(obj["asset"]).affordances(params[obj["id"]]):
            if aff.kind == "support":
                frame = world @ pose_matrix(aff.pos, aff.quat)
                frames.setdefault(obj["id"], frame)
                frames[f"{obj['id']}/{aff.name}"] = frame
    return frames


def _placement_targets(task: Task, params: dict[str, dict]) -> list[tuple[str, np.ndarray]]:
    """For each carried object: the grasp the robot holds it by (the one nearest the robot) at the
    point of the goal's destination support nearest the robot."""
    levels = support_frames(task, params)
    sizes = _support_sizes(task, params)
    base = np.asarray(task.data["robot"]["base"]["pos"], float)
    out = []
    for goal in task.goals:
        if goal["type"] != "crate_transfer" or goal["to_level"] not in levels:
            continue
        obj = task.object(goal["object"])
        grasp = held_grasp(task, obj["id"], params)
        if grasp is None:
            continue
        dest = levels[goal["to_level"]]
        half = np.maximum(np.asarray(sizes.get(goal["to_level"], (0.0, 0.0)), float) / 2 - PLACEMENT_INSET_M, 0.0)
        local = np.linalg.inv(dest) @ np.append(base, 1.0)
        placed = np.eye(4)
        placed[:3, :3] = quat_to_matrix(obj["pose"]["quat"])
        placed[:3, 3] = (dest @ np.array([*np.clip(local[:2], -half, half), 0.0, 1.0]))[:3]
        out.append((f"{site_name(obj['id'] + '/', grasp)}@{goal['to_level']}", placed @ pose_matrix(grasp.pos, grasp.quat)))
    return out


PLACEMENT_INSET_M = 0.2


def _support_sizes(task: Task, params: dict[str, dict]) -> dict[str, tuple]:
    sizes = {}
    for obj in task.objects:
        for aff in assets.get(obj["asset"]).affordances(params[obj["id"]]):
            if aff.kind == "support" and len(aff.size) >= 2:
                sizes.setdefault(obj["id"], aff.size[:2])
                sizes[f"{obj['id']}/{aff.name}"] = aff.size[:2]
    return sizes


def flange_pose_for(task: Task, tool_frame_world: np.ndarray) -> np.ndarray:
    """The flange pose (4x4, world) that puts the tool's working frame at `tool_frame_world`."""
    tcp, _ = tool_point(task)
    return tool_frame_world @ np.linalg.inv(tcp)


def reachability(task: Task, approach_turns: int = 4) -> list:
    """Which of the task's grasp and contact targets the arm reaches with its tool, within joint limits:
    `haptics.robot.ReachResult`s named by target (`wall/paintable/paint_face/top_left`, ...). The tool
    may turn about the approach axis: each target is tried at `approach_turns` turns before giving up."""
    from haptics.robot import reachability as robot_reach

    base = task.data["robot"]["base"]
    results = []
    for name, frame in contact_targets(task):
        best = None
        for k in range(max(1, approach_turns)):
            turn = pose_matrix([0, 0, 0], [math.cos(math.pi * k / approach_turns), 0, 0,
                                           math.sin(math.pi * k / approach_turns)])
            flange = flange_pose_for(task, frame @ turn)
            res = robot_reach([(name, flange[:3, 3], matrix_to_quat(flange[:3, :3]))],
                              base_pos=base["pos"], base_quat=base["quat"])[0]
            if best is None or res.reachable or res.position_error_m < best.position_error_m:
                best = res
            if res.reachable or res.reason.startswith("out of reach"):
                break
        results.append(best)
    return results


# ---------------------------------------------------------------- collisions

@dataclass(frozen=True)
class Collision:
    a: str
    b: str
    depth_m: float  # how far the two objects' geometry overlaps


def collisions(task: Task, tolerance_m: float = 1e-3) -> list[Collision]:
    """Pairs of objects (by id; "robot" for the arm at home) whose geometry overlaps by more than
    `tolerance_m` at their initial poses. Touching (resting on a table) is not a collision."""
    import mujoco

    scene = compile_task(task, robot=True, tool=False)
    model, data = scene.model, scene.make_data()
    owner = _geom_owners(model, scene.bodies)
    ids = np.array([g for g in range(model.ngeom)
                    if owner[g] is not None and model.geom_contype[g] | model.geom_conaffinity[g]], dtype=int)
    if len(ids) < 2:
        return []
    lo, hi = _world_aabbs(model, data, ids)
    # broad phase: world boxes that overlap, of geoms owned by different objects (upper triangle)
    overlap = np.all((lo[:, None, :] <= hi[None, :, :] + tolerance_m) & (lo[None, :, :] <= hi[:, None, :] + tolerance_m),
                     axis=2)
    owners = np.array([owner[g] for g in ids], dtype=object)
    overlap &= owners[:, None] != owners[None, :]
    pairs: dict[tuple[str, str], float] = {}
    fromto = np.zeros(6)
    for i, j in zip(*np.nonzero(np.triu(overlap, 1))):
        g1, g2 = int(ids[i]), int(ids[j])
        dist = mujoco.mj_geomDistance(model, data, g1, g2, tolerance_m, fromto)
        if dist < -tolerance_m:
            key = tuple(sorted((owner[g1], owner[g2])))
            pairs[key] = max(pairs.get(key, 0.0), -dist)
    return [Collision(a, b, depth) for (a, b), depth in sorted(pairs.items())]


def _geom_owners(model, bodies: dict[str, str]) -> list[str | None]:
    import mujoco

    root_of = {}
    for object_id, body in bodies.items():
        root_of[model.body(body).id] = object_id
    owners = []
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        while body not in root_of and body != 0:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or ""
            if name.startswith(ROBOT_PREFIX):
                break
            body = model.body_parentid[body]
        if body in root_of:
            owners.append(root_of[body])
        elif body != 0:
            owners.append("robot")
        else:
            owners.append(None)  # floor and other world geoms
    return owners


def _world_aabbs(model, data, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-aligned bounding boxes (lower, upper corners; (n, 3) each) of geoms `ids`, from
    MuJoCo's local geom AABBs."""
    centre, half = model.geom_aabb[ids, :3], model.geom_aabb[ids, 3:]
    rot = data.geom_xmat[ids].reshape(-1, 3, 3)
    world_centre = data.geom_xpos[ids] + np.einsum("nij,nj->ni", rot, centre)
    world_half = np.einsum("nij,nj->ni", np.abs(rot), half)
    return world_centre - world_half, world_centre + world_half
