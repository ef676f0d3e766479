"""Building a patient session from a task, and running it on one clock.

    session = studio.session.build(task, robot="sim", mode="practice")
    session.run(60.0)                      # simulated seconds (fast), or realtime=True
    session.progress()                     # {goal id: GoalScore}

The builder joins the engines (DESIGN.md, "One patient session, as data"): the compiled scene, a
`haptics.Admittance` from the task's `robot.admittance`, a `ContactRenderer` of the task's virtual
objects (`studio.session.world`), a `WrenchProcessor` with the tool's mass, the `SafetyMonitor`
(last before every command), the driver (`sim`: the arm in MuJoCo; `udp`: a real controller),
the goal trackers, the virtual humans and, in `assist`, the learnt model. Inputs and outputs are
explicit on the `HapticLoop`'s scheduler: per tick the driver is read, the hand wrench processed,
contact rendered, the admittance stepped, safety checked, the command sent; then the humans (a
virtual patient, and a therapist in `demonstrate`) choose their force for the next tick from what
they feel and see; goals update at `GOAL_RATE_HZ`; every tick goes to the recording.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from haptics.admittance import Admittance
from haptics.contact import ContactRenderer, Tool
from haptics.drivers.base import Command
from haptics.forces import ToolLoad, WrenchProcessing, WrenchProcessor
from haptics.loop import HapticLoop
from haptics.robot.rotations import quat_to_matrix
from haptics.safety import LimitSet, SafetyLimits, SafetyMonitor, exceeded

from .approach import DOWN_QUAT, ApproachError, approach, held_start_q
from .realtime import realtime_clock
from .world import SCENARIOS, Place

MODES = ("practice", "demonstrate", "assist", "unassisted")
ROBOTS = ("sim", "udp")
HAPTIC_RATE_HZ = 1000.0
GOAL_RATE_HZ = 100.0
PROGRESS_RATE_HZ = 10.0  # goal scores and progress events
ROTATIONS_BLOCKED = (True, True, True, False, False, False)  # the thesis's tasks: translations only


class SessionError(ValueError):
    """A session that cannot be built as asked (names the field and the rule)."""


@dataclass
class TickSample:
    """What one tick saw and did (base frame, SI): for the recording and the live view."""

    t: float = 0.0
    tool_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tool_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    patient_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    therapist_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    assist_force: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Session:
    """A built session: `loop` (the haptic chain on its scheduler), `scenarios` (goal id -> the
    virtual task of that goal), `mode`, and the virtual humans' forces of the last tick."""

    def __init__(self, task, scene, loop: HapticLoop, scenarios: dict, mode: str, base_rot: np.ndarray,
                 humans: bool, assist=None):
        self.task, self.scene, self.loop, self.scenarios, self.mode = task, scene, loop, scenarios, mode
        self.base_rot = base_rot
        self.base_pos = np.asarray(task.spec.robot.base.pos, float)
        self.humans = humans
        self.assist = assist
        self.primary = next(iter(scenarios.values())) if scenarios else None
        self.sample = TickSample()
        self.listeners: list = []  # callables (session) run every tick after the humans
        self.telerobot = None  # a `studio.session.telerobot.Telerobot` in a telerobotic demonstration
        from tasks.goals import GoalState

        self.scene_data = scene.make_data()  # the scene as the goals see it: arm and mirrored objects
        self.goal_state = GoalState(scene.model, self.scene_data)
        # MuJoCo's kinematics of that scene on every goals tick only where a tracker reads them (a
        # carried crate's height); else when `scene_data` is next read (the same values: they
        # follow from qpos, which only the goals tick writes)
        self._kinematics_each_tick = any(_reads_kinematics(sc) for sc in scenarios.values())
        self.stopped: str | None = None
        self.recorder = None  # a studio.session.record.SessionRecorder once recording
        self.markers = None  # a studio.session.markers.MarkerChannel: arm markers, if any
        self.lateness = 0.0  # how late the current tick started (s; 0 on simulated time)
        self.lateness_log: list = []  # per real-time tick
        self.mean_progress_cached = 0.0
        self.patient_limits: LimitSet | None = None  # the therapist's limits for this patient (build)
        from . import _kernels

        self._push_kernel, self._wrench, self._affine = _kernels.push_wrench, np.zeros(6), _kernels.affine3
        self._push_kernel(np.eye(3), _ZERO3, _ZERO3, self._wrench)  # compile (or load the disk cache) here
        self._affine(_ZERO3, np.eye(3), _ZERO3, np.zeros(3))
        self._goals_frame, self._arm_ids, self._arm_qpos = _kernels.goals_frame, None, None
        self._qpos_data = self._qpos = None
        self._goals_frame(np.zeros(7), np.arange(7), np.zeros(7), _ZERO3, np.eye(3), _ZERO3, np.zeros(3))
        import mujoco

        self._kinematics = mujoco.mj_kinematics
        sched = loop.scheduler
        sched.add("humans", HAPTIC_RATE_HZ, self._humans_tick)
        # the slower tasks on ticks of their own (offsets: goals 0, markers 3, progress 5, recorder watch 7)
        sched.add("goals", GOAL_RATE_HZ, self._goals_tick)
        sched.add("progress", PROGRESS_RATE_HZ, self._progress_tick, offset_ticks=5)

    # --- the clock ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.loop.scheduler.time

    def step(self) -> float:
        return self.loop.scheduler.step()

    def run(self, seconds: float, realtime: bool = False, callback=None, every_s: float = 0.5) -> None:
        """Run `seconds` more: on simulated time as fast as it goes, or paced against the wall clock
        (`realtime`: each tick's lateness is kept in `lateness_log`, a run of late ticks puts the
        robot in a safe hold), calling `callback(session)` every `every_s` of session time."""
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and 0 < seconds <= 24 * 3600):
            raise SessionError("seconds: must be a number between 0 and 86400")
        sched = self.loop.scheduler
        chunk = max(1, int(round(every_s * sched.base_rate_hz)))
        total = int(round(seconds * sched.base_rate_hz))
        if realtime:
            self.loop.resume()  # a real robot's link asked afresh: the build or a pause left it unread
            if self.loop.stop_reason is not None:  # it did not answer: stopped safe, no tick runs
                self.stopped = self.loop.stop_reason
        clock = self.pacing_clock() if realtime else None
        if clock is not None and self.recorder is not None:  # aligns this clock with other recordings
            import time as _time

            self.recorder.writer.event(self.time, "clock", {"wall_time_s": _time.time(), "t": self.time})
        done = 0
        while done < total and self.stopped is None:
            for _ in range(min(chunk, total - done)):
                if clock is not None:
                    self.note_lateness(clock.wait(), clock.missed)
                sched.step()
                done += 1
                if self.loop.stop_reason is not None:  # the driver was lost: the loop stopped safe
                    self.stopped = self.loop.stop_reason
                if self.stopped is not None:
                    break
            if callback is not None:
                callback(self)

    def pacing_clock(self) -> realtime_clock:
        """The wall clock this session's ticks are paced by: on a robot that samples on its own clock
        (udp), the ticks a stall owes are let go rather than run back to back on one state."""
        return realtime_clock(self.loop.dt, skip_missed=getattr(self.loop.driver, "samples_on_its_own_clock", False))

    def note_lateness(self, lateness: float, missed: int = 0) -> None:
        """How late the tick about to run started (s): kept in `lateness_log` and told to safety, where
        a run of late ticks holds, the `missed` periods let go before it counted as late ticks too
        (`SafetyMonitor.note_lateness`)."""
        self.lateness = lateness
        self.lateness_log.append(lateness)
        self.loop.safety.note_lateness(self.time, lateness, missed, self.loop.dt)

    def fault(self, reason: str, payload: dict | None = None) -> None:
        """Record a fault of the session itself (the safety monitor's trips are recorded as they latch)."""
        if self.recorder is not None:
            self.recorder.writer.event(self.time, "fault", {"reason": reason, **(payload or {})})

    def lateness_report(self) -> dict | None:
        if not self.lateness_log:
            return None
        late = np.asarray(self.lateness_log)
        return {"ticks": int(late.size), "p50_s": float(np.percentile(late, 50)), "p99_s": float(np.percentile(late, 99)),
                "max_s": float(late.max()), "late_ticks": int(np.sum(late > self.loop.dt))}

    # --- ticks -------------------------------------------------------------------------------
    @property
    def therapist_position(self) -> np.ndarray:
        return self.primary.therapist_position() if self.primary is not None else np.zeros(3)

    def _humans_tick(self, t: float) -> None:
        tool = self.loop.renderer.tool_state
        x, v = tool.position, tool.velocity
        s = self.sample
        s.t, s.tool_position, s.tool_velocity = t, x, v
        scenario = self.primary
        if scenario is not None:
            demonstrating = self.mode == "demonstrate"
            scenario.before_tick(t, x, v, demonstrating)
            telerobot, assist = self.telerobot, self.assist
            slave = telerobot.tick(self, t, x, v) if telerobot is not None else None
            if assist is not None:
                assist.before_tick(t, x, v)
            if self.humans:
                s.patient_force = patient = scenario.patient_force(t, x, v)
                s.therapist_force = other = slave if slave is not None else \
                    scenario.therapist_force(t, x, v) if demonstrating else scenario.experimenter_force(t, x, v)
                self._push(patient, other)
            if assist is not None and assist.element is not None:
                s.assist_force = assist.element.force
        for listener in self.listeners:
            listener(self)

    def _push(self, force_base: np.ndarray, other: np.ndarray | None = None) -> None:
        """The humans' force (force_base + other, base frame) on the simulated arm's handle, no
        torque: base_rot @ force in one compiled call (`_kernels.push_wrench`)."""
        driver = self.loop.driver
        if hasattr(driver, "set_patient_wrench"):
            out = self._wrench
            try:
                self._push_kernel(self.base_rot, force_base, _ZERO3 if other is None else other, out)
            except TypeError:  # not float64 vectors: as arrays (the kernel's signature takes nothing else)
                self._push_kernel(np.asarray(self.base_rot, dtype=float), np.asarray(force_base, dtype=float).reshape(-1),
                                  _ZERO3 if other is None else np.asarray(other, dtype=float).reshape(-1), out)
            driver.set_patient_wrench(out)  # (copied in: out is this session's buffer for the next tick too)

    @property
    def scene_data(self):
        """The scene's `mujoco.MjData` as the goals see it (the arm's joints and the mirrored objects
        of the last goals tick), its kinematics (`mj_kinematics`) up to date."""
        if self._kinematics_stale:
            self._kinematics(self.scene.model, self._scene_data)
            self._kinematics_stale = False
        return self._scene_data

    @scene_data.setter
    def scene_data(self, data) -> None:
        self._scene_data, self._kinematics_stale = data, False

    def _goals_tick(self, t: float) -> None:
        data, state, scene, robot = self._scene_data, self.goal_state, self.scene, self.loop.state
        ids = scene.ids
        if robot is not None and ids is not None and len(ids.arm_qpos):
            # qpos[arm] = q, state.tool_pos = base_pos + base_rot @ tool_position (one compiled call)
            if ids.arm_qpos is not self._arm_ids:
                self._arm_ids, self._arm_qpos = ids.arm_qpos, np.asarray(ids.arm_qpos).astype(np.int64)
            if data is not self._qpos_data:  # data.qpos (MjData makes a new view at every read)
                self._qpos_data, self._qpos = data, data.qpos
            try:
                self._goals_frame(self._qpos, self._arm_qpos, robot.q, self.base_pos, self.base_rot,
                                  self.sample.tool_position, state.tool_pos)
            except TypeError:  # not float64 arrays
                data.qpos[ids.arm_qpos] = robot.q
                self._tool_pos(state)
        else:
            self._tool_pos(state)
        for scenario in self.scenarios.values():
            scenario.mirror(data, state)
        if self._kinematics_each_tick:
            self._kinematics(scene.model, data)
        else:
            self._kinematics_stale = True
        for scenario in self.scenarios.values():
            scenario.update(t, state)

    def _tool_pos(self, state) -> None:
        try:  # state.tool_pos = base_pos + base_rot @ tool_position (one compiled call)
            self._affine(self.base_pos, self.base_rot, self.sample.tool_position, state.tool_pos)
        except TypeError:  # not float64 arrays
            state.tool_pos[:] = self.base_pos + self.base_rot @ self.sample.tool_position

    def _progress_tick(self, t: float) -> None:
        """The goals' scores for the progress bar and the recording (scoring costs more than a tick)."""
        scores = self.progress()
        self.mean_progress_cached = _mean([sc.progress for sc in scores.values()])
        if self.recorder is not None:
            self.recorder.progress_events(t, scores, defer=True)  # written on the next tick

    # --- results -----------------------------------------------------------------------------
    def progress(self) -> dict:
        """Goal id -> `tasks.scoring.GoalScore` so far."""
        return {gid: sc.score() for gid, sc in self.scenarios.items()}

    def mean_progress(self) -> float:
        scores = self.progress()
        return float(np.mean([s.progress for s in scores.values()])) if scores else 0.0

    def effort_n_s(self) -> float:
        """The virtual patient's effort so far: the integral of the magnitude of their force (N s)."""
        hand = getattr(self.primary, "hand", None)
        return float(hand.effort_n_s) if hand is not None else 0.0

    # --- live changes --------------------------------------------------------------------------
    def set_assistance(self, level: float) -> dict:
        """Render `level` (0..1) of the learnt behaviour from now on (`Assist.level`); recorded as
        an `assistance` event. ValueError for a level out of range or a session without a model."""
        if self.assist is None:
            raise ValueError("assistance: this session has no learnt model to scale")
        change = {"from": self.assist.level}
        self.assist.level = level
        change["to"] = self.assist.level
        if self.recorder is not None:
            self.recorder.writer.event(self.time, "assistance", change)
        return change


    def estop(self) -> None:
        """Stop and hold from the next command tick (within one tick)."""
        self.loop.safety.estop(self.time)

    def stop(self, reason: str = "stopped") -> None:
        """A clean stop: hold now (safety latches an e-stop), and end the run."""
        self.stopped = reason
        self.loop.safety.estop(self.time)
        try:
            self.loop.driver.send(Command.hold())
        except (OSError, RuntimeError):  # a driver already gone: the loop has stopped safe
            pass

    def close(self) -> None:
        if self.markers is not None:
            self.markers.close()
        self.loop.driver.close()


