"""The virtual task a session renders, one scenario per goal type: the contact elements the robot
renders at the tool (surfaces, rails, loads), the goal's live progress read from their state, and
what a virtual patient and therapist do in it.

Everything is in the robot's base frame (the frame of the driver's state), SI units. A scenario
is built from a `Place`: the compiled scene's initial state and where the tool starts.
Progress comes only from the elements' physics: the coverage a roller pressed, the drawer's
opening, the crate's resting level, the bar's angle, the harness's lift.
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np

from haptics.contact import ContactMaterial, Coupling, OneDofParams, PrismaticObject, SurfaceContact, \
    surfaces_from_model
from haptics.task_loads import CarriedLoad, Latch, Support, TiltingBar
from tasks import scoring

from .body import minimum_jerk
from .humans import Abilities, Hand, Reach, Waypoint, swing_profile, timing_error
from .telerobot import SlavePort


@dataclass
class Place:
    """Where a session happens: the compiled scene at its initial state (`data`), the base pose,
    the tool point's start (base frame), the haptic period and the admittance's damping."""

    scene: object
    data: object
    base_pos: np.ndarray
    base_rot: np.ndarray
    tool_start: np.ndarray
    dt: float
    seed: int = 0

    def to_base(self, p_world) -> np.ndarray:
        return self.base_rot.T @ (np.asarray(p_world, dtype=float) - self.base_pos)

    def dir_to_base(self, d_world) -> np.ndarray:
        return self.base_rot.T @ np.asarray(d_world, dtype=float)

    def site(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """A site's position and rotation (3x3) in the base frame."""
        sid = self.scene.model.site(name).id
        return self.to_base(self.data.site_xpos[sid]), self.base_rot.T @ self.data.site_xmat[sid].reshape(3, 3)

    def params(self, object_id: str) -> dict:
        return self.scene.params[object_id]

    def affected(self) -> bool:
        patient = self.scene.spec.patient
        return patient.affected_side != "none" and patient.affected_side == patient.handedness


class Scenario(abc.ABC):
    """One goal in a session. Subclasses set `elements` (contact elements for the renderer) and
    `held_site` (a site the tool should hold from the start, or None) and implement the goal."""

    held_site: str | None = None
    # whether the object at `held_site` is coupled to the tool from the first tick (a drawer's
    # handle, a harness rope), rather than latched once the tool gets there (a crate's handle)
    coupled_from_start = True
    assist_kind = "force"  # what a learnt model drives: "force" at the handle, or "pivot" (bar)

    def __init__(self, goal: dict, place: Place):
        self.goal, self.place, self.dt = goal, place, place.dt
        self.elements: list = []
        self.rng = np.random.default_rng(place.seed)

    # --- the humans: force (3,) on the handle, base frame -----------------------------------
    @abc.abstractmethod
    def patient_force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The virtual patient's force (N, base frame) on the handle at time t, tool at x moving at v."""

    def therapist_force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.zeros(3)

    def experimenter_force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        """A third person's force on the handle outside `demonstrate` (recorded as the therapist's;
        none unless a protocol sets one up, e.g. `DrawerScenario.pull_and_release`)."""
        return _NO_FORCE

    def before_tick(self, t: float, x: np.ndarray, v: np.ndarray, therapist: bool) -> None:
        """Anything the scenario moves itself before the physics tick (the bar's far end)."""

    def therapist_position(self) -> np.ndarray:
        return np.zeros(3)

    def therapist_parts(self) -> tuple:
        """`therapist_position()` as arrays the scenario holds, for the recording's compiled row
        (`_kernels.pack_row`) without a new array per tick: (at, along, s), the point being
        at + along * s[0] (a handle on its rail) where along has 3 values, else at itself."""
        if type(self).therapist_position is Scenario.therapist_position:
            return _NO_FORCE, _NONE, _NONE  # np.zeros(3)'s values
        return self.therapist_position(), _NONE, _NONE

    def slave_port(self):
        """The slave side of a telerobotic demonstration (`studio.session.telerobot.SlavePort`),
        or None where the task has none."""
        return None

    # --- the goal: the registry's tracker on the scene, with the virtual objects mirrored into it
    tracker = None  # a `tasks.goals.Tracker`, or None where the scenario scores the goal itself

    def mirror(self, data, state) -> None:
        """Write the virtual objects' state into the scene's `data` (and `state`) for the tracker."""

    _mirror_data = _mirror_qpos = None

    def _qpos_of(self, data):
        """data.qpos, its view kept per data (MjData makes a new one at every read)."""
        if data is not self._mirror_data:
            self._mirror_data, self._mirror_qpos = data, data.qpos
        return self._mirror_qpos

    def update(self, t: float, state=None) -> None:
        if self.tracker is not None and state is not None:
            self.tracker.update(state, t)

    def score(self) -> scoring.GoalScore:
        return self.tracker.score()


