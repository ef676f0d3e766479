"""The session's per-tick float math in compiled calls (numba, cached on disk): the virtual hand's
impedance step (`Hand.step`), a reach plan's minimum-jerk reference (`Reach.reference`), the
humans' push on the simulated arm (`Session._push`), the tool's world point for the goals
(`Session._goals_tick`), the virtual patient's arm markers (`ArmModel.markers`) and the record
row packed straight into the ring's slot (`SessionRecorder.tick`).

Imported where those objects are built (never by `import studio`), and each kernel is called once
there, so numba compiles (or loads its disk cache) at construction, not on the first haptic tick.
Each kernel does the Python float math it replaced, operation for operation and in the same order
(no fastmath), on preallocated float64 arrays bound at construction.

Layouts:
- hand params (HAND_PARAMS,): k, b, k_axial, b_axial, axis (3), has_axis (0/1), ki, strength,
  fatigue_per_min, noise_n; hand state (HAND_STATE,): learnt (3), work_s, effort_n_s.
- reach table (n, 9): t0, t_move_end, t_end, a (3), b (3) per segment; reach state (4,): segment
  index, repeat (0/1), loop_from, loop start time.
- arm params (7,): rest (3), up (3), swivel_rest; arm state (2,): effort, has_effort (0/1).
"""
from __future__ import annotations

import math

from numba import njit, types

from haptics._kernel_math import norm3, py_max, py_min

from .body import EASY_REACH, FOREARM_M, POSTURE_TIME_S, SHRUG_M_PER_N, SWIVEL_PER_N, UPPER_ARM_M
from studio.recording.ring import claim_slot as _claim_slot_py, publish_slot as _publish_slot_py

from .body import minimum_jerk as _minimum_jerk_py

HAND_PARAMS, HAND_STATE = 12, 5
K, B, K_AXIAL, B_AXIAL, AXIS, HAS_AXIS, KI, STRENGTH, FATIGUE, NOISE = 0, 1, 2, 3, 4, 7, 8, 9, 10, 11
LEARNT, WORK_S, EFFORT = 0, 3, 4

minimum_jerk = njit(cache=True)(_minimum_jerk_py)  # the one definition, `studio.session.body.minimum_jerk`
# the ring's claim and publish, the one definition `studio.recording.ring` (`RingWriter.claim`, `.publish`)
claim_slot, publish_slot = njit(cache=True)(_claim_slot_py), njit(cache=True)(_publish_slot_py)

# The kernels behind public methods (`Hand.step`, `ArmModel.markers`) have explicit signatures: any
# float64 vector (read-only or strided too) is taken as it is, anything else is a TypeError (the
# caller converts and calls again), and a call never compiles a new specialisation on a tick.
_IN = types.Array(types.float64, 1, "A", readonly=True)
_OUT = types.float64[::1]


@njit(cache=True)
def _spring(p, e0, e1, e2, r0, r1, r2):
    """The hand's spring-damper force for a position error e and rate r (`Hand._spring`)."""
    k, b = p[K], p[B]
    if p[HAS_AXIS] == 0.0:
        return k * e0 + b * r0, k * e1 + b * r1, k * e2 + b * r2
    a0, a1, a2 = p[AXIS], p[AXIS + 1], p[AXIS + 2]
    ea, ra = e0 * a0 + e1 * a1 + e2 * a2, r0 * a0 + r1 * a1 + r2 * a2
    c = p[K_AXIAL] * ea + p[B_AXIAL] * ra
    return (k * (e0 - ea * a0) + b * (r0 - ra * a0) + c * a0, k * (e1 - ea * a1) + b * (r1 - ra * a1) + c * a1,
            k * (e2 - ea * a2) + b * (r2 - ra * a2) + c * a2)


@njit(cache=True)
def _max_force(p, work_s):
    return p[STRENGTH] * py_max(0.2, 1.0 - p[FATIGUE] * work_s / 60.0)


@njit(types.void(types.float64, _IN, _IN, _IN, _IN, _IN, types.boolean, types.float64[:, ::1], types.int64, _IN,
                 types.boolean, types.boolean, _OUT, _OUT, _OUT), cache=True)
