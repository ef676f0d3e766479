"""The robot's start (home) configuration of a task: where the arm rests when the scene begins.

A task document may state it (`robot.home.joints_rad`, or `robot.home.tool_pose`: a world pose of
the tool's working point, solved by IK). Otherwise it is derived from the task's first goal that
gives a start point the arm reaches with every link and the tool clear of every object:

- paint_coverage: the tool facing the paintable face, `STANDOFFS_M` in front of a top corner (where
  the scripted up-down strokes begin, and the arm stands naturally), else a lower one;
- drawer_open: out of the drawer's way up to its goal opening: on the handle's approach axis beyond
  the goal opening, else beside the front, else above it (`OUT_OF_THE_WAY_M`);
- gait_steps, bar_hold: the tool on the mount or rope end's approach axis, backed off from it;
- crate_transfer: the tool in its holding orientation, above the crate's handle.

Each candidate is solved with the seeded IK of `haptics.robot.inverse_kinematics` (within joint
limits; the tool may turn about its approach axis), preferring of its solutions the one nearest the
arm's ready posture (`haptics.robot.ready_posture`: S facing the point, forearm and wrist straight),
and kept only if, after `mj_forward`, no moving link of the arm or the tool is within `CLEARANCE_M`
of anything else, with the objects as placed and in their goal states (`goal_states`: a drawer at
its goal opening). When no candidate fits the
arm takes the first clear of its safe default poses and `HomeConfiguration.reason` says why.
Deterministic: the same task always gives the same angles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from tasks.frames import ROBOT_PREFIX, matrix_to_quat, pose_matrix
from haptics.robot.rotations import axis_angle_matrix
from tasks.document import Task
from tasks.targets import face_points

STANDOFFS_M = (0.05, 0.08, 0.12)  # how far from its start point the tool waits, nearest first
CLEARANCE_M = 0.01  # the least gap between a moving part of the arm or tool and anything else
APPROACH_TURNS = 4  # quarter turns of the tool about its approach axis tried per candidate
IK_RESTARTS = 2  # seeded random restarts per IK solve after the ready posture (near it, then anywhere)
MAX_IK_SOLVES = 32  # bounds the work for a task whose start points are all out of reach
# Safe defaults, tried in order: the ready pose (upper arm up, forearm forward) and the arm upright
# (forearm folded up over the shoulder, the tool pointing at the ceiling).
DEFAULT_POSES = (("ready", (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)),
                 ("upright", (0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0)))


@dataclass(frozen=True)
class HomeConfiguration:
    """The arm's start: joint angles `q` (rad, in `SIA5.joint_names` order) and where they come from.

    source: "document" (robot.home.joints_rad), "document_pose" (robot.home.tool_pose solved by IK),
    "derived" (a start point of the task's goals) or "default" (a safe default pose).
    target: the start point's name (e.g. "paint:wall/paint_face/top_left+0.05m"), "" for joints.
    tool_frame: the world frame (4x4) the tool's working point was solved for, None without one.
    clear: no moving part of the arm or tool is within CLEARANCE_M of anything at the start.
    notes: why earlier choices were passed over (empty when the first choice held)."""

    q: tuple[float, ...]
    source: str
    target: str = ""
    tool_frame: np.ndarray | None = field(default=None, compare=False)
    clear: bool = True
    notes: tuple[str, ...] = ()

    @property
    def fallback(self) -> bool:
        """True when the start is not what the document asked for or the goals suggest."""
        return self.source == "default" or bool(self.notes and self.source != "document")

    @property
    def reason(self) -> str:
        return "; ".join(self.notes)

    def describe(self) -> str:
        """Where the start comes from, in words (and why, when it is a fallback)."""
        text = {"document": "as the task states (robot.home.joints_rad)",
                "document_pose": "the task's tool pose (robot.home.tool_pose), solved by IK",
                "derived": f"derived from the goals: {self.target}",
                "default": f"the safe default pose '{self.target}'"}[self.source]
        if not self.clear:
            text += ", NOT clear of the objects"
        return f"{text} ({self.reason})" if self.fallback and self.reason else text

    def to_json(self) -> dict:
        return {"source": self.source, "target": self.target, "q_rad": [round(v, 6) for v in self.q],
                "clear": self.clear, "fallback": self.fallback, "reason": self.reason}


# ---------------------------------------------------------------- start points

def _rt(task):
    return task.resolved if isinstance(task, Task) else task


def start_points(task, params: dict[str, dict] | None = None) -> list[tuple[str, np.ndarray]]:
    """Candidate world frames (4x4) for the tool's working point, z along the tool's approach, in
    order of preference: for each goal, each of its start points at each standoff."""
    return [point for group in _start_groups(_rt(task)) for point in group]


def _start_groups(rt) -> list[list[tuple[str, np.ndarray]]]:
    """The start points by (anchor, way of retreating), each group nearest first."""
    base = rt.base[:3, 3]
    groups = []
    for goal in rt.spec.goals:
        for name, frame, retreats in _goal_anchors(rt, goal):
            for label, retreat, *standoffs in retreats:
                groups.append([(f"{goal.id}:{name}{label}+{standoff:g}m", retreat(frame, standoff, base))
                               for standoff in (standoffs[0] if standoffs else STANDOFFS_M)])
    return groups


def _back_off(frame: np.ndarray, distance: float, base=None) -> np.ndarray:
    """The frame moved back along its own approach axis (its -z)."""
    out = frame.copy()
    out[:3, 3] -= frame[:3, 2] * distance
    return out


def _raise(frame: np.ndarray, distance: float, base=None) -> np.ndarray:
    out = frame.copy()
    out[2, 3] += distance
    return out


TILT_RAD = math.radians(30)


def _tilted_back_off(frame: np.ndarray, distance: float, base: np.ndarray) -> np.ndarray:
    """The approach axis tilted by TILT_RAD towards pointing away from the robot's base (as an arm
    reaches over a point it cannot approach head-on), then backed off along it."""
    outward = frame[:3, 3] - base
    outward[2] = 0.0
    axis = np.cross(frame[:3, 2], outward)
    if np.linalg.norm(axis) < 1e-9:
        return _back_off(frame, distance)
    axis /= np.linalg.norm(axis)
    turn = np.eye(4)
    turn[:3, :3] = axis_angle_matrix(axis, TILT_RAD)
    out = frame.copy()
    out[:3, :3] = turn[:3, :3] @ frame[:3, :3]
    return _back_off(out, distance)


def _sideways(sign: float):
    """A retreat along the frame's horizontal side axis (sign +1: to the left looking along the approach)."""
    def retreat(frame: np.ndarray, distance: float, base=None) -> np.ndarray:
        side = np.cross([0.0, 0.0, 1.0], frame[:3, 2])
        norm = np.linalg.norm(side)
        out = frame.copy()
        if norm > 1e-9:
            out[:3, 3] += sign * side / norm * distance
        return out
    return retreat


