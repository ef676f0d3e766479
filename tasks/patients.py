"""Virtual patients for headless runs (small on purpose: the patient-session runtime brings
physics-driven ones). The scripted patient works on the task's first goal, by its type (`SCRIPTS`):

- paint_coverage: up-down strokes of the roller over the paintable face, column by column, pressing
  `PRESS_DEPTH_M` into it (joint targets by IK, through the arm's position actuators);
- drawer_open: the tool goes to the handle, follows it until there, is attached, and pulls along
  the drawer's rail;
- bar_hold: the patient lifts the bar from its lower stop to the goal angle and holds it (a PD torque
  at the bar's hinge, as a hand would);
- gait_steps: the robot holds the harness rope and hoists during the affected leg's swing; the
  patient's toe heights come from a gait model (`GaitModel`: swing peaks: foot drop 33 mm on the
  affected side, 90 mm on the other, thesis ch. 4 Table 4.1 order of magnitude) plus the harness lift;
- crate_transfer: the tool goes to the crate's handle, is attached, and carries it to the destination
  level and back.
The arm starts at the task's home (`tasks.home`) and moves from there to the script's first pose by a
smooth joint-space move within its speed limits (`JointMove`); every joint target is rate-limited.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from tasks.arm import WAYPOINT_SPACING_M, Arm, JointMove, JointPath, densify, densify_timed, timed
from tasks.compile import activate_attachment
from tasks.frames import FLIP_ABOUT_X
from tasks.goals.bar_hold import hinge_joint
from tasks.goals.paint_coverage import ROLLER_BAND_M, face_size, roller_footprint

PRESS_DEPTH_M = 0.01
STROKE_SPEED_M_S = 0.35
APPROACH_OFFSET_M = 0.04
FOOT_DROP_CLEARANCE_M = 0.033
HEALTHY_CLEARANCE_M = 0.09
STEP_LENGTH_M = 0.6
SWING_SHARE = 0.4
HOIST_LIFT_M = 0.07  # commanded lift during the affected swing; the rope and harness lag behind it


class _Script:
    def start(self, model, data) -> None:
        """Put the scene in the script's initial state."""

    def step(self, model, data) -> None:
        """Set controls/forces before `mj_step`."""


class IdleScript(_Script):
    """The robot holds its initial pose."""


class PaintScript(_Script):
    """Up-down strokes of the roller over the paintable face, column by column, pressing
    `PRESS_DEPTH_M` into it (joint targets by IK, through the arm's position actuators)."""

    def __init__(self, scene, model, data, goal):
        self.arm = Arm(scene)
        site = scene.goals[goal.id].site_ids[0]
        face = np.eye(4)
        face[:3, :3] = data.site_xmat[site].reshape(3, 3)
        face[:3, 3] = data.site_xpos[site]
        inward = face @ FLIP_ABOUT_X  # x along the width, y down the face, z into it
        width, height = face_size(scene.resolved, goal)
        fw, _ = roller_footprint(scene.resolved)
        us = _columns(width, fw)
        v_lo, v_hi = -height / 2 + ROLLER_BAND_M / 2, height / 2 - ROLLER_BAND_M / 2
        waypoints = []
        for k, u in enumerate(us):
            top_to_bottom = k % 2 == 0
            for v in ((v_hi, v_lo) if top_to_bottom else (v_lo, v_hi)):
                waypoints.append(_offset(inward, u, -v, PRESS_DEPTH_M))
        approach = _offset(inward, us[0], -v_hi, -APPROACH_OFFSET_M)
        self.poses = densify([approach] + waypoints, WAYPOINT_SPACING_M)
        self.goal = goal

    def start(self, model, data):
        """From home, a smooth joint move to the path's first pose, then the strokes."""
        home = self.arm.home(data)
        q0, turn = self.arm.solve_any_turn(self.poses[0], near=home)
        if q0 is None:
            raise ValueError(f"goals: the start of the painting path on {self.goal.object!r} is out of the arm's reach")
        poses = [p @ turn for p in self.poses]
        self.q0 = q0
        self.move = JointMove(home, q0, self.arm.speed_limits)
        self.path = JointPath(self.arm, poses, timed(poses, STROKE_SPEED_M_S, start=self.move.end + 0.1), q0)

    def step(self, model, data):
        t = data.time
        self.arm.command(model, data, self.move.target(t) if t < self.move.end else self.path.target(t))