def hand_step(dt, x, v, x_ref, v_ref, press, use_press, noise, row, extra, use_extra, active, p, s, out):
    """One `Hand.step`: the force on the handle into out (3,), the state s updated. noise: the
    hand's block of standard normals (row `row` is this tick's, scaled by noise_n as numpy's
    `normal(0, noise_n)` does); extra (3,): the tremor's force when use_extra."""
    if x.shape[0] != 3 or v.shape[0] != 3 or x_ref.shape[0] != 3 or v_ref.shape[0] != 3 or press.shape[0] != 3 \
            or extra.shape[0] != 3:
        raise ValueError("hand: positions, velocities and forces must have 3 values")
    e0, e1, e2 = x_ref[0] - x[0], x_ref[1] - x[1], x_ref[2] - x[2]
    f0, f1, f2 = _spring(p, e0, e1, e2, v_ref[0] - v[0], v_ref[1] - v[1], v_ref[2] - v[2])
    l0, l1, l2 = s[LEARNT], s[LEARNT + 1], s[LEARNT + 2]
    f0, f1, f2 = f0 + l0, f1 + l1, f2 + l2
    if use_press:
        f0, f1, f2 = f0 + press[0], f1 + press[1], f2 + press[2]
    ki = p[KI]
    if ki != 0.0:
        g0, g1, g2 = _spring(p, e0, e1, e2, 0.0, 0.0, 0.0)
        l0, l1, l2 = l0 + ki * g0 * dt, l1 + ki * g1 * dt, l2 + ki * g2 * dt
        scale = py_min(1.0, _max_force(p, s[WORK_S]) / py_max(norm3(l0, l1, l2), 1e-9))
        s[LEARNT], s[LEARNT + 1], s[LEARNT + 2] = l0 * scale, l1 * scale, l2 * scale
    sd = p[NOISE]
    if sd != 0.0:
        f0 += 0.0 + sd * noise[row, 0]
        f1 += 0.0 + sd * noise[row, 1]
        f2 += 0.0 + sd * noise[row, 2]
    if use_extra:
        f0, f1, f2 = f0 + extra[0], f1 + extra[1], f2 + extra[2]
    limit = _max_force(p, s[WORK_S])
    norm = norm3(f0, f1, f2)
    if norm > limit:
        f0, f1, f2 = f0 * (limit / norm), f1 * (limit / norm), f2 * (limit / norm)
    if not active:
        f0, f1, f2 = 0.0, 0.0, 0.0
    s[WORK_S] += dt
    s[EFFORT] += norm3(f0, f1, f2) * dt
    out[0], out[1], out[2] = f0, f1, f2


@njit(cache=True)
def reach_reference(t, table, state, out):
    """`Reach.reference` at time t: position into out[:3], velocity into out[3:]; returns the
    segment's index (its feedforward force is the caller's)."""
    n = table.shape[0]
    i = int(state[0])
    end, loop_t0 = table[n - 1, 2], state[3]
    if state[1] != 0.0 and t >= end and end > loop_t0:
        t = loop_t0 + (t - loop_t0) % (end - loop_t0)
        if t < table[i, 0]:
            i = int(state[2])
    while i < n - 1 and t >= table[i, 2]:
        i += 1
    state[0] = i
    t0, t1 = table[i, 0], table[i, 1]
    if t <= t0:
        for k in range(3):
            out[k] = table[i, 3 + k]
            out[3 + k] = 0.0
        return i
    s, ds = minimum_jerk((t - t0) / (t1 - t0))
    rate = ds / (t1 - t0)
    for k in range(3):
        d = table[i, 6 + k] - table[i, 3 + k]
        out[k] = table[i, 3 + k] + d * s
        out[3 + k] = d * rate
    return i


@njit(types.void(types.Array(types.float64, 2, "A", readonly=True), _IN, _IN, _OUT), cache=True)
def push_wrench(rot, f, g, out):
    """out (6,): rot @ (f + g), then no torque (the humans' force in the driver's axes)."""
    if f.shape[0] != 3 or g.shape[0] != 3 or rot.shape[0] != 3 or rot.shape[1] != 3:
        raise ValueError("push: the forces must have 3 values and the rotation 3 x 3")
    f0, f1, f2 = f[0] + g[0], f[1] + g[1], f[2] + g[2]
    for i in range(3):
        out[i] = rot[i, 0] * f0 + rot[i, 1] * f1 + rot[i, 2] * f2
        out[3 + i] = 0.0


