"""A real arm's tool brought to a task's held site before its session starts (`build(..., approach=True)`).

In simulation IK places the arm at the held site. A real arm starts where it is, and an object
coupled to the tool from the first tick (a drawer's handle, a harness rope) would pull it there
through its stiff coupling, so such a task is refused while the tool is away. The approach moves
it there instead, as a robot's move to a start pose does: the joints stream to the pose the
simulation would start from (the same IK: `held_start_q`, here also trying the task's
home orientation), along a minimum-jerk path slow enough that the tool point never passes
`APPROACH_SPEED_M_S`. Each set-point goes through a `SafetyMonitor` with the task's and patient's
limits, the force limit lowered to `APPROACH_FORCE_N`: a hand on the arm, or anything it meets,
stops it. The person's hand should be off the handle meanwhile: the arm moves by itself.

It ends with the tool within `ARRIVED_M` of the site and the arm holding, or it stops, holding,
with an `ApproachError` (the session's `SessionError`) that says why and how far the tool still was.
The hand force is the sensor's load tared where the approach starts, less the tool's weight as the
task models the tool (`runtime.tool_load`): as the flange turns, the weight's share on each sensor
axis changes (by up to twice the weight), and a tool heavier than its model says is felt by that
much (a safe stop, its force named, where the difference reaches the approach's force limit).
"""
from __future__ import annotations

import contextlib
import math
from dataclasses import replace

import numpy as np

from haptics.drivers.base import Command, DriverLost
from haptics.robot.rotations import quat_to_matrix
from haptics.safety import SafetyLimits, SafetyMonitor

from .body import minimum_jerk
from .realtime import for_the_loop, realtime_clock

APPROACH_SPEED_M_S = 0.1  # the tool's top speed: a slow, visible move (ISO 10218-1's reduced speed is 0.25 m/s)
APPROACH_JOINT_SPEED_RAD_S = 0.5  # and the joints'
APPROACH_FORCE_N = 20.0  # a touch on the arm, not a push: the approach stops (ISO/TS 15066 allows far more)
APPROACH_MAX_M = 0.8  # further than this a person jogs the arm nearer first: a long move alone is not ours to make
ARRIVED_M = 0.005
SETTLE_S = 2.0  # after the path's end, for the servo to close the last millimetres
MIN_JERK_PEAK = minimum_jerk(0.5)[1]  # a minimum-jerk move's top speed over its mean speed (1.875)
_PATH_SAMPLES = 64
DOWN_QUAT = (0.0, 1.0, 0.0, 0.0)  # flange z (the approach) pointing down


class ApproachError(ValueError):
    """The approach refused or stopped (the arm holding): why, and how far the tool still was."""