def _columns(width: float, footprint_w: float) -> list[float]:
    """Stroke positions across the width so that footprints overlap by a fifth and reach both edges."""
    half = max(width / 2 - footprint_w / 2, 0.0)
    n = max(1, int(math.ceil(2 * half / (0.8 * footprint_w))) + 1) if half > 0 else 1
    return [0.0] if n == 1 else list(np.linspace(-half, half, n))


def _offset(frame: np.ndarray, x: float, y: float, z: float) -> np.ndarray:
    out = frame.copy()
    out[:3, 3] = frame[:3, :3] @ np.array([x, y, z]) + frame[:3, 3]
    return out


CATCH_S = 0.3  # after the move from home: the tool follows the held site (which may have moved) this long before holding it
ATTACH_GAP_M = 0.02  # ... and holds it only when its working point is this near the site (or the tool touches it)
MAX_CATCH_STEP_RAD = 0.2  # a tracking step that asks for more is a jump to another IK branch: ignored


class HoldAndMoveScript(_Script):
    """From home, a smooth joint move to the held site; the tool then follows the site for `CATCH_S`
    (a drawer may have moved meanwhile), is attached, and follows `moves(held, t0)`: (time, tool
    frame) pairs after t0, the time of the attachment; `held` is the held site as placed."""

    def __init__(self, scene, model, data, goal,
                 moves: Callable[[np.ndarray, float], list[tuple[float, np.ndarray]]]):
        self.arm = Arm(scene)
        targets = scene.goals[goal.id]
        rt = scene.resolved
        self.held = rt.objects[goal.object].frame(rt.held_affordance(goal.object))
        self.site, self.tcp_site = targets.held_site_id, scene.ids.tcp_site
        self.tool_geoms = np.zeros(model.ngeom, bool)
        self.tool_geoms[scene.ids.tool_geoms] = True
        self.held_root = model.body_rootid[model.site_bodyid[self.site]]
        self.eq, self.held_name, self.moves = targets.attach_id, targets.held_site, moves
        self.path = None

    def start(self, model, data):
        home = self.arm.home(data)
        q0, self.turn = self.arm.solve_any_turn(self.held, near=home)
        if q0 is None:
            raise ValueError(f"goals: {self.held_name!r} is out of the arm's reach")
        self.q0 = q0
        self.move = JointMove(home, q0, self.arm.speed_limits)
        self.q_cmd = q0

    def step(self, model, data):
        t = data.time
        if t < self.move.end:
            self.arm.command(model, data, self.move.target(t))
            return
        if self.path is None:
            held_now = self._held_now(data)
            q = self.arm.track(held_now @ self.turn, self.q_cmd, fallback=False)
            if q is not None and np.linalg.norm(q - self.q_cmd) < MAX_CATCH_STEP_RAD:  # no leap to another solution
                self.q_cmd = q
            gap = float(np.linalg.norm(data.site_xpos[self.tcp_site] - held_now[:3, 3]))
            # hold it only once there: the working point near the site, or the tool touching the object
            if t >= self.move.end + CATCH_S and (gap < ATTACH_GAP_M or self._touching(model, data)):
                self._attach(model, data, held_now)
            self.arm.command(model, data, self.q_cmd)
            return
        self.arm.command(model, data, self.path.target(t))

    def _touching(self, model, data) -> bool:
        """Whether a tool geom is in contact with the held object."""
        geom = data.contact.geom[:data.ncon]
        on_held = model.body_rootid[model.geom_bodyid[geom]] == self.held_root
        return bool(np.any((self.tool_geoms[geom[:, 0]] & on_held[:, 1]) | (self.tool_geoms[geom[:, 1]] & on_held[:, 0])))

    def _held_now(self, data) -> np.ndarray:
        frame = np.eye(4)
        frame[:3, :3] = data.site_xmat[self.site].reshape(3, 3)
        frame[:3, 3] = data.site_xpos[self.site]
        return frame

    def _attach(self, model, data, held_now: np.ndarray) -> None:
        """Hold the site, then follow the moves from here (times counted from now)."""
        activate_attachment(model, data, self.eq)
        t0 = float(data.time)
        timeline = self.moves(self.held, t0)
        poses = [held_now @ self.turn] + [f @ self.turn for _, f in timeline]
        times = [t0] + [t for t, _ in timeline]
        dense, dense_t = densify_timed(poses, times, WAYPOINT_SPACING_M)
        self.path = JointPath(self.arm, dense, dense_t, self.q_cmd)