_NO_FORCE = np.zeros(3)
_NO_FORCE.flags.writeable = False
_NONE = np.zeros(0)  # no values (left writeable: nothing can be written, and numba takes it faster)
_STILL = _NO_FORCE  # a zero reference velocity (the hand's step takes read-only vectors as they are)


def _qpos(scene, joint: str) -> int:
    return int(scene.model.jnt_qposadr[scene.model.joint(joint).id])


def _abilities(place: Place, **kw) -> Abilities:
    return Abilities(affected=place.affected(), **kw)


# ------------------------------------------------------------------------ painting

ROLLER_BAND_M = 0.02  # height of the band a roller paints at one instant
PRESS_DEPTH_M = 0.02  # how far behind the face the hand aims, so its stiffness presses


class PaintScenario(Scenario):
    """Up-down strokes over the paintable face, column by column; a touch paints the roller's
    footprint where the rendered normal force reaches the goal's minimum. It scores itself: the
    registry's paint tracker reads MuJoCo contacts, and here the wall is rendered, not simulated."""

    scores_itself = True
    reads_kinematics = False  # its rendered contacts (`update`), not the scene's kinematics
    free_rotation_flange = (1.0, 0.0, 0.0)  # the roller's spin axis: turning about it changes nothing

    def __init__(self, goal, place: Place, tool_radius: float, roller_width: float, friction: float):
        super().__init__(goal, place)
        scene = place.scene
        targets = scene.goals[goal["id"]]
        self.face_pos, rot = place.site(targets.sites[0])
        self.u, self.v, self.normal = rot[:, 0], rot[:, 1], rot[:, 2]
        if float((place.tool_start - self.face_pos) @ self.normal) < 0:
            self.normal = -self.normal
        size = _paint_size(scene, goal)
        self.grid = scoring.CoverageGrid(size, (roller_width, ROLLER_BAND_M))
        stiffness = place.params(goal["object"]).get("stiffness_n_per_m", 3000.0)
        material = ContactMaterial(stiffness_n_per_m=stiffness, damping_n_s_per_m=5.0, static_friction=friction,
                                   rolling_resistance=0.02)
        faces = set(targets.geoms)  # the paintable face's geoms: the rest of the item is out of the roller's way
        surfaces = [s for s in surfaces_from_model(scene.model, place.data, prefix=f"{goal['object']}/",
                                                   frame_body="robot/base") if s.name in faces]
        self.elements = [SurfaceContact(s, material, tool_radius) for s in surfaces]
        self.radius = tool_radius
        self.hand = Hand(_abilities(place), stiffness_n_per_m=300.0, damping_n_s_per_m=20.0, seed=place.seed)
        self.plan = Reach(place.tool_start, self._strokes(size, roller_width), _abilities(place).speed,
                          start_time=0.3, repeat=True, loop_from=2)

    def _strokes(self, size, roller_width) -> list[Waypoint]:
        width, height = size
        half = max(width / 2 - roller_width / 2, 0.0)
        n = max(1, int(math.ceil(2 * half / (0.8 * roller_width))) + 1)
        columns = np.linspace(-half, half, n) if n > 1 else [0.0]
        top, bottom = height / 2 - ROLLER_BAND_M, -height / 2 + ROLLER_BAND_M
        on_face = lambda u, v, depth: self.face_pos + u * self.u + v * self.v + self.normal * (self.radius - depth)
        press = -self.normal * 2.0  # a little feedforward into the wall
        out = [Waypoint(on_face(columns[0], top, -0.05), 0.2), Waypoint(on_face(columns[0], top, PRESS_DEPTH_M), 0.2, press)]
        for k, u in enumerate(columns):
            ends = (top, bottom) if k % 2 == 0 else (bottom, top)
            out += [Waypoint(on_face(u, ends[0], PRESS_DEPTH_M), 0.1, press),
                    Waypoint(on_face(u, ends[1], PRESS_DEPTH_M), 0.1, press)]
        return out

    def patient_force(self, t, x, v):
        ref, ref_v, press = self.plan.reference(t)
        return self.hand.step(self.dt, x, v, ref, ref_v, press)

    def update(self, t, state=None):
        # float math, the numpy form's operations in its order (np.linalg.norm of a 3-vector is the
        # square root of its in-order dot product)
        for el in self.elements:
            if not el.in_contact:
                continue
            f0, f1, f2 = el.force.tolist()
            if math.sqrt(f0 * f0 + f1 * f1 + f2 * f2) >= self.goal["min_force_n"]:  # pressing hard enough
                (p0, p1, p2), (n0, n1, n2), (c0, c1, c2) = el.proxy.tolist(), el.normal.tolist(), self.face_pos.tolist()
                r = self.radius
                d0, d1, d2 = p0 - n0 * r - c0, p1 - n1 * r - c1, p2 - n2 * r - c2
                (u0, u1, u2), (v0, v1, v2) = self.u.tolist(), self.v.tolist()
                self.grid.paint(d0 * u0 + d1 * u1 + d2 * u2, d0 * v0 + d1 * v1 + d2 * v2)  # = grid.add of one sample

    def score(self):
        painted = self.grid.painted  # its fraction (CoverageGrid.fraction, the mean of the cells) as a count:
        fraction = np.count_nonzero(painted) / painted.size  # the same float, without averaging the grid
        target = self.goal["min_fraction"]
        progress = 1.0 if target <= 0 else min(1.0, fraction / target)
        return scoring.GoalScore(progress, fraction >= target, {"coverage": fraction})


