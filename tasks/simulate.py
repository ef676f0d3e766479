"""Headless MuJoCo runs of a compiled task: an idle robot holding its pose, or a scripted virtual
patient moving the tool through the task, with goal progress scored as the run goes.

    for frame in tasks.simulate.frames(scene, seconds=10, mode="scripted", every=25):
        show(frame.time, frame.scores["paint"].details["coverage"])       # the editor's preview
    summary = tasks.simulate.simulate(scene, seconds=2)                    # -> SimulationSummary

The scripted virtual patient works on the task's first goal. The arm starts at the task's home
(`tasks.home`) and moves from there to the script's first pose by a smooth joint-space move within
its speed limits (`JointMove`); every joint target is rate-limited (`Arm.command`), so nothing jumps.
- paint_coverage: up-down strokes of the roller over the paintable face, column by column, pressing
  `PRESS_DEPTH_M` into it (joint targets by IK, through the arm's position actuators);
- drawer_open: the tool goes to the handle, follows it until there, is attached, and pulls along
  the drawer's rail;
- bar_hold: the patient lifts the bar from its lower stop to the goal angle and holds it (a PD torque
  at the bar's hinge, as a hand would);
- gait_steps: the robot holds the harness rope and hoists during the affected leg's swing; the
  patient's toe heights come from a gait model (swing peaks: foot drop 33 mm on the affected side,
  90 mm on the other, thesis ch. 4 Table 4.1 order of magnitude) plus the simulated harness lift;
- crate_transfer: the tool goes to the crate's handle, is attached, and carries it to the destination
  level and back.
"""

from __future__ import annotations

import abc
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from tasks import scoring
from tasks.compile import CompiledScene, activate_attachment, compile_task, support_frames
from tasks.frames import FLIP_ABOUT_X, held_affordance, matrix_to_quat, pose_matrix, tool_point, tool_site
from tasks.document import Task

MODES = ("idle", "scripted")
PRESS_DEPTH_M = 0.01
STROKE_SPEED_M_S = 0.35
WAYPOINT_SPACING_M = 0.02
APPROACH_OFFSET_M = 0.04
FOOT_DROP_CLEARANCE_M = 0.033
HEALTHY_CLEARANCE_M = 0.09
STEP_LENGTH_M = 0.6
SWING_SHARE = 0.4
HOIST_LIFT_M = 0.07  # commanded lift during the affected swing; the rope and harness lag behind it


@dataclass
class Frame:
    """A snapshot every `every` steps: simulated time, steps, goal scores, and the live trackers
    (e.g. `trackers["paint"].grid.painted` is the coverage grid)."""

    step: int
    time: float
    scores: dict[str, scoring.GoalScore]
    trackers: dict
    data: object