# A drawer comes out along its approach axis towards whatever waits in front of its handle, so its
# start points keep out of its way up to the goal opening (checked there by `goal_states`): in front
# beyond the goal opening, beside the front or above it, these OUT_OF_THE_WAY_M off the handle.
OUT_OF_THE_WAY_M = (0.3, 0.35)
_BACK_OFF = (("", _back_off), ("/tilted", _tilted_back_off))
_ABOVE = (("/above", _raise), ("", _back_off))


def _goal_anchors(rt, goal):
    """(name, world frame, how to retreat from it) of the points a goal's work starts from."""
    oid = getattr(goal, "object", None)
    if oid is None or oid not in rt.objects:
        return []
    if goal.type == "paint_coverage":
        return [(name, frame, (("", _back_off),)) for name, frame in _corners(rt, goal)]
    aff = rt.held_affordance(oid)
    if aff is None:
        return []
    frame = rt.objects[oid].frame(aff)
    retreats = _ABOVE if goal.type == "crate_transfer" else _BACK_OFF
    if frame[2, 2] < -0.9:  # approached from straight above: an arm reaches down onto it leaning over
        retreats = retreats[::-1]
    if goal.type == "drawer_open":
        retreats = _out_of_the_way(rt, frame, goal)
    return [(f"{oid}/{aff.kind}/{aff.name}", frame, retreats)]