def _paint_size(scene, goal) -> tuple[float, float]:
    import assets

    obj = scene.task.object(goal["object"])
    for aff in assets.get(obj["asset"]).affordances(scene.params[goal["object"]]):
        if aff.kind == "paintable" and aff.name == goal["face"]:
            return float(aff.size[0]), float(aff.size[1])
    raise ValueError(f"goals[{goal['id']}].face: no paintable face {goal['face']!r} on {goal['object']!r}")


# ------------------------------------------------------------------------ drawer (ch. 5)

# the pull-and-release hand pulls so that its force and the patient's stay under the arm's 100 N force limit
EXPERIMENTER_PULL_N = 92.0


class DrawerScenario(Scenario):
    """The drawer held at its handle from the start. The ch. 5 patient is spring-like: a spring
    pulling the handle open that relaxes before the drawer is fully open (the drawer's
    patient_spring_*; a default weak spring when the drawer has none). The therapist pulls along a
    minimum-jerk opening with a timing error and noise (kinesthetic teaching). `pull_and_release`
    adds an experimenter who pulls the drawer fully open and lets go (ch. 5's unassisted protocol)."""

    def __init__(self, goal, place: Place):
        super().__init__(goal, place)
        p = place.params(goal["object"])
        self.held_site = place.scene.goals[goal["id"]].held_site
        self.handle, rot = place.site(self.held_site)
        obj = place.scene.task.object(goal["object"])
        from haptics.robot.rotations import quat_to_matrix

        self.axis = place.dir_to_base(quat_to_matrix(obj["pose"]["quat"]) @ np.array([1.0, 0.0, 0.0]))
        self.drawer = PrismaticObject(self.handle, self.axis, OneDofParams(
            mass=p["drawer_mass_kg"] + p["load_mass_kg"], stiffness=p["return_spring_n_per_m"],
            rest=-p["return_spring_preload_m"] if p["return_spring_preload_m"] else 0.0,
            damping=p["damping_n_s_per_m"], static_friction=p["rail_friction_n"], lower=0.0, upper=p["travel_m"]),
            Coupling(3000.0, 20.0), dt=place.dt, name="drawer")
        self.elements = [self.drawer]
        self.travel = float(p["travel_m"])
        spring = p["patient_spring_n_per_m"] or 100.0
        self.patient_rest = p["patient_spring_rest_m"]
        self.hand = Hand(_abilities(place), stiffness_n_per_m=600.0, damping_n_s_per_m=40.0, axis=self.axis,
                         axial_stiffness=spring, axial_damping=5.0, seed=place.seed)
        self.therapist = Hand(Abilities(max_force_n=60.0, noise_n=1.0), stiffness_n_per_m=0.0, damping_n_s_per_m=0.0,
                              axis=self.axis, axial_stiffness=400.0, axial_damping=30.0, seed=place.seed + 1)
        travel = min(p["travel_m"], goal["min_distance_m"] + 0.03)
        delay = 0.5 + timing_error(self.rng, 0.3)
        self.therapist_plan = Reach(self.handle, [Waypoint(self.handle + self.axis * travel, 1e9)],
                                    speed_m_s=0.012 * (1.0 + 0.1 * self.rng.normal()), start_time=delay)
        self.slide_qpos = _qpos(place.scene, place.scene.goals[goal["id"]].joints[0])
        self.pull = None  # (grip time, hold time, opening to reach) of `pull_and_release`, or None
        self.released_at: float | None = None

    def pull_and_release(self, grip_s: float, hold_s: float = 0.5, full_share: float = 0.96) -> None:
        """Thesis 5.3.1's extra unassisted data: at `grip_s` (once the patient's spring has settled) an
        experimenter's hand pulls the drawer to `full_share` of its travel, holds it `hold_s` and lets
        go, so the drawer returns against the patient to equilibrium; `released_at` is then set."""
        self.pull = (float(grip_s), float(hold_s), full_share * self.travel)
        self.experimenter = Hand(Abilities(max_force_n=2 * EXPERIMENTER_PULL_N, fatigue_per_min=0.0, noise_n=0.5),
                                 stiffness_n_per_m=0.0, damping_n_s_per_m=0.0, axis=self.axis,
                                 axial_stiffness=2000.0, axial_damping=0.0, seed=self.place.seed + 2)
        self._full_at = None

    def experimenter_force(self, t, x, v):
        if self.pull is None or t < self.pull[0] or self.released_at is not None:
            return _NO_FORCE
        grip_s, hold_s, full = self.pull
        if self._full_at is None and self.opening() >= full:
            self._full_at = t
        if self._full_at is not None and t >= self._full_at + hold_s:
            self.released_at = t
            return _NO_FORCE
        beyond = self.handle + self.axis * (self.travel + 0.05)  # pulls into the end stop
        pull = float(self.experimenter.step(self.dt, x, v, beyond, np.zeros(3)) @ self.axis)
        return self.axis * min(max(0.0, pull), EXPERIMENTER_PULL_N - float(self.hand.force @ self.axis))

    def opening(self) -> float:
        return float(self.drawer.dynamics.s)

    def patient_force(self, t, x, v):
        # the spring pulls open until it relaxes at `patient_rest`; across the rail the hand holds the line
        # (float math, the numpy form's operations in its order: each numpy call costs more than a 3-vector's arithmetic)
        (x0, x1, x2) = np.asarray(x, dtype=float).tolist()
        (h0, h1, h2), (a0, a1, a2) = self.handle.tolist(), self.axis.tolist()
        rest = self.patient_rest
        along = (x0 - h0) * a0 + (x1 - h1) * a1 + (x2 - h2) * a2
        held = max(rest, along)
        back = rest - held
        ref = np.array([h0 + a0 * held + a0 * back, h1 + a1 * held + a1 * back, h2 + a2 * held + a2 * back])
        return self.hand.step(self.dt, x, v, ref, _STILL)

    def therapist_force(self, t, x, v):
        ref, ref_v, _ = self.therapist_plan.reference(t)
        force = self.therapist.step(self.dt, x, v, ref, ref_v)
        return self.axis * max(0.0, float(force @ self.axis))  # a therapist's hand pulls, never pushes it shut

    def therapist_position(self):
        return self.drawer.handle_position()

    def therapist_parts(self):
        return self.drawer.handle_parts()

    def slave_port(self):
        return DrawerSlave(self)

    def mirror(self, data, state):
        self._qpos_of(data)[self.slide_qpos] = self.opening()