_ZERO3 = np.zeros(3)
_ZERO3.flags.writeable = False


def _reads_kinematics(scenario) -> bool:
    """Whether a scenario's goal reads MuJoCo's kinematics of the scene (body poses, not only qpos):
    its tracker's, or the scenario's own where it scores itself; yes unless it says not, or its
    tracker reads only body positions (`Tracker.reads_body_positions`) that the scenario's `mirror`
    writes as `mj_kinematics` would (`mirrored_body_positions`)."""
    tracker = scenario.tracker
    read = getattr(tracker, "reads_body_positions", ()) if tracker is not None else ()
    if read and set(read) <= set(getattr(scenario, "mirrored_body_positions", ())):
        return False
    return bool(getattr(scenario.tracker if scenario.tracker is not None else scenario, "reads_kinematics", True))


def _mean(values: list) -> float:
    """np.mean of a short list without numpy's cost (~40 us on a cold 1-in-100 tick): below eight
    values numpy sums them in order, as `sum` does, so the result is the same float."""
    return sum(values) / len(values) if 0 < len(values) < 8 else float(np.mean(values))


def run_recorded(session: Session, folder, seconds: float, parameters: dict, realtime: bool = False,
                 callback=None):
    """Run `session` for `seconds` into the session folder `folder` and close the recording:
    status "completed"; "interrupted" on Ctrl-C (a clean stop: hold, then close) or when the driver
    is lost (the loop's safe stop; the fault is recorded). Returns (status, RecordingSummary)."""
    from . import record

    recorder = record.start(folder, session, parameters)
    status = "completed"
    try:
        session.run(seconds, realtime=realtime, callback=callback)
    except KeyboardInterrupt:
        session.stop("ctrl-c")
        session.fault("stopped", {"by": "ctrl-c"})
    if session.stopped is not None:
        status = "interrupted"
        if session.loop.stop_reason is not None:
            session.fault("driver_lost", {"detail": session.loop.stop_reason})
    lateness = session.lateness_report()
    if lateness is not None:
        recorder.recording.event(session.time, "lateness", lateness)
    return status, recorder.close(status)