@dataclass
class SimulationSummary:
    task: str
    mode: str
    steps: int
    simulated_s: float
    wall_s: float
    goals: dict[str, dict]
    nan: bool
    warnings: list[str] = field(default_factory=list)
    home: dict | None = None  # tasks.home.HomeConfiguration.to_json() of the arm's start (None without a robot)

    @property
    def speed(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")

    def to_json(self) -> dict:
        return {"task": self.task, "mode": self.mode, "steps": self.steps, "simulated_s": round(self.simulated_s, 6),
                "wall_s": round(self.wall_s, 4), "speed": round(self.speed, 3) if self.wall_s > 0 else None,
                "goals": self.goals, "nan": self.nan, "warnings": self.warnings, "home": self.home}


# ---------------------------------------------------------------- goal trackers

class _Tracker(abc.ABC):
    """Follows one goal through a run; each goal type below samples its own signal."""

    def __init__(self, goal: dict):
        self.goal = goal

    @abc.abstractmethod
    def update(self, model, data) -> None:
        """Sample this goal's signal from the current MuJoCo state."""

    @abc.abstractmethod
    def score(self) -> scoring.GoalScore:
        """The goal's progress so far."""


class PaintTracker(_Tracker):
    """Paints the face's occupancy grid where the tool touches it with enough normal force."""

    def __init__(self, goal, scene: CompiledScene, model):
        super().__init__(goal)
        targets = scene.goals[goal["id"]]
        site = model.site(targets.sites[0])
        self.site_id = site.id
        size = _paint_size(scene, goal)
        footprint = _tool_footprint(scene)
        self.grid = scoring.CoverageGrid(size, footprint)
        self.face_geoms = {model.geom(g).id for g in targets.geoms}
        self.tool_geoms = {model.geom(g).id for g in scene.tool_geoms}

    def update(self, model, data) -> None:
        points, forces = scoring.contact_samples(model, data, self.tool_geoms, self.face_geoms)
        if not len(forces):
            return
        frame = np.eye(4)
        frame[:3, :3] = data.site_xmat[self.site_id].reshape(3, 3)
        frame[:3, 3] = data.site_xpos[self.site_id]
        total = forces.sum()
        centre = (points * forces[:, None]).sum(axis=0) / total if total > 0 else points.mean(axis=0)
        self.grid.add(scoring.face_coordinates(centre[None], frame), [total], self.goal["min_force_n"])

    def score(self):
        return scoring._coverage_score(self.grid, self.goal["min_fraction"])


class SeriesTracker(_Tracker):
    """Records one scalar signal per update and scores the whole series with a pure scorer."""

    def __init__(self, goal, read: Callable, score: Callable):
        super().__init__(goal)
        self.read, self._score = read, score
        self.times: list[float] = []
        self.values: list = []

    def update(self, model, data) -> None:
        self.times.append(float(data.time))
        self.values.append(self.read(model, data))

    def score(self):
        return self._score(np.asarray(self.times), np.asarray(self.values))


def _paint_size(scene: CompiledScene, goal: dict) -> tuple[float, float]:
    import assets

    obj = scene.task.object(goal["object"])
    for aff in assets.get(obj["asset"]).affordances(scene.params[goal["object"]]):
        if aff.kind == "paintable" and aff.name == goal["face"]:
            return aff.size[0], aff.size[1]
    raise ValueError(f"goals: no paintable face {goal['face']!r}")


ROLLER_BAND_M = 0.02  # height of the band a roller paints at one instant (its contact patch)


def _tool_footprint(scene: CompiledScene) -> tuple[float, float]:
    import assets

    tool = scene.task.data["robot"]["tool"]
    for aff in assets.get(tool["asset"]).affordances(scene.tool_params):
        if aff.kind == "contact" and aff.size:
            return aff.size[0], ROLLER_BAND_M
    return 0.05, ROLLER_BAND_M


def make_trackers(scene: CompiledScene, model) -> dict[str, _Tracker]:
    trackers = {}
    levels = None
    for goal in scene.task.goals:
        kind, targets = goal["type"], scene.goals[goal["id"]]
        if kind == "paint_coverage":
            trackers[goal["id"]] = PaintTracker(goal, scene, model)
        elif kind == "drawer_open":
            joint = targets.joints[0]
            trackers[goal["id"]] = SeriesTracker(
                goal, lambda m, d, j=joint: scoring.joint_value(m, d, j),
                lambda t, v, g=goal: scoring.drawer_open(v, g["min_distance_m"]))
        elif kind == "bar_hold":
            joint = _hinge(model, targets.joints)
            trackers[goal["id"]] = SeriesTracker(
                goal, lambda m, d, j=joint: scoring.joint_value(m, d, j),
                lambda t, v, g=goal: scoring.bar_hold(t, v, g["angle_rad"], g["tolerance_rad"], g["seconds"]))
        elif kind == "crate_transfer":
            levels = levels or support_frames(scene.task, scene.params)
            lo, hi = (_level_height(levels, goal[k]) for k in ("from_level", "to_level"))
            body = targets.object_body
            trackers[goal["id"]] = SeriesTracker(
                goal, lambda m, d, b=body: scoring.body_height(m, d, b),
                lambda t, v, g=goal, lo=lo, hi=hi: scoring.crate_transfers(t, v, lo, hi, g["repetitions"]))
        elif kind == "gait_steps":
            trackers[goal["id"]] = GaitTracker(goal, scene, model)
    return trackers


def _level_height(levels: dict, name: str) -> float:
    if name in levels:
        return float(levels[name][2, 3])
    return 0.0


def _hinge(model, joints: list[str]) -> str:
    import mujoco

    for j in joints:
        if model.jnt_type[model.joint(j).id] == mujoco.mjtJoint.mjJNT_HINGE:
            return j
    raise ValueError(f"goals: none of {joints} is a hinge")


class GaitTracker(_Tracker):
    """The virtual patient's toe heights: a swing bump per step, the affected foot's peak raised by
    the harness lift (the hoist joint), scored by `scoring.gait_steps`."""

    def __init__(self, goal, scene: CompiledScene, model):
        super().__init__(goal)
        params = scene.params[goal["object"]] if goal.get("object") else {}
        speed = max(params.get("belt_speed_m_per_s", 0.8), 0.05)
        self.period = 2 * STEP_LENGTH_M / speed  # one stride: a step of each foot
        joints = scene.goals[goal["id"]].joints
        self.hoist = joints[0] if joints else None
        self.affected = scene.task.data["patient"]["affected_side"]
        self.heights: list[tuple[float, float]] = []

    def swing_profile(self, t: float, foot: int) -> float:
        """0..1 height shape of a foot's swing at time t (foot 0 swings first, foot 1 half a stride later)."""
        phase = ((t / self.period) + 0.5 * foot) % 1.0
        return math.sin(math.pi * phase / SWING_SHARE) if phase < SWING_SHARE else 0.0

    def update(self, model, data) -> None:
        lift = scoring.joint_value(model, data, self.hoist) if self.hoist else 0.0
        t = float(data.time)
        out = []
        for foot, side in enumerate(("left", "right")):
            peak = FOOT_DROP_CLEARANCE_M + lift if side == self.affected else HEALTHY_CLEARANCE_M
            out.append(peak * self.swing_profile(t, foot))
        self.heights.append(tuple(out))

    def score(self):
        heights = np.asarray(self.heights) if self.heights else np.zeros((0, 2))
        if self.affected in ("left", "right"):  # the goal is the affected foot's clearance
            heights = heights[:, 0 if self.affected == "left" else 1]
        return scoring.gait_steps(heights, self.goal["steps"], self.goal["min_toe_clearance_m"])


# ---------------------------------------------------------------- the arm

class Arm:
    """IK for the arm at its base pose, and the joint/actuator indices of the compiled model."""

    def __init__(self, scene: CompiledScene, model):
        from haptics.robot import SIA5, build_pinocchio

        self.names = list(SIA5.joint_names)
        self.pin = build_pinocchio(SIA5)
        base = scene.task.data["robot"]["base"]
        self.base_inv = np.linalg.inv(pose_matrix(base["pos"], base["quat"]))
        self.qadr = np.array([model.jnt_qposadr[model.joint(f"robot/{n}").id] for n in self.names])
        self.dadr = np.array([model.jnt_dofadr[model.joint(f"robot/{n}").id] for n in self.names])
        self.act = np.array([model.actuator(f"robot/{n}").id for n in self.names])
        self.tcp, _ = tool_point(scene.task)
        self.speed_limits = np.asarray(SIA5.velocity_limits, float)

    def solve(self, tool_world: np.ndarray, q0=None, posture=None):
        """Joint angles putting the tool's working point at `tool_world` (4x4), or None; with
        `posture`, the solution nearest it (see `haptics.robot.inverse_kinematics`)."""
        from haptics.robot import inverse_kinematics

        flange = self.base_inv @ tool_world @ np.linalg.inv(self.tcp)
        fit = inverse_kinematics(self.pin, flange[:3, 3], matrix_to_quat(flange[:3, :3]), q0=q0,
                                 restarts=2 if q0 is not None and posture is None else 8, posture=posture)
        return fit.q if fit.success else None

    def track(self, tool_world: np.ndarray, q_prev: np.ndarray, iterations: int = 30, tol: float = 1e-4,
              fallback: bool = True):
        """Joint angles near `q_prev` for a nearby target: damped least squares on pinocchio's
        Jacobian (much cheaper than a global solve along a dense path); when it does not converge,
        falls back to `solve`, or with `fallback=False` returns its nearest attempt."""
        import pinocchio as pin

        from haptics.robot.kinematics import FLANGE_FRAME

        flange = self.base_inv @ tool_world @ np.linalg.inv(self.tcp)
        data, fid = self._pin_data(), self.pin.getFrameId(FLANGE_FRAME)
        lo, hi = self.pin.lowerPositionLimit, self.pin.upperPositionLimit
        q = np.array(q_prev, dtype=float)
        for _ in range(iterations):
            pin.framesForwardKinematics(self.pin, data, q)
            current = data.oMf[fid]
            err = np.concatenate([flange[:3, 3] - current.translation,
                                  current.rotation @ pin.log3(current.rotation.T @ flange[:3, :3])])
            if np.linalg.norm(err[:3]) < tol and np.linalg.norm(err[3:]) < 10 * tol:
                return q
            jac = pin.computeFrameJacobian(self.pin, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
            q = np.clip(q + dq, lo, hi)
        return self.solve(tool_world, q_prev) if fallback else q

    def _pin_data(self):
        if not hasattr(self, "_data"):
            self._data = self.pin.createData()
        return self._data

    def solve_any_turn(self, tool_world: np.ndarray, q0=None, near=None):
        """As `solve`, letting the tool turn about its approach axis (eighth turns up to 135 deg):
        the first turn that solves, or with `near` (joint angles, e.g. the arm's home) the solution
        of any turn nearest `near`, so the arm gets there with the least motion."""
        found = []
        for k in range(4):
            turn = pose_matrix([0, 0, 0], [math.cos(math.pi * k / 4), 0, 0, math.sin(math.pi * k / 4)])
            q = self.solve(tool_world @ turn, q0, posture=near)
            if q is not None:
                if near is None:
                    return q, turn
                found.append((float(np.linalg.norm(q - near)), k, q, turn))
        if found:
            _, _, q, turn = min(found, key=lambda item: item[:2])
            return q, turn
        return None, np.eye(4)

    def home(self, data) -> np.ndarray:
        """The arm's joint angles in `data` (at the start of a run: the task's home keyframe)."""
        return data.qpos[self.qadr].copy()

    def command(self, model, data, q) -> None:
        """Set the position actuators' targets to `q`, moving each at most its joint's speed limit
        per step from the last targets (a path that asks for more lags behind, never jumps)."""
        previous = data.ctrl[self.act]
        most = self.speed_limits * model.opt.timestep
        data.ctrl[self.act] = previous + np.clip(np.asarray(q) - previous, -most, most)

    def teleport(self, data, q) -> None:
        data.qpos[self.qadr] = q
        data.qvel[self.dadr] = 0.0
        data.ctrl[self.act] = q


APPROACH_SPEED_SHARE = 0.5  # the move from home to a script's first pose peaks at this share of each joint's speed limit
MIN_APPROACH_S = 0.2


class JointMove:
    """A smooth (minimum-jerk) joint-space move from `q_from` to `q_to` starting at time `start`,
    as long as needed for no joint to pass `APPROACH_SPEED_SHARE` of its speed limit."""

    PEAK_OVER_MEAN = 1.875  # a minimum-jerk profile's peak speed over its mean speed

    def __init__(self, q_from, q_to, speed_limits, start: float = 0.0):
        self.q_from, self.q_to = np.asarray(q_from, float), np.asarray(q_to, float)
        delta = np.abs(self.q_to - self.q_from)
        slowest = float(np.max(delta / (APPROACH_SPEED_SHARE * np.asarray(speed_limits, float))))
        self.start = start
        self.duration = max(MIN_APPROACH_S, self.PEAK_OVER_MEAN * slowest)
        self.end = start + self.duration

    def target(self, t: float) -> np.ndarray:
        s = min(max((t - self.start) / self.duration, 0.0), 1.0)
        blend = s ** 3 * (10 - 15 * s + 6 * s * s)
        return self.q_from + blend * (self.q_to - self.q_from)


class JointPath:
    """Joint targets along timed waypoints (linear in joint space between them), solved lazily."""

    def __init__(self, arm: Arm, poses: list[np.ndarray], times: list[float], q_start):
        self.arm, self.poses, self.times = arm, poses, np.asarray(times)
        self.qs = [q_start]

    def target(self, t: float):
        i = int(np.searchsorted(self.times, t, side="right"))
        while len(self.qs) <= min(i, len(self.poses) - 1):
            q = self.arm.track(self.poses[len(self.qs)], self.qs[-1])
            self.qs.append(self.qs[-1] if q is None else q)
        if i >= len(self.poses):
            return self.qs[-1]
        a = (t - self.times[i - 1]) / max(self.times[i] - self.times[i - 1], 1e-9)
        return (1 - a) * self.qs[i - 1] + a * self.qs[i]


def _timed(points: list[np.ndarray], speed: float, start: float = 0.0) -> list[float]:
    times = [start]
    for a, b in zip(points, points[1:]):
        times.append(times[-1] + max(np.linalg.norm(b[:3, 3] - a[:3, 3]) / speed, 1e-3))
    return times


def _densify(frames: list[np.ndarray], spacing: float) -> list[np.ndarray]:
    out = [frames[0]]
    for a, b in zip(frames, frames[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b[:3, 3] - a[:3, 3]) / spacing)))
        for k in range(1, n + 1):
            f = b.copy()
            f[:3, 3] = a[:3, 3] + (b[:3, 3] - a[:3, 3]) * k / n
            out.append(f)
    return out