# ------------------------------------------------------------------------ crate (PILE-like)

class CrateScenario(Scenario):
    """The crate grasped at its handle once the tool gets there, its weight and inertia rendered;
    it rests on the floor and on the table top. The patient reaches it, lifts it onto the
    destination level, sets it down, and brings it back, again and again."""

    LIFT_CLEARANCE_M = 0.05
    coupled_from_start = False  # latched when the tool reaches the handle
    free_rotation_flange = "all"  # a crate hangs from its handle the same however the hand turns

    def __init__(self, goal, place: Place):
        super().__init__(goal, place)
        from tasks.compile import contact_targets, support_frames

        scene, p = place.scene, place.params(goal["object"])
        targets = scene.goals[goal["id"]]
        handle, _ = place.site(targets.held_site)
        crate_bottom = place.to_base(place.data.xpos[scene.model.body(goal["object"]).id])[2]
        offset = float(handle[2] - crate_bottom)
        frames = support_frames(scene.task, scene.params)
        supports, self.levels = [], {}
        for key in ("from_level", "to_level"):
            name = goal[key]
            frame = frames.get(name, np.eye(4))
            height = float(place.to_base(frame[:3, 3])[2])
            self.levels[key] = height
            if name == "floor":
                supports.append(Support(height))
            else:
                size = _support_size(scene, name)
                centre = place.to_base(frame[:3, 3])
                axis = place.dir_to_base(frame[:3, 0])
                supports.append(Support(height, (float(centre[0]), float(centre[1])), (size[0] / 2, size[1] / 2),
                                        (float(axis[0]), float(axis[1]))))
        self.load = CarriedLoad(handle, p["mass_kg"], supports, offset, place.dt, Coupling(3000.0, 30.0),
                                friction=p["friction"], name="crate")
        self.held_site = targets.held_site
        self.latch = Latch(self.load, gap_m=0.02, engaged=bool(np.linalg.norm(place.tool_start - handle) < 0.02))
        self.elements = [self.latch]
        placed = next(f for n, f in contact_targets(scene.task, scene.params) if n.endswith(f"@{goal['to_level']}"))
        self.handle, self.offset = handle, offset
        self.place_point = place.to_base(placed[:3, 3])
        up = np.array([0.0, 0.0, 1.0])
        high = max(self.levels.values()) + offset + self.LIFT_CLEARANCE_M
        # lift clear of the start level, swing round in front of the arm (not over its base, where
        # the arm would stretch straight up), over the destination, and down
        lift = np.array([handle[0], handle[1], min(high, handle[2] + 0.3)])
        swing = self._swing_point(handle, self.place_point, high)
        over = np.array([self.place_point[0], self.place_point[1], high])
        down = self.place_point + up * 0.003
        back = handle + up * 0.003
        self.hand = Hand(_abilities(place, max_force_n=120.0), stiffness_n_per_m=500.0, damping_n_s_per_m=40.0,
                         integral_per_s=3.0, seed=place.seed)
        there = [Waypoint(lift, 0.1), Waypoint(swing, 0.1), Waypoint(over, 0.2), Waypoint(down, 1.0)]
        again = [Waypoint(over, 0.2), Waypoint(swing, 0.1), Waypoint(lift, 0.1), Waypoint(back, 1.0)]
        self.plan = Reach(place.tool_start, [Waypoint(handle, 0.6)] + there + again,
                          _abilities(place).speed, start_time=0.3, repeat=True, loop_from=1)
        model = scene.model
        body = model.body(goal["object"]).id
        self.free_qpos = int(model.jnt_qposadr[model.body_jntadr[body]])
        self.body_from_handle = place.data.xpos[body] - place.data.site_xpos[targets.held_site_id]
        # A body whose one joint is free has its position copied from its qpos by `mj_kinematics`
        # (and nothing else in it moves in the goals' scene): `mirror` writes that copy too, so the
        # tracker, which reads only this body's position, needs no kinematics of the whole scene.
        self.body = body
        free = model.body_jntnum[body] == 1 and model.jnt_type[model.body_jntadr[body]] == mujoco_free_joint()
        self.mirrored_body_positions = (int(body),) if free else ()
        self._crate_data = self._qpos = self._xpos = None
        from . import _kernels

        self._offset = _kernels.offset_point
        self._offset(_NO_FORCE, np.eye(3), _NO_FORCE, _NO_FORCE, np.zeros(3), True, np.zeros(3))  # compile here

    @staticmethod
    def _swing_point(a, b, height: float, reach_out_m: float = 0.55) -> np.ndarray:
        """Halfway between a and b horizontally, pushed out to `reach_out_m` from the arm's axis."""
        mid = (a[:2] + b[:2]) / 2
        r = float(np.linalg.norm(mid))
        mid = mid * (max(r, reach_out_m) / r) if r > 1e-6 else np.array([reach_out_m, 0.0])
        return np.array([mid[0], mid[1], height])

    def patient_force(self, t, x, v):
        ref, ref_v, _ = self.plan.reference(t)
        return self.hand.step(self.dt, x, v, ref, ref_v)

    def mirror(self, data, state):
        if data is not self._crate_data:  # the views of this data's crate position (qpos; xpos)
            a = self.free_qpos
            self._crate_data, self._qpos, self._xpos = data, data.qpos[a:a + 3], data.xpos[self.body]
        place = self.place
        # qpos = (base_pos + base_rot @ position) + body_from_handle (the rotation's row sums in order,
        # one compiled call: numpy's matmul, cold on the goals' 100 Hz ticks, took 14 us of the 18), and
        # where the body is free, xpos the same (what mj_kinematics copies there)
        parts = (place.base_pos, place.base_rot, self.load.position, self.body_from_handle)
        try:
            self._offset(*parts, self._qpos, bool(self.mirrored_body_positions), self._xpos)
        except TypeError:  # not float64 arrays: as such
            self._offset(*(np.asarray(p, dtype=float) for p in parts), self._qpos, bool(self.mirrored_body_positions),
                         self._xpos)