@njit(types.void(_IN, _IN, types.float64, _OUT, _OUT, _OUT), cache=True)
def arm_markers(hand, force, dt, p, s, out):
    """`ArmModel.markers`: hand, elbow, shoulder (9,) into out; s holds the effort's low-pass."""
    if hand.shape[0] != 3 or force.shape[0] != 3:
        raise ValueError("arm: the hand's position and force must have 3 values")
    h0, h1, h2 = hand[0], hand[1], hand[2]
    magnitude = norm3(force[0], force[1], force[2])
    if s[1] == 0.0:
        effort = magnitude
    else:
        effort = s[0] + (magnitude - s[0]) * py_min(1.0, dt / POSTURE_TIME_S)
    s[0], s[1] = effort, 1.0
    reach = UPPER_ARM_M + FOREARM_M
    u0, u1, u2 = p[3], p[4], p[5]
    c0, c1, c2 = p[0] + u0 * SHRUG_M_PER_N * effort, p[1] + u1 * SHRUG_M_PER_N * effort, \
        p[2] + u2 * SHRUG_M_PER_N * effort
    t0, t1, t2 = h0 - c0, h1 - c1, h2 - c2
    d = norm3(t0, t1, t2)
    x0, x1, x2 = t0 / d, t1 / d, t2 / d
    if d > EASY_REACH * reach:  # lean in: the shoulder follows the hand
        lean = d - EASY_REACH * reach
        c0, c1, c2 = c0 + x0 * lean, c1 + x1 * lean, c2 + x2 * lean
        d = EASY_REACH * reach
    cos_a = (UPPER_ARM_M ** 2 + d ** 2 - FOREARM_M ** 2) / (2 * UPPER_ARM_M * d)
    a = math.acos(py_min(1.0, py_max(-1.0, cos_a)))
    along = -(u0 * x0 + u1 * x1 + u2 * x2)
    w0, w1, w2 = -u0 - along * x0, -u1 - along * x1, -u2 - along * x2
    length = norm3(w0, w1, w2)
    w0, w1, w2 = w0 / length, w1 / length, w2 / length
    y0, y1, y2 = x1 * w2 - x2 * w1, x2 * w0 - x0 * w2, x0 * w1 - x1 * w0
    swivel = p[6] + SWIVEL_PER_N * effort
    cs, sn, ca, sa = math.cos(swivel), math.sin(swivel), math.cos(a), math.sin(a)
    out[0], out[1], out[2] = h0, h1, h2
    out[3] = c0 + UPPER_ARM_M * (ca * x0 + sa * (cs * w0 + sn * y0))
    out[4] = c1 + UPPER_ARM_M * (ca * x1 + sa * (cs * w1 + sn * y1))
    out[5] = c2 + UPPER_ARM_M * (ca * x2 + sa * (cs * w2 + sn * y2))
    out[6], out[7], out[8] = c0, c1, c2


@njit(cache=True)
def _put(row, at, values, n):
    for k in range(n):
        row[at + k] = values[k]
    return at + n


@njit(types.void(types.float64[:, ::1], types.int64, types.float64, _IN, _IN, _IN, _IN, _IN, _IN, _IN, _IN,
                 _IN, _IN, _IN, _IN, _IN, types.float64, types.boolean, types.float64, _IN, types.int64), cache=True)
def pack_row(rows, i, t, tool_position, tool_velocity, q, sent, wrench, hand, contact, patient_force,
             therapist_at, therapist_along, therapist_s, therapist_force, assist_force, progress, hold, lateness,
             markers, width):
    """The record row of one tick into rows[i]: t, then `studio.session.record.SIGNALS` in order
    (width values; the command, hand and contact wrenches give their first 3, the linear part;
    the tool's position and velocity are also the patient's; a command of fewer than 3 values (a
    hold has none) gives zeros; hold gives 1.0 or 0.0). The therapist's position is therapist_at +
    therapist_along * therapist_s[0] (a grasped handle on its rail: `PrismaticObject.handle_position`'s
    arithmetic) where therapist_along has values, else therapist_at (`Scenario.therapist_parts`).
    A ValueError if they do not fill `width` exactly, or the slot cannot hold them."""
    if hand.shape[0] < 3 or contact.shape[0] < 3:
        raise ValueError("record: the hand and contact wrenches need their 3 linear values")
    along = therapist_along.shape[0] != 0
    if along and (therapist_at.shape[0] != 3 or therapist_along.shape[0] != 3 or therapist_s.shape[0] < 1):
        raise ValueError("record: the therapist's rail needs a point, an axis (3 values each) and its position")
    n = 2 * (tool_position.shape[0] + tool_velocity.shape[0]) + q.shape[0] + 9 + wrench.shape[0] \
        + patient_force.shape[0] + therapist_at.shape[0] + therapist_force.shape[0] + assist_force.shape[0] \
        + 3 + markers.shape[0]
    if n != width or width + 1 > rows.shape[1] or i < 0 or i >= rows.shape[0]:
        raise ValueError("record: the tick's signals do not fill the row's width")
    row = rows[i]
    row[0] = t
    at = _put(row, 1, tool_position, tool_position.shape[0])
    at = _put(row, at, tool_velocity, tool_velocity.shape[0])
    at = _put(row, at, q, q.shape[0])
    if sent.shape[0] < 3:
        row[at], row[at + 1], row[at + 2] = 0.0, 0.0, 0.0
        at += 3
    else:
        at = _put(row, at, sent, 3)
    at = _put(row, at, wrench, wrench.shape[0])
    at = _put(row, at, hand, 3)
    at = _put(row, at, contact, 3)
    at = _put(row, at, tool_position, tool_position.shape[0])
    at = _put(row, at, tool_velocity, tool_velocity.shape[0])
    at = _put(row, at, patient_force, patient_force.shape[0])
    if along:
        s = therapist_s[0]
        for k in range(3):
            row[at + k] = therapist_at[k] + therapist_along[k] * s
        at += 3
    else:
        at = _put(row, at, therapist_at, therapist_at.shape[0])
    at = _put(row, at, therapist_force, therapist_force.shape[0])
    at = _put(row, at, assist_force, assist_force.shape[0])
    row[at], row[at + 1], row[at + 2] = progress, 1.0 if hold else 0.0, lateness
    _put(row, at + 3, markers, markers.shape[0])