# ------------------------------------------------------------------------------- building

def build(task, robot: str = "sim", mode: str = "practice", model=None, human: str | None = "virtual",
          seed: int = 0, controller: tuple[str, int] | None = None, key_file=None, patient_limits: LimitSet | None = None,
          remove: tuple[str, ...] = (), markers="auto", lockstep: bool = False, demonstration: str = "kinesthetic",
          telerobot=None, approach: bool = False) -> Session:
    """A session of `task` (a `tasks.Task`). robot: "sim" (MuJoCo) or "udp" (the controller at
    `controller`, HMAC key in `key_file`). mode: one of MODES. model: a learnt model
    (`lfd.LearntModel`, for `assist`). human: "virtual" for the simulated patient (and therapist in
    `demonstrate`), None for a real person. patient_limits: the therapist's limits for this patient
    (`haptics.safety.LimitSet`; a task needing more is refused). remove: parts to leave out for a test that proves they
    matter ("admittance", "contact"). markers: the arm markers' feed (`studio.session.markers.attach`:
    "auto" = the virtual patient's arm in sim, udp://HOST:PORT, a marker CSV, "virtual", "none").
    lockstep: udp only, a simulated controller stepped one tick per command on the session's
    simulated clock (`loopback --lockstep`; run the session without realtime).
    demonstration: "kinesthetic" (the therapist's hand on the robot) or "telerobotic" (on a haptic
    master; `studio.session.telerobot`, set up by `telerobot`, a `TelerobotSettings`).
    approach: udp only, move the tool to a held site coupled from the first tick (a drawer's
    handle, a harness rope) before the session starts (`studio.session.approach`), where
    without it such a task is refused while the tool is away (in sim IK puts it there)."""
    from tasks.compile import compile_task

    if robot not in ROBOTS:
        raise SessionError(f"robot: must be one of {', '.join(ROBOTS)}")
    if mode not in MODES:
        raise SessionError(f"mode: must be one of {', '.join(MODES)}")
    if mode == "assist" and model is None:
        raise SessionError("model: the assist mode needs a learnt model (--model)")
    if human not in ("virtual", None):
        raise SessionError("human: must be 'virtual' or None")
    if not task.goals:
        raise SessionError("goals: the task has no goal to practise")
    _check_demonstration(demonstration, mode, robot, human)
    scene = compile_task(task)
    limits = safety_limits(task, scene, patient_limits)  # refuses before anything moves
    dt = 1.0 / HAPTIC_RATE_HZ
    base = task.spec.robot.base
    from haptics.robot.rotations import quat_to_matrix

    base_pos, base_rot = np.asarray(base.pos, float), quat_to_matrix(base.quat)
    tool = _tool(task, scene)
    data0 = scene.make_data()
    if robot == "sim":
        driver = _sim_driver(task, scene)
    else:
        driver = _udp_driver(controller, key_file, lockstep)
    place = Place(scene, data0, base_pos, base_rot, np.zeros(3), dt, seed)
    start = driver.read()
    load = tool_load(task, driver)
    probe = ContactRenderer([], dt, 0.0, tool)
    place.tool_start = probe.tool_point(start.flange_pos, start.flange_quat, np.zeros(6)).position
    scenarios = {}
    for goal in task.goals:
        scenario = _scenario(goal, place, scene, tool)
        if robot == "sim" and scenario.held_site and not scenarios:
            held, _ = place.site(scenario.held_site)
            _hold_from_start(driver, start, tool, held)
            start = driver.read()
            place.tool_start = probe.tool_point(start.flange_pos, start.flange_quat, np.zeros(6)).position
            scenario = _scenario(goal, place, scene, tool)
        if robot != "sim" and scenario.held_site and scenario.coupled_from_start:
            if approach and not scenarios:
                start = _approach_held_site(driver, place, scenario, probe, load, limits, realtime=not lockstep)
                place.tool_start = probe.tool_point(start.flange_pos, start.flange_quat, np.zeros(6)).position
                scenario = _scenario(goal, place, scene, tool)
            _check_held_at_start(driver, place, scenario)
        scenarios[goal["id"]] = scenario
    from tasks.goals import make_trackers

    trackers = make_trackers(scene)
    for gid, scenario in scenarios.items():
        if scenario.tracker is None and not getattr(scenario, "scores_itself", False):
            scenario.tracker = trackers[gid]
    admittance = admittance_from_task(task.spec.robot.admittance, dt)
    if "admittance" in remove:  # for tests: a stiff arm that ignores the wrench (nothing moves it)
        admittance = Admittance(1.0, 1e9, dt=dt, axes=ROTATIONS_BLOCKED)
    elements = [el for sc in scenarios.values() for el in sc.elements] if "contact" not in remove else []
    assist = None
    if mode == "assist":
        from .assist import make_assist

        assist = make_assist(model, task, next(iter(scenarios.values())), dt)
        if assist.element is not None:
            elements.append(assist.element)
    device_damping = float(np.min(admittance.damping[:3]))
    holder = {}
    free = getattr(next(iter(scenarios.values())), "free_rotation_flange", None)
    if free is not None and hasattr(driver, "set_free_rotation"):
        driver.set_free_rotation(free)
    else:
        free = None
    admittance = OrientationHold(admittance, lambda: holder["loop"].state, start.flange_quat, free_axis_flange=free)
    renderer = ContactRenderer(elements, dt, device_damping, tool)
    processor = _wrench_processor(load)
    safety = SafetyMonitor(limits)
    loop = HapticLoop(driver, admittance, safety, renderer, processor, haptic_rate_hz=HAPTIC_RATE_HZ,
                      command_rate_hz=HAPTIC_RATE_HZ)
    loop.state = start
    holder["loop"] = loop
    safety.enable(0.0)
    session = Session(task, scene, loop, scenarios, mode, base_rot, humans=human == "virtual" and robot == "sim",
                      assist=assist)
    session.patient_limits = patient_limits
    from .markers import attach

    try:
        attach(session, markers)
    except ValueError:
        session.close()
        raise
    if demonstration == "telerobotic":
        session.telerobot = _telerobot(session, telerobot, seed)
    return session