def approach(driver, held, tool_offset, quats, limits: SafetyLimits, processor, site: str, realtime: bool,
             rate_hz: float = 1000.0) -> float:
    """Move the tool point (`tool_offset` from the flange, flange frame) to `held` (the held site
    `site`, base frame) on `driver`, ending with the flange at one of `quats` (wxyz, tried in
    order with the flange's own first). `processor`: a fresh `WrenchProcessor`. `realtime`: paced
    against the wall clock (a real controller), else as fast as the driver answers (lockstep).
    Returns the distance left; raises `ApproachError`, the arm holding, when the site is too far or
    out of reach, or the approach is touched, lost, or does not arrive."""
    state = driver.read()
    q0, offset, held = np.asarray(state.q, float), np.asarray(tool_offset, float), np.asarray(held, float)
    left = _distance(state, offset, held)
    if left <= ARRIVED_M:
        return left
    where = f"the held site {site!r}"
    if left > APPROACH_MAX_M:
        raise ApproachError(f"robot: the tool is {left:.3f} m from {where}; the approach moves it at most "
                           f"{APPROACH_MAX_M:g} m: jog the arm nearer first")
    q1 = held_start_q(q0, (np.asarray(state.flange_quat, float), *quats), offset, held)
    if q1 is None:
        raise ApproachError(f"robot: {where} is out of the arm's reach from where it is (the tool {left:.3f} m "
                           "from it): jog the arm nearer first")
    seconds = _duration(q0, q1, offset)
    safety = SafetyMonitor(replace(limits, max_force_n=min(limits.max_force_n, APPROACH_FORCE_N),
                                   max_tool_speed_m_s=min(limits.max_tool_speed_m_s, 2.0 * APPROACH_SPEED_M_S)))
    try:
        left, force = _stream(driver, q0, q1, seconds, offset, held, safety, processor, realtime, rate_hz)
    except (DriverLost, OSError) as err:
        raise ApproachError(f"robot: the approach to {where} stopped: the link was lost ({err})") from err
    stopped = f"with the tool {left:.3f} m from {where}; the arm holds"
    if safety.tripped is not None:
        felt = f" (a force of {force:.1f} N at the tool; the approach stops at {APPROACH_FORCE_N:g} N)" \
            if safety.tripped == "force" else ""
        raise ApproachError(f"robot: the approach stopped: safety tripped {safety.tripped!r}{felt}, {stopped}")
    if left > ARRIVED_M:
        raise ApproachError(f"robot: the approach did not arrive within {seconds + SETTLE_S:.1f} s, {stopped}")
    return left


def _stream(driver, q0, q1, seconds, offset, held, safety, processor, realtime, rate_hz):
    """The set-points q0 -> q1 (minimum jerk over `seconds`), one per tick, each checked by
    `safety`, until the tool is within ARRIVED_M after the path's end, a trip, or SETTLE_S more.
    Returns (the distance left, the hand force's magnitude at the end); the last command a hold."""
    dt = 1.0 / rate_hz
    restart_clock = getattr(driver, "restart_clock", None)  # a driver on simulated time (lockstep):
    if restart_clock is not None:  # the approach's ticks count from now, and the session's after them
        restart_clock()
    # on the wall clock, paced as a session's loop is (gc off, pinned, SCHED_FIFO where allowed) and
    # put back after: a collection or a busy machine would otherwise hold a tick up by milliseconds.
    # Set up first: its full collection takes 0.1-0.25 s, a silence the link is then asked afresh after
    t = 0.0
    with for_the_loop() if realtime else contextlib.nullcontext():
        try:
            if realtime and hasattr(driver, "resume"):
                driver.resume()  # the build's silence before it: the link asked afresh
            state = driver.read()
            processor.tare(state.wrench_sensor, quat_to_matrix(state.flange_quat))
            safety.enable(0.0)
            # the clock starts now: started before the resume's wait for a fresh state (or before the
            # set-up's collection), its first ticks would catch up back to back on that one state, and
            # three checks of one stamp trip stale_sensor (and after a stall the path goes on from
            # where the wall clock is: set-points back to back on one state would trip it too)
            clock = realtime_clock(dt, skip_missed=True) if realtime else None
            left, force, i = _distance(state, offset, held), 0.0, 0
            while i < int(math.ceil((seconds + SETTLE_S) * rate_hz)):
                if clock is not None:
                    late = clock.wait()
                    i = clock.i
                    safety.note_lateness(i * dt, late, clock.missed, dt)  # a long stall holds
                else:
                    i += 1
                t = i * dt
                driver.advance_to(t)
                state = driver.read()
                try:  # a sample the processor refuses or flags is a sensor fault: safety trips "nan"
                    hand = np.asarray(processor.step_quat(state.wrench_sensor, state.flange_quat), dtype=float)
                    fault = bool(getattr(processor, "faulted", False)) or not np.all(np.isfinite(hand))
                except ValueError:
                    hand, fault = np.full(6, np.nan), True
                force = float(np.linalg.norm(hand[:3])) if not fault else math.nan
                s = min(1.0, t / seconds)
                target = q0 + (q1 - q0) * minimum_jerk(s)[0]
                driver.send(safety.check_values(t, "joint_position", target, hand, state.flange_pos,
                                                state.flange_twist, state.q, state.dq, state.stamp, fault))
                left = _distance(state, offset, held)
                if safety.tripped is not None or (s >= 1.0 and left <= ARRIVED_M):
                    break
        finally:  # (a hold, then the set-up put back)
            try:
                driver.send(Command.hold())
                driver.advance_to(t + dt)  # (a lockstep controller steps on it)
            except (DriverLost, OSError):
                pass  # a lost controller holds by itself
            if restart_clock is not None:
                restart_clock()
    return left, force