# ---------------------------------------------------------------- virtual patients

class _Script:
    def start(self, model, data) -> None:
        """Put the scene in the script's initial state."""

    def step(self, model, data) -> None:
        """Set controls/forces before `mj_step`."""


class IdleScript(_Script):
    """The robot holds its initial pose."""


class PaintScript(_Script):
    def __init__(self, scene, model, data, goal):
        self.arm = Arm(scene, model)
        site = model.site(scene.goals[goal["id"]].sites[0]).id
        face = np.eye(4)
        face[:3, :3] = data.site_xmat[site].reshape(3, 3)
        face[:3, 3] = data.site_xpos[site]
        inward = face @ FLIP_ABOUT_X  # x along the width, y down the face, z into it
        width, height = _paint_size(scene, goal)
        fw, _ = _tool_footprint(scene)
        radius = next((a.data.get("radius_m", 0.03) for a in _tool_affordances(scene) if a.kind == "contact"), 0.03)
        us = _columns(width, fw)
        v_lo, v_hi = -height / 2 + ROLLER_BAND_M / 2, height / 2 - ROLLER_BAND_M / 2
        waypoints = []
        for k, u in enumerate(us):
            top_to_bottom = k % 2 == 0
            for v in ((v_hi, v_lo) if top_to_bottom else (v_lo, v_hi)):
                waypoints.append(_offset(inward, u, -v, PRESS_DEPTH_M))
        approach = _offset(inward, us[0], -v_hi, -APPROACH_OFFSET_M)
        self.poses = _densify([approach] + waypoints, WAYPOINT_SPACING_M)
        self.goal = goal

    def start(self, model, data):
        """From home, a smooth joint move to the path's first pose, then the strokes."""
        home = self.arm.home(data)
        q0, turn = self.arm.solve_any_turn(self.poses[0], near=home)
        if q0 is None:
            raise ValueError(f"goals: the start of the painting path on {self.goal['object']!r} is out of the arm's reach")
        poses = [p @ turn for p in self.poses]
        self.q0 = q0
        self.move = JointMove(home, q0, self.arm.speed_limits)
        self.path = JointPath(self.arm, poses, _timed(poses, STROKE_SPEED_M_S, start=self.move.end + 0.1), q0)

    def step(self, model, data):
        t = data.time
        self.arm.command(model, data, self.move.target(t) if t < self.move.end else self.path.target(t))