def _drawer_moves(scene, goal, seconds: float):
    obj = scene.resolved.objects[goal.object]
    joint = next(a for a in obj.of_kind("joint") if a.data.get("type", "slide") == "slide")
    axis = obj.world[:3, :3] @ np.asarray(joint.data.get("axis", (1.0, 0.0, 0.0)), float)
    travel = min(goal.min_distance_m + 0.02, float(joint.data.get("range", (0, goal.min_distance_m))[1]))

    def moves(held, t0):  # `held` is the handle with the drawer shut: the pull ends `travel` out from there
        end = held.copy()
        end[:3, 3] = held[:3, 3] + axis * travel
        return [(t0 + travel / 0.15, end)]
    return moves


def _hoist_moves(scene, goal, seconds: float, lift_m: float = HOIST_LIFT_M):
    tracker_period = GaitModel(scene).period

    def moves(held, t0):
        # lifts in step with the gait (strides from t = 0.2 s), from the first stride after t0
        t = 0.2 + tracker_period * max(0, math.ceil((t0 - 0.2) / tracker_period))
        out = [(t, held)] if t > t0 else []
        while t < seconds + tracker_period:
            for frac, height in ((0.0, 0.0), (0.2, lift_m), (0.4, 0.0), (1.0, 0.0)):
                f = held.copy()
                f[2, 3] += height
                out.append((t + frac * tracker_period, f))
            t += tracker_period
        return out
    return moves


def _crate_moves(scene, goal, seconds: float):
    rt = scene.resolved
    base = rt.base[:3, 3]
    dest = rt.support_frames.get(goal.to_level, np.eye(4))
    start_h = rt.level_height(goal.from_level)
    obj_pos = np.asarray(rt.objects[goal.object].spec.pose.pos[:2], float)

    def moves(held, t_start):
        lift = held.copy()
        lift[2, 3] += (dest[2, 3] - start_h) + 0.08
        # over the destination, towards the robot's side of it (as the reachability check assumes)
        over = lift.copy()
        towards = base[:2] - dest[:2, 3]
        towards = towards / (np.linalg.norm(towards) or 1.0) * 0.05
        over[:2, 3] = held[:2, 3] + (dest[:2, 3] + towards - obj_pos)
        down = over.copy()
        down[2, 3] -= 0.08
        # lift, carry over, set down and rest, then back to the start level and rest
        cycle = [(1.5, lift), (3.0, over), (3.8, down), (4.6, down), (5.4, over), (6.9, lift), (7.9, held),
                 (8.7, held)]
        out, t0 = [(t_start + 0.5, held)], t_start + 0.5  # resting on the start level first
        while t0 < seconds:
            out += [(t0 + dt, f) for dt, f in cycle]
            t0 += cycle[-1][0]
        return out
    return moves