def _out_of_the_way(rt, frame: np.ndarray, goal) -> tuple:
    """Retreats from a drawer's handle that stay out of its way up to the goal opening: in front of
    the handle beyond the goal opening (on the approach the work starts from), else beside the front
    (the side away from the patient first), else above it."""
    stance = np.asarray(rt.spec.patient.stance.pos, float)
    sides = [(f"/side_{'left' if sign > 0 else 'right'}", _sideways(sign), OUT_OF_THE_WAY_M) for sign in (1.0, -1.0)]
    sides.sort(key=lambda side: -np.linalg.norm(side[1](frame, 0.1)[:3, 3] - stance))
    opening = goal.min_distance_m

    def beyond(frame, distance, base=None):
        return _back_off(frame, opening + distance)
    return (("/beyond_goal", beyond), *sides, ("/above", _raise, OUT_OF_THE_WAY_M))


def _corners(rt, goal):
    """The paintable face's corners, top ones first, inset by the tool's footprint, facing into the face."""
    obj = rt.objects[goal.object]
    for aff in obj.of_kind("paintable"):
        if aff.name == goal.face and len(aff.size) >= 2:
            points = face_points(obj.frame(aff), aff.size, rt.tool_footprint)
            return [(f"{goal.object}/{aff.name}/{label}", points[label])
                    for label in ("top_left", "top_right", "bottom_left", "bottom_right")]
    return []


# ---------------------------------------------------------------- solving and checking

@lru_cache(maxsize=1)
def _pinocchio_arm():
    from haptics.robot import SIA5, build_pinocchio

    return build_pinocchio(SIA5)


@lru_cache(maxsize=256)
def _solve_cached(flange_base: tuple[float, ...], restarts: int = IK_RESTARTS) -> tuple[float, ...] | None:
    """Seeded IK of a flange pose in the base frame (position + wxyz, as a tuple so it can key the
    cache): the joint angles, or None when no solution within limits exists. `restarts` 0 tries
    the ready posture as the only seed (cheap: one solve)."""
    from haptics.robot import SIA5, inverse_kinematics, ready_posture

    # of the arm's solutions the one nearest its ready posture (S facing the point): a natural stance
    fit = inverse_kinematics(_pinocchio_arm(), np.array(flange_base[:3]), np.array(flange_base[3:]),
                             restarts=restarts, seed=0, posture=ready_posture(SIA5, flange_base[:3]))
    return tuple(float(v) for v in fit.q) if fit.success else None