def _distance(state, offset, held) -> float:
    tool = np.asarray(state.flange_pos, float) + quat_to_matrix(state.flange_quat) @ offset
    return float(np.linalg.norm(held - tool))


def _duration(q0, q1, offset) -> float:
    """The minimum-jerk move's length (s): its top speeds within APPROACH_SPEED_M_S for the tool
    point along the path (its length sampled by the arm's kinematics) and APPROACH_JOINT_SPEED_RAD_S
    for every joint; one second at least."""
    from haptics.robot import SIA5, build_pinocchio, flange_pose

    model = build_pinocchio(SIA5)
    data = model.createData()
    points = []
    for s in np.linspace(0.0, 1.0, _PATH_SAMPLES):
        pos, quat = flange_pose(model, data, q0 + (q1 - q0) * s)
        points.append(pos + quat_to_matrix(quat) @ offset)
    # the tool's fastest stretch of the path, per unit of path parameter: the top speed is that
    # times the minimum jerk's peak rate of the parameter, MIN_JERK_PEAK / seconds
    per_unit = float(np.max(np.linalg.norm(np.diff(points, axis=0), axis=1))) * (_PATH_SAMPLES - 1)
    turn = float(np.max(np.abs(q1 - q0)))
    return max(1.0, MIN_JERK_PEAK * per_unit / APPROACH_SPEED_M_S, MIN_JERK_PEAK * turn / APPROACH_JOINT_SPEED_RAD_S)


_HELD_START: dict = {}  # (start q, flange quats, tool offset, held point) bytes -> joint angles or None


def held_start_q(q, quats, tool_offset, held_base):
    """The joint angles that put the tool at a held site (the start of a session that holds it:
    `runtime._hold_from_start` in sim, `approach` on a real arm), kept per input: every session of a study
    builds from the same start, and the search (restarts, margins) costs more than the rest of a
    build. quats: the flange orientations (wxyz) to try, in order."""
    quats = tuple(np.asarray(quat, float) for quat in quats)
    key = b"".join(a.tobytes() for a in (q, *quats, tool_offset, held_base))
    if key not in _HELD_START:
        if len(_HELD_START) >= 64:
            _HELD_START.clear()
        _HELD_START[key] = _search_held_start_q(q, quats, tool_offset, held_base)
    found = _HELD_START[key]
    return None if found is None else found.copy()


def _search_held_start_q(q, quats, tool_offset, held_base):
    from haptics.robot.rotations import quat_to_matrix as rotation_matrix
    from haptics.robot import SIA5, build_pinocchio, inverse_kinematics

    model = build_pinocchio(SIA5)
    lower, upper = np.asarray(SIA5.lower), np.asarray(SIA5.upper)
    best, room = None, -np.inf
    for quat in quats:
        target = held_base - rotation_matrix(quat) @ tool_offset
        for margin in (0.3, 0.15, 0.0):  # rad: as far inside the joint ranges as the arm allows
            lo, hi = lower + margin, upper - margin
            fit = inverse_kinematics(model, target, quat, q0=np.clip(q, lo, hi), restarts=8,
                                     lower=lo, upper=hi, posture=(lo + hi) / 2)
            if fit.success:
                free = float(np.min(np.minimum(fit.q - lower, upper - fit.q)))
                if free > room:
                    best, room = fit.q, free
                break
    return None if best is None else np.array(best, float)