class BarPatientScript(_Script):
    """The patient's hand lifts the bar from its lower stop to the goal angle (a PD torque at the
    hinge, reference ramped over a second) and holds it; the robot holds its pose."""

    KP, KD = 60.0, 6.0

    def __init__(self, scene, model, data, goal):
        joint = hinge_joint(scene, goal)
        self.qadr, self.dadr = model.jnt_qposadr[joint], model.jnt_dofadr[joint]
        self.start_angle = float(model.jnt_range[joint][1]) * 0.8
        self.goal = goal.angle_rad

    def start(self, model, data):
        data.qpos[self.qadr] = self.start_angle

    def step(self, model, data):
        ramp = min(1.0, data.time / 1.0)
        ref = self.start_angle + (self.goal - self.start_angle) * ramp
        q, qd = data.qpos[self.qadr], data.qvel[self.dadr]
        data.qfrc_applied[self.dadr] = self.KP * (ref - q) - self.KD * qd + data.qfrc_bias[self.dadr]


def _held(script_moves):
    """A virtual patient that holds the goal's object (when the scene attaches it) and moves it."""
    def make(scene, model, data, goal, seconds):
        if not scene.goals[goal.id].attach:
            return IdleScript()
        return HoldAndMoveScript(scene, model, data, goal, script_moves(scene, goal, seconds))
    return make


# goal type -> the scripted virtual patient of a task whose first goal it is (others: idle)
SCRIPTS: dict[str, Callable] = {
    "paint_coverage": lambda scene, model, data, goal, seconds: PaintScript(scene, model, data, goal),
    "drawer_open": _held(_drawer_moves),
    "bar_hold": lambda scene, model, data, goal, seconds: BarPatientScript(scene, model, data, goal),
    "gait_steps": _held(_hoist_moves),
    "crate_transfer": _held(_crate_moves),
}


def make_script(scene, model, data, mode: str, seconds: float) -> _Script:
    """The virtual patient of a run: idle, or the script of the task's first goal's type."""
    goals = scene.spec.goals
    if mode == "idle" or not goals or not scene.has_robot or goals[0].type not in SCRIPTS:
        return IdleScript()
    return SCRIPTS[goals[0].type](scene, model, data, goals[0], seconds)


class GaitModel:
    """The virtual patient's legs on the treadmill: a swing bump per step (foot 0 = left swings
    first, the right half a stride later; `SWING_SHARE` of a stride in swing), the affected foot's
    peak raised by the harness lift (the hoist joint). `fill` writes the toe heights into a
    `GoalState` for the gait goal's tracker."""

    def __init__(self, scene, goal=None):
        goal = goal or next(g for g in scene.spec.goals if g.type == "gait_steps")
        params = scene.params[goal.object] if goal.object else {}
        speed = max(params.get("belt_speed_m_per_s", 0.8), 0.05)
        self.period = 2 * STEP_LENGTH_M / speed  # one stride: a step of each foot
        joints = scene.goals[goal.id].joint_qpos
        self.hoist = int(joints[0]) if len(joints) else -1
        self.affected = scene.spec.patient.affected_side

    def swing_profile(self, t: float, foot: int) -> float:
        """0..1 height shape of a foot's swing at time t."""
        phase = ((t / self.period) + 0.5 * foot) % 1.0
        return math.sin(math.pi * phase / SWING_SHARE) if phase < SWING_SHARE else 0.0

    def fill(self, state, t: float) -> None:
        lift = float(state.data.qpos[self.hoist]) if self.hoist >= 0 else 0.0
        for foot, side in enumerate(("left", "right")):
            peak = FOOT_DROP_CLEARANCE_M + lift if side == self.affected else HEALTHY_CLEARANCE_M
            state.toe_heights_m[foot] = peak * self.swing_profile(t, foot)


def measurements(scene) -> list:
    """What the virtual patient measures for the trackers each sample (`fill(state, t)`): the gait
    model's toe heights on a task with a gait goal."""
    return [GaitModel(scene, g) for g in scene.spec.goals if g.type == "gait_steps"][:1]