def mujoco_free_joint() -> int:
    import mujoco

    return int(mujoco.mjtJoint.mjJNT_FREE)


def _support_size(scene, level: str) -> tuple[float, float]:
    import assets

    obj_id, _, name = level.partition("/")
    obj = scene.task.object(obj_id)
    for aff in assets.get(obj["asset"]).affordances(scene.params[obj_id]):
        if aff.kind == "support" and (not name or aff.name == name) and len(aff.size) >= 2:
            return float(aff.size[0]), float(aff.size[1])
    return math.inf, math.inf


# ------------------------------------------------------------------------ bar lift (ch. 3)

BAR_REST_ANGLE_RAD = 0.15  # the patient's end rests on a support this far below level


class BarScenario(Scenario):
    """The ch. 3 bar with the patient's end at the robot's handle and the therapist's end at a
    pivot whose height the therapist (through the master device), a learnt model (GMR of the
    therapist's height on the patient's height and velocity) or nobody sets. The patient lifts their
    end from its rest to level and keeps it there; the therapist lowers their end when the patient
    is slow or going back (assistance) and raises it when fast (resistance), with a lag and noise."""

    assist_kind = "pivot"

    def __init__(self, goal, place: Place):
        super().__init__(goal, place)
        from haptics.robot.rotations import quat_to_matrix

        p = place.params(goal["object"])
        obj = place.scene.task.object(goal["object"])
        direction = place.dir_to_base(quat_to_matrix(obj["pose"]["quat"]) @ np.array([0.0, -1.0, 0.0]))
        direction[2] = 0.0
        direction /= np.linalg.norm(direction)
        length = p["bar_length_m"]
        grip = place.tool_start
        pivot = grip - direction * length * math.cos(BAR_REST_ANGLE_RAD) + np.array(
            [0.0, 0.0, length * math.sin(BAR_REST_ANGLE_RAD)])
        import assets

        travel = assets.get(obj["asset"]).slider_travel(p)
        self.bar = TiltingBar(pivot, direction, length, p["bar_mass_kg"], p["sliding_mass_kg"], p["spring_n_per_m"],
                              travel, place.dt, angle0_rad=BAR_REST_ANGLE_RAD, angle_limit_rad=p["angle_limit_rad"],
                              rest_angle_rad=BAR_REST_ANGLE_RAD, slider_damping_n_s_per_m=p["slider_damping_n_s_per_m"],
                              coupling=Coupling(3000.0, 20.0))
        self.elements = [self.bar]
        self.pivot_z0 = float(pivot[2])
        self.level_point = pivot + direction * length
        self.hand = Hand(_abilities(place), stiffness_n_per_m=250.0, damping_n_s_per_m=20.0, integral_per_s=1.0,
                         seed=place.seed)
        self.plan = Reach(grip, [Waypoint(self.level_point, 1e9)], _abilities(place).speed * 0.5, start_time=0.5)
        self.therapist_lag_s = 0.3 + abs(timing_error(self.rng, 0.1))
        self.therapist_z = self.pivot_z0
        self.pivot_target = None  # set by a learnt model (assist)
        self.therapist_hold_m = None  # a constant height of the therapist's end above its rest (m), or the rule
        self.slave_driven = False
        joints = place.scene.goals[goal["id"]].joints
        self.tilt_qpos = _qpos(place.scene, next(j for j in joints if j.endswith("tilt")))
        self.slide_qpos = _qpos(place.scene, next(j for j in joints if j.endswith("slide")))

    def patient_force(self, t, x, v):
        ref, ref_v, _ = self.plan.reference(t)  # fresh arrays: ref is ours to change
        # keep the bar level: aim for the far end's current height once the lift is under way
        z, start_z = float(ref[2]), float(self.plan.segments[0][3][2])
        s = min(1.0, max(0.0, (z - start_z) / max(float(self.level_point[2]) - start_z, 1e-6)))
        ref[2] = z + s * (float(self.bar.pivot[2]) - self.pivot_z0)
        return self.hand.step(self.dt, x, v, ref, ref_v)

    def before_tick(self, t, x, v, therapist):
        if therapist:  # ch. 3 behaviours on the patient's vertical speed, through the therapist's lag
            if self.therapist_hold_m is None:
                want = self.pivot_z0 - 0.12 * min(1.0, max(-0.4, (0.06 - float(v[2])) / 0.06))
            else:  # ch. 3 phase one: one behaviour, the therapist's end held at a constant height
                want = self.pivot_z0 + self.therapist_hold_m
            want += self.rng.normal(0.0, 0.002)
            self.therapist_z += (want - self.therapist_z) * (self.dt / self.therapist_lag_s)
            if not self.slave_driven:  # over a telerobot the slave sets the height (`BarSlave`)
                self.bar.set_pivot_height(self.therapist_z)
        elif self.pivot_target is not None:  # the learnt far-end height, tracked by the robot's impedance
            self.bar.set_pivot_height(self.bar.pivot[2] + (self.pivot_target - self.bar.pivot[2]) * (self.dt / 0.2))

    def therapist_position(self):
        return self.bar.pivot.copy()

    def therapist_parts(self):
        return self.bar.pivot, _NONE, _NONE

    def slave_port(self):
        return BarSlave(self)

    def mirror(self, data, state):
        qpos = self._qpos_of(data)
        qpos[self.tilt_qpos] = self.bar.angle
        qpos[self.slide_qpos] = -self.bar.slider  # the asset's slide runs towards the robot's end