def _tool_affordances(scene):
    import assets

    tool = scene.task.data["robot"]["tool"]
    return assets.get(tool["asset"]).affordances(scene.tool_params)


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
        self.arm = Arm(scene, model)
        targets = scene.goals[goal["id"]]
        obj = scene.task.object(goal["object"])
        aff = held_affordance(scene.task, goal["object"], scene.params)
        self.held = pose_matrix(obj["pose"]["pos"], obj["pose"]["quat"]) @ pose_matrix(aff.pos, aff.quat)
        self.site = model.site(targets.held_site).id
        self.tcp_site = model.site(tool_site(scene.task)).id
        self.tool_geoms = {model.geom(g).id for g in scene.tool_geoms}
        self.eq_name, self.held_name, self.moves = targets.attach, targets.held_site, moves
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
        root = model.body_rootid[model.site_bodyid[self.site]]
        for g1, g2 in data.contact.geom[:data.ncon]:
            for tool_geom, other in ((g1, g2), (g2, g1)):
                if tool_geom in self.tool_geoms and model.body_rootid[model.geom_bodyid[other]] == root:
                    return True
        return False

    def _held_now(self, data) -> np.ndarray:
        frame = np.eye(4)
        frame[:3, :3] = data.site_xmat[self.site].reshape(3, 3)
        frame[:3, 3] = data.site_xpos[self.site]
        return frame

    def _attach(self, model, data, held_now: np.ndarray) -> None:
        """Hold the site, then follow the moves from here (times counted from now)."""
        activate_attachment(model, data, self.eq_name)
        t0 = float(data.time)
        timeline = self.moves(self.held, t0)
        poses = [held_now @ self.turn] + [f @ self.turn for _, f in timeline]
        times = [t0] + [t for t, _ in timeline]
        dense, dense_t = _densify_timed(poses, times, WAYPOINT_SPACING_M)
        self.path = JointPath(self.arm, dense, dense_t, self.q_cmd)