class _Solver:
    """IK of tool frames for the task's arm, with a budget of solves."""

    def __init__(self, task):
        from haptics.robot import SIA5

        rt = _rt(task)
        self.base_inv = np.linalg.inv(rt.base)
        self.tcp_inv = np.linalg.inv(rt.tool_point[0])
        self.arm = SIA5
        self.solves = 0

    def solve(self, tool_world: np.ndarray) -> tuple[tuple[float, ...] | None, str]:
        """(joint angles, "") of the approach turn whose solution is nearest the ready posture,
        else (None, why not)."""
        solutions, why = self.solve_all(tool_world)
        return (solutions[0], "") if solutions else (None, why)

    def solve_all(self, tool_world: np.ndarray) -> tuple[list[tuple[float, ...]], str]:
        """The IK solutions of every approach turn, nearest the ready posture first (a natural
        stance; ties keep the turn order), and why there are none."""
        from haptics.robot import ready_posture

        reach = float(np.linalg.norm((self.base_inv @ tool_world @ self.tcp_inv)[:3, 3] - self.arm.shoulder_m))
        if reach > self.arm.max_reach_m:
            return [], f"out of reach ({reach:.2f} m from the shoulder, the arm reaches {self.arm.max_reach_m:.2f} m)"
        posture = ready_posture(self.arm, self._flange(tool_world, 0)[:3, 3])
        found = []
        # every turn seeded from the ready posture alone first (one solve each); the random restarts
        # only when no turn solves that way
        for restarts in (0, IK_RESTARTS):
            for k in range(APPROACH_TURNS):
                if self.solves >= MAX_IK_SOLVES:
                    return _by_posture(found, posture), "not tried (IK budget spent)"
                flange = self._flange(tool_world, k)
                self.solves += 1
                q = _solve_cached(tuple(float(v) for v in (*flange[:3, 3], *matrix_to_quat(flange[:3, :3]))), restarts)
                if q is not None:
                    found.append(q)
            if found:
                break
        return _by_posture(found, posture), "" if found else "no joint solution within limits"

    def _flange(self, tool_world: np.ndarray, turn_index: int) -> np.ndarray:
        """The flange pose (base frame) for the tool at `tool_world` turned `turn_index` steps about
        its approach axis."""
        angle = math.pi * turn_index / APPROACH_TURNS
        turn = pose_matrix([0, 0, 0], [math.cos(angle), 0, 0, math.sin(angle)])
        return self.base_inv @ tool_world @ turn @ self.tcp_inv


def _by_posture(solutions: list, posture: np.ndarray) -> list:
    return sorted(solutions, key=lambda q: float(np.linalg.norm(np.asarray(q) - posture)))


class ClearanceCheck:
    """Whether a configuration keeps the arm's moving links and the tool `CLEARANCE_M` away from
    everything else, on a compiled scene (MuJoCo contacts with the moving geoms' margin raised)."""

    def __init__(self, model, goal_states: tuple[tuple[str, dict[str, float]], ...] = ()):
        """goal_states: (label, {joint name: value}) of object states the task reaches (a drawer at
        its goal opening, `goal_states`) that the start must be clear of as well as the initial one."""
        import mujoco
        from haptics.robot import SIA5

        self.mujoco = mujoco
        self.model = model
        self.goal_states = [(label, [(model.jnt_qposadr[model.joint(j).id], v) for j, v in joints.items()])
                            for label, joints in goal_states]
        self.qadr = np.array([model.jnt_qposadr[model.joint(f"{ROBOT_PREFIX}{n}").id] for n in SIA5.joint_names])
        mount = model.body(f"{ROBOT_PREFIX}mount").id
        static = {mount, model.body(f"{ROBOT_PREFIX}base").id, model.body(f"{ROBOT_PREFIX}{SIA5.joint_names[0]}_link").id}
        bodies = model.geom_bodyid
        self.arm_geoms = model.body_rootid[bodies] == mount
        self.moving = self.arm_geoms & ~np.isin(bodies, list(static))
        self.saved_margin = model.geom_margin.copy()
        self.data = mujoco.MjData(model)

    def touching(self, q) -> list[str]:
        """Names of the bodies (outside the arm) the arm or tool comes near at `q`, with the objects
        as placed and in each goal state ("drawer (at the goal opening)")."""
        hits = set(self._touching(q, []))
        for label, state in self.goal_states:
            hits.update(f"{name} ({label})" for name in self._touching(q, state) if name not in hits)
        return sorted(hits)

    def _touching(self, q, state) -> list[str]:
        model, data = self.model, self.data
        model.geom_margin[self.moving] = CLEARANCE_M
        try:
            data.qpos[:] = model.qpos0
            for adr, value in state:
                data.qpos[adr] = value
            data.qpos[self.qadr] = q
            self.mujoco.mj_forward(model, data)
            hits = set()
            for g1, g2 in data.contact.geom[:data.ncon]:
                if self.moving[g1] != self.moving[g2] and not (self.arm_geoms[g1] and self.arm_geoms[g2]):
                    other = g2 if self.moving[g1] else g1
                    hits.add(self._owner(other))
            return sorted(hits)
        finally:
            model.geom_margin[:] = self.saved_margin

    def _owner(self, geom: int) -> str:
        body = self.model.body_rootid[self.model.geom_bodyid[geom]]
        return self.model.body(body).name or self.model.geom(geom).name or "world"