# ------------------------------------------------------------------------ telerobotic slaves (ch. 3, 6)

SLAVE_COUPLING_N_PER_M, SLAVE_COUPLING_N_S_PER_M, SLAVE_COUPLING_MAX_N = 2000.0, 100.0, 60.0  # our estimates


class DrawerSlave(SlavePort):
    """Ch. 6's TMKT slave: the robot at the drawer's handle, pulled along the drawer towards the
    master-mapped position and velocity by its controller's coupling (our estimates of its gains:
    the thesis's eq. 6.2 gains are not given); the drawer's and the patient's force on the robot's
    tool is what its sensor measures and reflects to the master."""

    def __init__(self, scenario: DrawerScenario):
        self.scenario, self.axis = scenario, np.asarray(scenario.axis, float)
        self.anchor = np.asarray(scenario.handle, float).copy()
        self.sensed = np.zeros(3)

    def intent(self, t, x, v):
        ref, ref_v, _ = self.scenario.therapist_plan.reference(t)
        return ref, ref_v

    def load(self, session):
        self.sensed = session.loop.contact_wrench[:3] + session.sample.patient_force
        return self.sensed

    def drive(self, target, target_velocity, x, v):
        # eq. 6.2 for TMKT: the master's motion is the input, not the sensed force, so the drive
        # also cancels what the sensor measures (the drawer and the patient do not push the slave off)
        pull = SLAVE_COUPLING_N_PER_M * (target - x) + SLAVE_COUPLING_N_S_PER_M * (target_velocity - v) - self.sensed
        return self.axis * min(SLAVE_COUPLING_MAX_N, max(-SLAVE_COUPLING_MAX_N, float(pull @ self.axis)))

    def position(self, x):
        return x