HELD_START_TOLERANCE_M = 0.02  # as close as the crate's latch needs the tool to its handle


def _check_held_at_start(driver, place: Place, scenario) -> None:
    """A real arm starts where it is: an object coupled to the tool from the first tick (its
    virtual coupling is stiff: 3 kN/m) with the tool away from its held site would pull the arm
    there at once. Refused (the driver closed), naming the distance."""
    held, _ = place.site(scenario.held_site)
    distance = float(np.linalg.norm(place.tool_start - held))
    if distance > HELD_START_TOLERANCE_M:
        driver.close()
        raise SessionError(f"robot: the tool is {distance:.3f} m from the held site {scenario.held_site!r} of goal "
                           f"{scenario.goal['id']!r}; bring the arm there (within {HELD_START_TOLERANCE_M:g} m) "
                           "before the session starts, or start it with the approach (--approach), which moves it there")


def _approach_held_site(driver, place: Place, scenario, probe: ContactRenderer, load: ToolLoad,
                        limits: SafetyLimits, realtime: bool):
    """The arm's tool moved to the scenario's held site (`studio.session.approach`); the state
    there. A refused or stopped approach closes the driver (the arm holding) and raises."""
    held, _ = place.site(scenario.held_site)
    processor = _wrench_processor(load)  # its own: tared where the approach starts
    quats = (_home_flange_quat(place.scene), np.asarray(DOWN_QUAT))  # after the flange's own
    try:
        approach(driver, held, probe.tool.offset_m, quats, limits, processor, scenario.held_site, realtime=realtime)
    except ApproachError as err:
        driver.close()
        raise SessionError(str(err)) from err
    return driver.read()