def goal_states(task, params: dict[str, dict] | None, model) -> tuple[tuple[str, dict[str, float]], ...]:
    """The object states a task's goals reach that the robot's start must also be clear of: each
    drawer_open goal's slide at its goal opening (the drawer comes out towards whatever waits in
    front of it)."""
    rt = _rt(task)
    states = []
    for goal in rt.spec.goals:
        if goal.type != "drawer_open" or goal.object not in rt.objects:
            continue
        for aff in rt.objects[goal.object].of_kind("joint"):
            if aff.joint and aff.data.get("type", "slide") == "slide":
                joint = model.joint(f"{goal.object}/{aff.joint}")
                opening = float(np.clip(goal.min_distance_m, *joint.range))
                states.append(("at the goal opening", {joint.name: opening}))
                break
    return tuple(states)


# ---------------------------------------------------------------- the home configuration

def home_configuration(task, params: dict[str, dict] | None, model) -> HomeConfiguration:
    """The start of `task`'s arm (a Task or its ResolvedTask), checked on `model` (the task's compiled
    scene at qpos0, with the arm, and its tool if it has one): the document's choice, else derived,
    else a safe default."""
    rt = _rt(task)
    check = ClearanceCheck(model, goal_states(rt, None, model))
    solver = _Solver(rt)
    notes: list[str] = []
    stated = rt.spec.robot.home
    if stated is not None and stated.joints_rad is not None:
        q = tuple(float(v) for v in stated.joints_rad)
        near = check.touching(q)
        note = (f"robot.home.joints_rad: the arm starts within {CLEARANCE_M * 100:g} cm of {', '.join(near)}",) if near else ()
        return HomeConfiguration(q, "document", clear=not near, notes=note)
    if stated is not None and stated.tool_pose is not None:
        frame = pose_matrix(stated.tool_pose.pos, stated.tool_pose.quat)
        q, why = solver.solve(frame)
        if q is not None:
            near = check.touching(q)
            if not near:
                return HomeConfiguration(q, "document_pose", "robot.home.tool_pose", frame)
            why = f"the arm would be within {CLEARANCE_M * 100:g} cm of {', '.join(near)}"
        notes.append(f"robot.home.tool_pose: {why}")
    return _derived(rt, check, solver, notes)


def _derived(rt, check: ClearanceCheck, solver: _Solver, notes: list[str]) -> HomeConfiguration:
    groups = _start_groups(rt)
    if not groups:
        notes.append("no goal gives a start point")
    rejected: dict[str, str] = {}
    for group in groups:
        for name, frame in group:
            solutions, why = solver.solve_all(frame)
            q = solutions[0] if solutions else None
            for candidate in solutions:  # the most natural stance that is clear
                near = check.touching(candidate)
                if not near:
                    return HomeConfiguration(candidate, "derived", name, frame, notes=tuple(notes))
                why = why or f"near {', '.join(near)}"
            rejected.setdefault(name.rsplit("+", 1)[0], why)  # the first reason per start point
            if q is None:
                break  # unreachable here: standing further off the same way rarely helps
    notes += [f"{point}: {why}" for point, why in rejected.items()]
    for label, q in DEFAULT_POSES:
        near = check.touching(q)
        if not near:
            return HomeConfiguration(q, "default", label, notes=tuple(notes))
        notes.append(f"default pose {label}: near {', '.join(near)}")
    return HomeConfiguration(DEFAULT_POSES[-1][1], "default", DEFAULT_POSES[-1][0], clear=False, notes=tuple(notes))