class BarSlave(SlavePort):
    """Ch. 3's slave: it holds the therapist's end of the bar, whose height follows the master; the
    load the bar puts on that end (what holds it up) is fed back. The therapist's intention is the
    bar scenario's rule on the patient's speed (`BarScenario.therapist_z`)."""

    def __init__(self, scenario: BarScenario):
        self.scenario, self.bar = scenario, scenario.bar
        scenario.slave_driven = True
        self.anchor = self.bar.pivot.copy()
        self.weight_n = 9.81 * (self.bar.bar_mass + self.bar.slider_mass)
        self._still = np.zeros(3)

    def intent(self, t, x, v):
        return np.array([self.anchor[0], self.anchor[1], self.scenario.therapist_z]), self._still

    def load(self, session):
        return np.array([0.0, 0.0, -(self.weight_n + float(self.bar.force[2]))])

    def drive(self, target, target_velocity, x, v):
        self.bar.set_pivot_height(float(target[2]))
        return self._still

    def position(self, x):
        return self.bar.pivot


# ------------------------------------------------------------------------ treadmill gait (ch. 4)

FOOT_DROP_CLEARANCE_M = 0.033  # the affected foot's swing peak without lift (ch. 4 order of magnitude)
HEALTHY_CLEARANCE_M = 0.09
STEP_LENGTH_M = 0.6
SWING_SHARE = 0.4
HIP_HIKE_M = 0.03  # how far the patient hikes the pelvis during the affected swing (compensation)