def _home_flange_quat(scene) -> np.ndarray:
    """The flange's orientation (wxyz, base frame) at the task's home pose: the one it was authored for."""
    from haptics.robot import SIA5, build_pinocchio, flange_pose

    model = build_pinocchio(SIA5)
    return flange_pose(model, model.createData(), np.asarray(scene.home.q, float))[1]


def _check_demonstration(demonstration: str, mode: str, robot: str, human) -> None:
    from .telerobot import DEMONSTRATIONS

    if demonstration not in DEMONSTRATIONS:
        raise SessionError(f"demonstration: must be one of {', '.join(DEMONSTRATIONS)}")
    if demonstration == "telerobotic" and mode != "demonstrate":
        raise SessionError(f"demonstration: a telerobotic demonstration needs mode 'demonstrate' (got {mode!r})")
    if demonstration == "telerobotic" and (robot != "sim" or human != "virtual"):
        raise SessionError("demonstration: a telerobotic demonstration runs the virtual therapist on a simulated "
                           "master (robot 'sim', human 'virtual'); no master device driver exists yet")


def _telerobot(session: Session, settings, seed: int):
    from .telerobot import make_telerobot

    try:
        return make_telerobot(session.primary, session.loop.dt, settings, seed + 2)
    except ValueError as err:
        session.close()
        raise SessionError(str(err)) from None