def _densify_timed(poses: list[np.ndarray], times: list[float], spacing: float):
    """Poses at most `spacing` apart (positions interpolated, orientation of the later pose), with
    their times interpolated alike."""
    dense, dense_t = [poses[0]], [times[0]]
    for (a, ta), (b, tb) in zip(zip(poses, times), zip(poses[1:], times[1:])):
        n = max(1, int(math.ceil(np.linalg.norm(b[:3, 3] - a[:3, 3]) / spacing)))
        for k in range(1, n + 1):
            f = b.copy()
            f[:3, 3] = a[:3, 3] + (b[:3, 3] - a[:3, 3]) * k / n
            dense.append(f)
            dense_t.append(ta + (tb - ta) * k / n)
    return dense, dense_t


def _drawer_moves(scene, goal):
    import assets

    obj = scene.task.object(goal["object"])
    joint = next(a for a in assets.get(obj["asset"]).affordances(scene.params[goal["object"]])
                 if a.kind == "joint" and a.data.get("type", "slide") == "slide")
    axis_item = np.asarray(joint.data.get("axis", (1.0, 0.0, 0.0)), float)
    axis = pose_matrix(obj["pose"]["pos"], obj["pose"]["quat"])[:3, :3] @ axis_item
    travel = min(goal["min_distance_m"] + 0.02, float(joint.data.get("range", (0, goal["min_distance_m"]))[1]))

    def moves(held, t0):  # `held` is the handle with the drawer shut: the pull ends `travel` out from there
        end = held.copy()
        end[:3, 3] = held[:3, 3] + axis * travel
        return [(t0 + travel / 0.15, end)]
    return moves