class GaitScenario(Scenario):
    """The robot holds the harness rope from the start; the harness (its mass on the hoist rail)
    hangs from it. The patient walks on the belt; during the affected leg's swing they hike the
    pelvis, pushing the harness and the compliant robot up, and the affected foot's toe clears by
    the foot-drop clearance plus the harness's lift. The therapist (ch. 4) lifts the robot's end
    during the affected swing, with a timing error and noise."""

    def __init__(self, goal, place: Place):
        super().__init__(goal, place)
        scene = place.scene
        p = place.params(goal["object"]) if goal.get("object") else {}
        self.held_site = scene.goals[goal["id"]].held_site
        rope, _ = place.site(self.held_site) if self.held_site else (place.tool_start, None)
        mass = p.get("harness_mass_kg", 1.0)
        self.harness = PrismaticObject(rope, (0.0, 0.0, 1.0), OneDofParams(
            mass=mass, bias=-9.81 * mass, damping=2.0, lower=0.0, upper=p.get("hoist_travel_m", 0.15)),
            Coupling(3000.0, 20.0), dt=place.dt, name="harness")
        self.elements = [self.harness]
        self.rope = rope
        speed = max(p.get("belt_speed_m_per_s", 0.8), 0.05)
        self.period, self.belt_speed, self.time = 2 * STEP_LENGTH_M / speed, speed, 0.0
        side = scene.spec.patient.affected_side
        self.affected_offset = 0.0 if side != "right" else 0.5
        self.hand = Hand(Abilities(max_force_n=60.0, noise_n=0.5, affected=False), stiffness_n_per_m=1500.0,
                         damping_n_s_per_m=40.0, integral_per_s=2.0, seed=place.seed)
        self.therapist = Hand(Abilities(max_force_n=60.0, noise_n=1.0), stiffness_n_per_m=0.0, damping_n_s_per_m=0.0,
                              axis=(0, 0, 1), axial_stiffness=1200.0, axial_damping=30.0, seed=place.seed + 1)
        self.therapist_delay = timing_error(self.rng, 0.05)
        joints = scene.goals[goal["id"]].joints
        self.hoist_qpos = _qpos(scene, joints[0]) if joints else None
        self.affected_foot = 1 if side == "right" else 0

    def profile(self, t: float) -> float:
        return swing_profile(t, self.period, self.affected_offset, SWING_SHARE)

    def patient_force(self, t, x, v):
        r0, r1, r2 = self.rope.tolist()  # rope + (0, 0, hike), in floats
        return self.hand.step(self.dt, x, v, np.array([r0 + 0.0, r1 + 0.0, r2 + HIP_HIKE_M * self.profile(t)]), _STILL)

    def therapist_force(self, t, x, v):
        r0, r1, r2 = self.rope.tolist()  # rope + (0, 0, lift), in floats
        ref = np.array([r0 + 0.0, r1 + 0.0, r2 + 0.06 * self.profile(t - self.therapist_delay)])
        force = self.therapist.step(self.dt, x, v, ref, _STILL)
        return np.array([0.0, 0.0, max(0.0, float(force[2]))])

    def therapist_position(self):
        return self.harness.handle_position()

    def therapist_parts(self):
        return self.harness.handle_parts()

    def toe_heights(self, t: float) -> tuple[float, float]:
        """(left, right) toe heights over the belt: the affected foot's swing (foot drop) lifted by
        the harness, the other foot's healthy swing half a stride later."""
        affected = (FOOT_DROP_CLEARANCE_M + float(self.harness.dynamics.s)) * self.profile(t)
        other = HEALTHY_CLEARANCE_M * swing_profile(t, self.period, self.affected_offset + 0.5, SWING_SHARE)
        return (affected, other) if self.affected_foot == 0 else (other, affected)

    def toe_progress(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) toe positions along the walking direction over the belt (m, forward +)
        and their velocities (m/s): in stance a foot rides the belt backwards at belt speed, in
        swing it comes forward by the same distance along a minimum-jerk path."""
        pos, vel = np.zeros(2), np.zeros(2)
        stance_s = (1.0 - SWING_SHARE) * self.period
        half = 0.5 * self.belt_speed * stance_s
        for k, offset in enumerate((self.affected_offset, self.affected_offset + 0.5)):
            phase = ((t / self.period) + offset) % 1.0
            if phase < SWING_SHARE:
                s, ds = minimum_jerk(phase / SWING_SHARE)
                pos[k], vel[k] = -half + 2 * half * s, 2 * half * ds / (SWING_SHARE * self.period)
            else:
                pos[k], vel[k] = half - self.belt_speed * (phase - SWING_SHARE) * self.period, -self.belt_speed
        side = [self.affected_foot, 1 - self.affected_foot]  # index 0 above is the affected foot
        return pos[np.argsort(side)], vel[np.argsort(side)]

    def live_input(self, name: str) -> float:
        """A gait signal a learnt model may take as input (thesis ch. 4's xi): `gait.toe_difference`
        (right minus left toe position along the walk, m) or `gait.unaffected_toe_velocity` (m/s)."""
        pos, vel = self.toe_progress(self.time)
        if name == "gait.toe_difference":
            return float(pos[1] - pos[0])
        return float(vel[1 - self.affected_foot])

    live_inputs = ("gait.toe_difference", "gait.unaffected_toe_velocity")

    def before_tick(self, t, x, v, therapist):
        self.time = t

    def mirror(self, data, state):
        if self.hoist_qpos is not None:
            self._qpos_of(data)[self.hoist_qpos] = self.harness.dynamics.s

    def update(self, t, state=None):
        if state is not None:
            state.toe_heights_m[:] = self.toe_heights(t)
        super().update(t, state)


SCENARIOS = {"paint_coverage": PaintScenario, "drawer_open": DrawerScenario, "crate_transfer": CrateScenario,
             "bar_hold": BarScenario, "gait_steps": GaitScenario}