class OrientationHold:
    """The admittance with its blocked rotations holding the flange's start orientation: the
    angular command closes the orientation error (small-angle, base axes) with time constant
    `time_constant_s`, so velocity-integration drift never turns the tool. The angular command is
    one compiled call (`studio.session._hold_kernel`) on parameters bound here."""

    def __init__(self, admittance: Admittance, loop_state, target_quat, time_constant_s: float = 0.1,
                 free_axis_flange=None):
        from . import _hold_kernel

        self.admittance, self.loop_state = admittance, loop_state
        self.free = free_axis_flange if free_axis_flange is None or isinstance(free_axis_flange, str) else \
            np.asarray(free_axis_flange, float)
        self.output = admittance.output
        self._free_floats = None if self.free is None or isinstance(self.free, str) else tuple(self.free.tolist())
        w, x, y, z = (float(c) for c in target_quat)
        self._target = (w, x, y, z)
        mode = _hold_kernel.MODE_HELD if self.free is None else \
            _hold_kernel.MODE_FREE if isinstance(self.free, str) else _hold_kernel.MODE_FREE_AXIS
        self._params = np.array([w, x, y, z, 0.0, mode, *(self._free_floats or (0.0, 0.0, 0.0))])
        self.gain = 1.0 / time_constant_s
        self._kernel, self._held, self._not_four = _hold_kernel.hold_step, _hold_kernel.HELD, _hold_kernel.NOT_FOUR
        _hold_kernel.warm(self._params)  # compile (or load numba's disk cache) here, not on the first tick

    damping = property(lambda self: self.admittance.damping)

    @property
    def gain(self) -> float:
        return self._params[4].item()

    @gain.setter
    def gain(self, value: float) -> None:
        self._params[4] = value

    def reset(self) -> None:
        self.admittance.reset()

    def step(self, wrench) -> np.ndarray:
        out = self.admittance.step(wrench)
        state = self.loop_state()
        if state is None:
            return out
        if type(self.admittance) is not Admittance:
            out = np.array(out, dtype=float)  # a new array of 6 floats, whatever the admittance returned
            if out.shape != (6,):
                raise ValueError(f"admittance: must return 6 numbers, got shape {out.shape}")
        # (Admittance.step returns a new float64 (6,) array: the angular part is written into it)
        quat = state.flange_quat
        try:  # as it is: the kernel's signature takes any 1-D float64 array, and nothing else
            held = self._kernel(out, quat, self._params)
        except TypeError:  # other sequences of numbers: as a float64 array
            quat = np.asarray(quat, dtype=float).reshape(-1)
            held = self._kernel(out, quat, self._params)
        if held == self._not_four:
            cw, cx, cy, cz = np.asarray(quat, dtype=float).tolist()  # raises the ValueError of unpacking it
        if held != self._held:  # the free axis needs a rotation: a bad quaternion
            quat_to_matrix(quat)  # raises the checked rotation's ValueError
            raise ValueError("quat_wxyz: must be 4 finite numbers with a non-zero norm")
        return out