def _hoist_moves(scene, goal, tracker_period: float, lift_m: float, seconds: float):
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
    levels = support_frames(scene.task, scene.params)
    base = np.asarray(scene.task.data["robot"]["base"]["pos"], float)
    dest = levels.get(goal["to_level"], np.eye(4))
    start_h = _level_height(levels, goal["from_level"])
    obj = scene.task.object(goal["object"])

    def moves(held, t_start):
        lift = held.copy()
        lift[2, 3] += (dest[2, 3] - start_h) + 0.08
        # over the destination, towards the robot's side of it (as the reachability check assumes)
        over = lift.copy()
        towards = base[:2] - dest[:2, 3]
        towards = towards / (np.linalg.norm(towards) or 1.0) * 0.05
        over[:2, 3] = held[:2, 3] + (dest[:2, 3] + towards - np.asarray(obj["pose"]["pos"][:2]))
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

    def __init__(self, scene, model, goal):
        joint = model.joint(_hinge(model, scene.goals[goal["id"]].joints))
        self.qadr, self.dadr = model.jnt_qposadr[joint.id], model.jnt_dofadr[joint.id]
        self.start_angle = float(joint.range[1]) * 0.8
        self.goal = goal["angle_rad"]

    def start(self, model, data):
        data.qpos[self.qadr] = self.start_angle

    def step(self, model, data):
        ramp = min(1.0, data.time / 1.0)
        ref = self.start_angle + (self.goal - self.start_angle) * ramp
        q, qd = data.qpos[self.qadr], data.qvel[self.dadr]
        data.qfrc_applied[self.dadr] = self.KP * (ref - q) - self.KD * qd + data.qfrc_bias[self.dadr]