@njit(types.int64(types.int64[::1], types.Array(types.uint64, 1, "A"), types.float64[:, ::1],
                  types.float64, _IN, _IN, _IN, _IN, _IN, _IN, _IN, _IN, _IN, _IN, _IN, _IN, _IN, types.float64,
                  types.boolean, types.float64, _IN, types.int64), cache=True)
def record_row(ring, counters, rows, t, tool_position, tool_velocity, q, sent, wrench, hand, contact,
               patient_force, therapist_at, therapist_along, therapist_s, therapist_force, assist_force, progress,
               hold, lateness, markers, width):
    """One tick's record row into the ring (`SessionRecorder.tick`): the next slot claimed as
    `RingWriter.claim` does (ring: the writer's `slot_state`; counters: the segment's), the row
    packed there (`pack_row`, the arguments after ring and counters) and, where the row is those
    signals alone, handed to the recorder as `RingWriter.publish` does (a row with more columns,
    a telerobot's, is published by the caller once it has filled them). Returns the slot's
    index, or -1 (the ring full: the row dropped and counted)."""
    i = claim_slot(ring, counters)
    if i < 0:
        return -1
    pack_row(rows, i, t, tool_position, tool_velocity, q, sent, wrench, hand, contact, patient_force, therapist_at,
             therapist_along, therapist_s, therapist_force, assist_force, progress, hold, lateness, markers, width)
    if rows.shape[1] == width + 1:
        publish_slot(ring, counters)
    return i


@njit(cache=True)
def _affine3(pos, rot, x, out):
    if pos.shape[0] != 3 or x.shape[0] != 3 or out.shape[0] != 3 or rot.shape[0] != 3 or rot.shape[1] != 3:
        raise ValueError("frame: points must have 3 values and the rotation 3 x 3")
    x0, x1, x2 = x[0], x[1], x[2]
    for i in range(3):
        out[i] = pos[i] + (rot[i, 0] * x0 + rot[i, 1] * x1 + rot[i, 2] * x2)


@njit(types.void(_IN, types.Array(types.float64, 2, "A", readonly=True), _IN, types.float64[:]), cache=True)
def affine3(pos, rot, x, out):
    """out (3,) = pos + rot @ x (a base-frame point in the world frame), row sums in order."""
    _affine3(pos, rot, x, out)


@njit(types.void(types.float64[:], types.Array(types.int64, 1, "A", readonly=True), _IN, _IN,
                 types.Array(types.float64, 2, "A", readonly=True), _IN, types.float64[:]), cache=True)
def goals_frame(qpos, arm_qpos, q, base_pos, base_rot, tool_position, tool_pos):
    """The goals' view of the arm (`Session._goals_tick`): qpos[arm_qpos] = q (as numpy's indexed
    assignment: an IndexError for an index out of range, a ValueError for another count of
    values), then tool_pos (3,) = base_pos + base_rot @ tool_position (`affine3`)."""
    n = arm_qpos.shape[0]
    for k in range(n):
        if arm_qpos[k] < -qpos.shape[0] or arm_qpos[k] >= qpos.shape[0]:
            raise IndexError("goals: an arm joint's qpos address is out of range")
    if q.shape[0] != n and q.shape[0] != 1:
        raise ValueError("goals: the arm's joint angles do not match its qpos addresses")
    for k in range(n):
        j = arm_qpos[k]
        qpos[j if j >= 0 else j + qpos.shape[0]] = q[k if q.shape[0] == n else 0]
    _affine3(base_pos, base_rot, tool_position, tool_pos)


@njit(types.void(_IN, types.Array(types.float64, 2, "A", readonly=True), _IN, _IN, types.float64[:], types.boolean,
                 types.float64[:]), cache=True)
def offset_point(base_pos, base_rot, position, offset, out, copy, copy_out):
    """out (3,) = (base_pos + base_rot @ position) + offset (`affine3`, then the offset added); with
    `copy` the result into copy_out (3,) too (`CrateScenario.mirror`)."""
    if offset.shape[0] != 3 or (copy and copy_out.shape[0] != 3):
        raise ValueError("offset: points must have 3 values")
    _affine3(base_pos, base_rot, position, out)
    for k in range(3):
        out[k] += offset[k]
        if copy:
            copy_out[k] = out[k]