def admittance_from_task(section, dt: float) -> Admittance:
    """The task's `robot.admittance` (a `tasks.model.Admittance`: SI, per axis) as a velocity-output
    `haptics.Admittance`, the rotations blocked (the thesis's tasks are translational)."""
    mass = list(section.mass_kg) + list(section.inertia_kg_m2)
    damping = list(section.damping_n_s_per_m) + list(section.rot_damping_n_m_s_per_rad)
    stiffness = list(section.stiffness_n_per_m) + list(section.rot_stiffness_n_m_per_rad)
    return Admittance(mass, damping, stiffness, dt=dt, output="velocity", axes=ROTATIONS_BLOCKED)


def task_loads(task, scene) -> list[float]:
    """The forces (N) the task renders at the hand at most: a carried crate's weight, a drawer's
    return spring at full travel plus rail friction, a bar's weight, a harness's weight."""
    loads = []
    for goal in task.goals:
        p = scene.params.get(goal.get("object"), {})
        if goal["type"] == "crate_transfer":
            loads.append(9.81 * p["mass_kg"])
        elif goal["type"] == "drawer_open":
            loads.append(p["return_spring_n_per_m"] * p["travel_m"] + p["rail_friction_n"])
        elif goal["type"] == "bar_hold":
            loads.append(9.81 * (p["bar_mass_kg"] + p["sliding_mass_kg"]))
        elif goal["type"] == "gait_steps":
            loads.append(9.81 * p.get("harness_mass_kg", 1.0))
    return loads


def safety_limits(task, scene, patient: LimitSet | None = None) -> SafetyLimits:
    """The robot's hard limits (joint ranges, `HARD_FORCE_LIMIT_N`) lowered by the task's (a person's
    push, or 1.5 x the largest load it renders if more: a 25 kg crate needs more than 100 N) and the
    patient's (set by the therapist); the lowest wins (`SafetyLimits.combine`). A task whose loads
    need more than the patient's limits allow is refused, naming both numbers."""
    from haptics.robot import SIA5

    loads = task_loads(task, scene)
    needs = LimitSet(max_force_n=max(loads), source="task") if loads and max(loads) > 0 else None
    if patient is not None and needs is not None:
        problems = exceeded(needs, patient)
        if problems:
            raise SessionError("patient limits: " + "; ".join(problems))
    task_limits = LimitSet(max_force_n=max([PERSON_PUSH_N] + [1.5 * x for x in loads]), source="task")
    robot = SafetyLimits.for_arm(SIA5, max_force_n=HARD_FORCE_LIMIT_N, ramp_time_s=0.2)
    return robot.combine(task_limits, patient)