def make_script(scene: CompiledScene, model, data, mode: str, seconds: float) -> _Script:
    if mode == "idle" or not scene.task.goals or not scene.has_robot:
        return IdleScript()
    goal = scene.task.goals[0]
    kind = goal["type"]
    if kind == "paint_coverage":
        return PaintScript(scene, model, data, goal)
    if kind == "drawer_open" and scene.goals[goal["id"]].attach:
        return HoldAndMoveScript(scene, model, data, goal, _drawer_moves(scene, goal))
    if kind == "bar_hold":
        return BarPatientScript(scene, model, goal)
    if kind == "gait_steps" and scene.goals[goal["id"]].attach:
        period = GaitTracker(goal, scene, model).period
        return HoldAndMoveScript(scene, model, data, goal, _hoist_moves(scene, goal, period, HOIST_LIFT_M, seconds))
    if kind == "crate_transfer" and scene.goals[goal["id"]].attach:
        return HoldAndMoveScript(scene, model, data, goal, _crate_moves(scene, goal, seconds))
    return IdleScript()


# ---------------------------------------------------------------- running

def frames(scene: CompiledScene | Task, seconds: float, mode: str = "scripted", every: int = 50,
           sample_every: int = 5) -> Iterator[Frame]:
    """Step the scene for `seconds` of simulated time, yielding a `Frame` every `every` steps (and at
    the end). Goal signals are sampled every `sample_every` steps (paint contacts every step).
    Stops early (final frame) if the state becomes non-finite."""
    import mujoco

    if isinstance(scene, Task):
        scene = compile_task(scene)
    if mode not in MODES:
        raise ValueError(f"mode: must be one of {', '.join(MODES)}")
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and 0 < seconds <= 3600):
        raise ValueError("seconds: must be a number between 0 and 3600")
    model = scene.model
    data = scene.make_data()
    script = make_script(scene, model, data, mode, seconds)
    script.start(model, data)
    mujoco.mj_forward(model, data)
    trackers = make_trackers(scene, model)
    n_steps = int(round(seconds / model.opt.timestep))
    step = 0
    while step < n_steps:
        script.step(model, data)
        mujoco.mj_step(model, data)
        step += 1
        for tracker in trackers.values():
            if isinstance(tracker, PaintTracker) or step % sample_every == 0:
                tracker.update(model, data)
        finite = step % every != 0 or (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
        if not finite:
            yield Frame(step, float(data.time), {k: t.score() for k, t in trackers.items()}, trackers, data)
            return
        if step % every == 0 or step == n_steps:
            yield Frame(step, float(data.time), {k: t.score() for k, t in trackers.items()}, trackers, data)


def simulate(scene: CompiledScene | Task, seconds: float, mode: str = "scripted",
             callback: Callable[[Frame], None] | None = None, every: int = 50) -> SimulationSummary:
    """Run `frames` to the end and summarise: steps, simulated and wall time, goal progress, NaN check."""
    if isinstance(scene, Task):
        scene = compile_task(scene)
    started = time.perf_counter()
    last = None
    for last in frames(scene, seconds, mode, every):
        if callback is not None:
            callback(last)
    wall = time.perf_counter() - started
    data = last.data
    finite = bool(np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
    goals = {}
    for goal in scene.task.goals:
        score = last.scores[goal["id"]]
        scored = score.to_json()
        goals[goal["id"]] = {"type": goal["type"], **scored, "summary": scoring.describe(goal, scored)}
    warnings = _warnings(scene.model, data)
    if scene.home is not None and scene.home.fallback:
        warnings.append(f"home: {scene.home.source} start ({scene.home.reason})")
    import mujoco

    # MuJoCo resets a diverging state itself (warning BADQACC): that counts as a NaN too
    diverged = data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number > 0
    return SimulationSummary(scene.task.name, mode, last.step, last.time, wall, goals, not finite or diverged,
                             warnings, scene.home.to_json() if scene.home is not None else None)


def _warnings(model, data) -> list[str]:
    import mujoco

    out = []
    for name, kind in mujoco.mjtWarning.__members__.items():
        if name == "mjNWARNING":
            continue
        count = data.warning[int(kind)].number
        if count:
            out.append(f"{name[7:].lower()}: {count}")
    return out