PERSON_PUSH_N = 100.0  # what a person may push with at the hand before the monitor steps in
HARD_FORCE_LIMIT_N = 400.0


def _scenario(goal, place, scene, tool: Tool):
    kind = goal["type"]
    if kind not in SCENARIOS:
        raise SessionError(f"goals[{goal['id']}].type: no session scenario for {kind!r}")
    if kind == "paint_coverage":
        roller_width = scene.tool_params.get("roller_width_m", 0.1)
        friction = scene.params[goal["object"]].get("friction", 0.6)
        return SCENARIOS[kind](goal, place, tool.radius_m, roller_width, friction)
    return SCENARIOS[kind](goal, place)


def _tool(task, scene) -> Tool:
    """The tool point in the flange frame: a roller's axis centre (radius = roller radius, spin axis
    flange x), else the tool's working point."""
    from tasks.compile import tool_point

    frame, name = tool_point(task)
    offset = frame[:3, 3].copy()
    radius = float(scene.tool_params.get("roller_radius_m", 0.0))
    if radius > 0:
        offset[2] -= radius
        return Tool(tuple(offset), radius, (1.0, 0.0, 0.0))
    return Tool(tuple(offset))


def _sim_driver(task, scene):
    import mujoco

    from haptics.drivers.sim_limits import LimitAvoidingSimDriver
    from tasks.compile import robot_spec, tool_site

    spec = robot_spec(task.spec.robot)
    spec.option.timestep = 1.0 / HAPTIC_RATE_HZ
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    model = spec.compile()
    driver = LimitAvoidingSimDriver(model, handle_site=tool_site(task))
    driver.set_joint_positions(np.asarray(scene.home.q, float))
    return driver


def _udp_driver(controller, key_file, lockstep: bool = False):
    from haptics.drivers.lockstep import LockstepUdpDriver
    from haptics.drivers.udp import UdpDriver

    if controller is None:
        raise SessionError("controller: the udp robot needs the controller's address (host, port)")
    if key_file is None:
        raise SessionError("key: the udp robot needs the link's HMAC key file (--key)")
    driver = (LockstepUdpDriver if lockstep else UdpDriver)(controller, key_file)
    driver.wait_for_state(timeout_s=UDP_FIRST_STATE_S)  # the session starts from the arm's real pose
    return driver


UDP_FIRST_STATE_S = 10.0


def _hold_from_start(driver, state, tool: Tool, held_base: np.ndarray) -> None:
    """Start with the tool at the held site (a drawer handle, a crate's handle, a harness rope):
    IK for the flange with its start orientation or pointing down, whichever leaves the joints the
    most room; the start pose stays if the arm cannot get there."""
    best = held_start_q(np.asarray(state.q, float), (np.asarray(state.flange_quat, float), np.asarray(DOWN_QUAT)),
                         np.asarray(tool.offset_m, float), np.asarray(held_base, float))
    if best is not None:
        driver.set_joint_positions(best)


def _wrench_processor(load: ToolLoad) -> WrenchProcessor:
    """The hand wrench from the raw sensor load, the tool's weight `load` taken out; a NaN sample
    flagged (a safety trip), not raised."""
    return WrenchProcessor(WrenchProcessing(tool=load, on_nan="flag"))


def tool_load(task, driver=None) -> ToolLoad:
    """The mass and centre of mass below the wrist F/T sensor (sensor frame): from the simulated
    arm's model (`driver`'s, where it has one), else from the task's own model of the arm and tool,
    as on a real arm (whose link reports no masses), so the tool's weight is not felt as a hand's
    force when the flange turns (the approach turns it)."""
    import mujoco

    model, data = getattr(driver, "model", None), getattr(driver, "data", None)
    if model is None:
        from tasks.compile import robot_spec

        model = robot_spec(task.spec.robot).compile()
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
    flange = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot/flange")
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "robot/ft_site")
    mass = float(model.body_subtreemass[flange])
    rot = data.site_xmat[site].reshape(3, 3)
    com = rot.T @ (data.subtree_com[flange] - data.site_xpos[site])
    return ToolLoad(mass, tuple(float(c) for c in com))
