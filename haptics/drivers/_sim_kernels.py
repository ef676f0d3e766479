"""The sim driver's per-step math in compiled calls (numba, cached on disk): the robot controller's
servo between two `mj_step`s (joint rates from a twist by damped least squares on the flange
Jacobian, with the limit-avoiding self-motion and a free rotation; the pose servo; the clamped
targets; the velocity loop and gravity model; the patient's wrench moved to the centre of mass) in
one call, and the base-frame sample `read()` returns in another.

Imported by `SimDriver` on construction, so importing `haptics` does not load numba.

The MuJoCo routines the driver used between its C calls are spelled out here in MuJoCo's own
operation order (`mj_jac` for a site, `mj_objectVelocity` in world axes, `mju_mat2Quat`,
`mju_mulMatTMat`, `mju_mulMatTVec3`, `mju_mulQuat`, `mju_cholFactor`/`mju_cholSolve` with
`mju_dot`'s order of additions), so they give MuJoCo's numbers (to the last bit, but for the
Cholesky solve, whose long rows MuJoCo may update vectorised); `mj_step` stays MuJoCo's.

Layouts (built by `SimDriver`):
- idx (int64): I_* below: command mode, free-rotation mode, flags, body/site ids, sensor addresses
- joints (4, n) int64: actuator ids, qpos addresses, dof addresses, 1 where the dof moves the flange
- par (float64): P_* below: damping^2, pose time constant and speed cap, null gain, free axis
- jpar (5, n): ctrl low, ctrl high, servo damping, range middle, range half width
- jstate (3, n): the position target, the sampled q and dq (the state before the last step)
- values (7,): the command's values (the first 6 for a twist), patient (6,): world wrench at the handle
- jac (6, n): the flange Jacobian's arm columns (linear rows, then angular), overwritten per step
- scratch (SCRATCH,): S_* below
- out (OUT,): read's sample, O_* below

`send` takes a command in one call too (`accept_command`), and `set_patient_wrench` the virtual
patient's push (`take_patient_wrench`).
"""
from __future__ import annotations

import math

from numba import njit, types

from .._kernel_calls import f8_1, f8_2, i8_1, i8_2
from .._kernel_math import all_finite

# command modes (idx[I_MODE]); MODE_CODES maps `Command.mode` to them
HOLD, JOINT_VELOCITY, JOINT_POSITION, CARTESIAN_VELOCITY, CARTESIAN_POSITION = range(5)
MODE_CODES = {"hold": HOLD, "joint_velocity": JOINT_VELOCITY, "joint_position": JOINT_POSITION,
              "cartesian_velocity": CARTESIAN_VELOCITY, "cartesian_position": CARTESIAN_POSITION}
# free-rotation modes (idx[I_FREE])
FREE_NONE, FREE_AXIS, FREE_ALL = range(3)

(I_MODE, I_FREE, I_LIMITS, I_GRAVITY, I_BASE, I_FLANGE, I_FLANGE_BODY, I_FLANGE_ROOT, I_FLANGE_MOVES,
 I_HANDLE, I_HANDLE_BODY, I_FORCE, I_TORQUE) = range(13)
IDX = 13
J_ACT, J_QPOS, J_DOF, J_CHAIN = range(4)
P_DAMPING_SQ, P_TIME_CONSTANT, P_MAX_SPEED, P_NULL_GAIN, P_FREE_AXIS = 0, 1, 2, 3, 4  # free axis: 3 numbers
PAR = 7
JP_LO, JP_HI, JP_SERVO, JP_MID, JP_HALF = range(5)
JS_TARGET, JS_Q, JS_DQ = range(3)
MAX_JOINTS = 16
S_A, S_RHS, S_Y, S_V, S_TWIST, S_REL = 0, 36, 42, 48, 54, 60  # 6 x 6, 6, 6, 6, 6, 3 x 3
S_RATE, S_GRAD = 72, 72 + MAX_JOINTS
SCRATCH = 72 + 2 * MAX_JOINTS
O_Q, O_DQ, O_WRENCH, O_POS, O_QUAT, O_TWIST = 0, MAX_JOINTS, 2 * MAX_JOINTS, 2 * MAX_JOINTS + 6, 2 * MAX_JOINTS + 9, \
    2 * MAX_JOINTS + 13
OUT = 2 * MAX_JOINTS + 19

MINVAL = 1e-15  # MuJoCo's mjMINVAL


@njit(cache=True)
def div(a, b):
    """a / b with IEEE's result for b == 0 (inf or NaN, as numpy and C give), where numba's default
    error model would raise."""
    if b != 0.0:
        return a / b
    if a != a or a == 0.0:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


@njit(cache=True)
def mju_dot(a, a0, b, b0, n):
    """sum a[a0 + i] * b[b0 + i], i < n, in `mju_dot`'s order of additions (four partial sums)."""
    res = 0.0
    i = 0
    if n >= 4:
        r0 = r1 = r2 = r3 = 0.0
        while i <= n - 4:
            r0 += a[a0 + i] * b[b0 + i]
            r1 += a[a0 + i + 1] * b[b0 + i + 1]
            r2 += a[a0 + i + 2] * b[b0 + i + 2]
            r3 += a[a0 + i + 3] * b[b0 + i + 3]
            i += 4
        res = (r0 + r2) + (r1 + r3)
    rest = n - i
    if rest == 3:
        res += a[a0 + i] * b[b0 + i] + a[a0 + i + 1] * b[b0 + i + 1] + a[a0 + i + 2] * b[b0 + i + 2]
    elif rest == 2:
        res += a[a0 + i] * b[b0 + i] + a[a0 + i + 1] * b[b0 + i + 1]
    elif rest == 1:
        res += a[a0 + i] * b[b0 + i]
    return res


@njit(cache=True)
def chol_solve(mat, n, rhs, out):
    """out = mat^-1 rhs for the symmetric positive definite n x n `mat` (flat, row-major; factored in
    place into its lower Cholesky factor): `mju_cholFactor(mat, 0)` then `mju_cholSolve` (MuJoCo 4's order:
    column by column, multiplying by the diagonal's inverse). Returns the factor's rank (n unless a pivot fell
    below 0)."""
    rank = n
    for j in range(n):
        tmp = mat[j * (n + 1)]
        if j:
            tmp -= mju_dot(mat, j * n, mat, j * n, j)
        deficient = tmp < 0.0
        if deficient:
            tmp = 0.0
            rank -= 1
        mat[j * (n + 1)] = math.sqrt(tmp)
        if deficient:
            for i in range(j + 1, n):
                mat[i * n + j] = 0.0
        else:
            tmp = div(1.0, mat[j * (n + 1)])
            for i in range(j + 1, n):
                mat[i * n + j] = (mat[i * n + j] - mju_dot(mat, i * n, mat, j * n, j)) * tmp
    for i in range(n):
        out[i] = rhs[i]
    for i in range(n):  # forward substitution, L out = rhs, column by column
        out[i] *= div(1.0, mat[i * (n + 1)])
        for j in range(i + 1, n):
            out[j] -= mat[j * n + i] * out[i]
    for i in range(n - 1, -1, -1):  # backward substitution, L^T out = out, column by column
        out[i] *= div(1.0, mat[i * (n + 1)])
        for j in range(i):
            out[j] -= mat[i * n + j] * out[i]
    return rank


@njit(cache=True)
def damped_system(jac, rows, damping_sq, mat):
    """mat (flat rows x rows) = J J^T + damping_sq I for the first `rows` rows of jac."""
    cols = jac.shape[1]
    for i in range(rows):
        for j in range(rows):
            acc = 0.0
            for k in range(cols):
                acc += jac[i, k] * jac[j, k]
            mat[i * rows + j] = acc
        mat[i * (rows + 1)] += damping_sq


@njit(cache=True)
def damped_solve(jac, rhs, damping_sq, scratch, out):
    """out (rows,) = (J J^T + damping_sq I)^-1 rhs, J = jac (rows x cols, rows <= 6)."""
    rows = jac.shape[0]
    damped_system(jac, rows, damping_sq, scratch)
    chol_solve(scratch, rows, rhs, out)


@njit(cache=True)
def mat_t_mat3(a, b, out, o):
    """out[o:o+9] = a^T b for flat 3 x 3 a, b: `mju_mulMatTMat`'s order (rows added in turn, zero
    entries of a skipped)."""
    for k in range(9):
        out[o + k] = 0.0
    for i in range(3):
        for j in range(3):
            t = a[3 * i + j]
            if t != 0.0:
                for k in range(3):
                    out[o + 3 * j + k] += b[3 * i + k] * t


@njit(cache=True)
def mat2quat(mat, m0, quat, q0):
    """quat[q0:q0+4] (w, x, y, z) of the rotation mat[m0:m0+9]: `mju_mat2Quat` (largest component
    first, then normalised as `mju_normalize4`)."""
    m = mat
    if m[m0] + m[m0 + 4] + m[m0 + 8] > 0:
        w = 0.5 * math.sqrt(1 + m[m0] + m[m0 + 4] + m[m0 + 8])
        x = div(0.25 * (m[m0 + 7] - m[m0 + 5]), w)
        y = div(0.25 * (m[m0 + 2] - m[m0 + 6]), w)
        z = div(0.25 * (m[m0 + 3] - m[m0 + 1]), w)
    elif m[m0] > m[m0 + 4] and m[m0] > m[m0 + 8]:
        x = 0.5 * math.sqrt(1 + m[m0] - m[m0 + 4] - m[m0 + 8])
        w = div(0.25 * (m[m0 + 7] - m[m0 + 5]), x)
        y = div(0.25 * (m[m0 + 1] + m[m0 + 3]), x)
        z = div(0.25 * (m[m0 + 2] + m[m0 + 6]), x)
    elif m[m0 + 4] > m[m0 + 8]:
        y = 0.5 * math.sqrt(1 - m[m0] + m[m0 + 4] - m[m0 + 8])
        w = div(0.25 * (m[m0 + 2] - m[m0 + 6]), y)
        x = div(0.25 * (m[m0 + 1] + m[m0 + 3]), y)
        z = div(0.25 * (m[m0 + 5] + m[m0 + 7]), y)
    else:
        z = 0.5 * math.sqrt(1 - m[m0] - m[m0 + 4] + m[m0 + 8])
        w = div(0.25 * (m[m0 + 3] - m[m0 + 1]), z)
        x = div(0.25 * (m[m0 + 2] + m[m0 + 6]), z)
        y = div(0.25 * (m[m0 + 5] + m[m0 + 7]), z)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if norm < MINVAL:
        w, x, y, z = 1.0, 0.0, 0.0, 0.0
    elif abs(norm - 1) > MINVAL:
        inv = 1 / norm
        w, x, y, z = w * inv, x * inv, y * inv, z * inv
    quat[q0], quat[q0 + 1], quat[q0 + 2], quat[q0 + 3] = w, x, y, z


@njit(cache=True)
def flange_jacobian(idx, joints, site_xpos, cdof, subtree_com, jac):
    """jac (6, n): the arm's columns of `mj_jacSite` at the flange (translational rows, then
    rotational), from the current `cdof` and `subtree_com`; a dof off the flange's chain gives 0."""
    site, root = idx[I_FLANGE], idx[I_FLANGE_ROOT]
    o0 = site_xpos[site, 0] - subtree_com[root, 0]
    o1 = site_xpos[site, 1] - subtree_com[root, 1]
    o2 = site_xpos[site, 2] - subtree_com[root, 2]
    for k in range(joints.shape[1]):
        if joints[J_CHAIN, k]:
            c = cdof[joints[J_DOF, k]]
            jac[3, k], jac[4, k], jac[5, k] = c[0], c[1], c[2]
            jac[0, k] = c[3] + (c[1] * o2 - c[2] * o1)
            jac[1, k] = c[4] + (c[2] * o0 - c[0] * o2)
            jac[2, k] = c[5] + (c[0] * o1 - c[1] * o0)
        else:
            for r in range(6):
                jac[r, k] = 0.0


@njit(cache=True)
def limit_push(joints, jpar, gain, qpos, grad):
    """The joints' push back from the outer quarters of their ranges into grad (n,); False (grad
    untouched) when all are in their middle halves: -4 gain sign(x) ((|x| - 1/2) / (1/2))^2 with
    x = -1..1 across a range (a NaN pushes NaN)."""
    pushed = False
    c = -4.0 * gain
    for i in range(joints.shape[1]):
        x = (qpos[joints[J_QPOS, i]] - jpar[JP_MID, i]) / jpar[JP_HALF, i]
        over = abs(x) - 0.5
        if not over <= 0.0:
            if not pushed:
                for k in range(joints.shape[1]):
                    grad[k] = 0.0
                pushed = True
            s = over / 0.5
            grad[i] = (c if x > 0 else -c) * (s * s)
    return pushed


@njit(cache=True)
def perpendicular_basis(x, y, z):
    """The rows (b00, b01, b02), (b10, b11, b12) of an orthonormal basis of the plane across the unit
    vector (x, y, z), in closed form (Duff et al. 2017, "Building an orthonormal basis, revisited")."""
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    return 1.0 + sign * x * x * a, sign * b, -sign * x, b, sign + y * y * a, -y


@njit(cache=True)
def joint_rates(twist, idx, joints, par, jpar, jac, scratch, rates, qpos, xmat, site_xpos, site_xmat, cdof,
                subtree_com):
    """rates (n,) for the base-frame twist (6,): J^T (J J^T + l^2 I)^-1 (v - J g) + g on the task rows
    of the flange Jacobian J (all six; the position and the two rotations across a free axis; or the
    position only), v the twist in world axes, g the limit push (0 without one)."""
    n = joints.shape[1]
    base = idx[I_BASE]
    r = xmat[base]
    v = scratch[S_V:S_V + 6]
    for part in (0, 3):  # linear and angular parts to world axes
        t0, t1, t2 = twist[part], twist[part + 1], twist[part + 2]
        v[part] = t0 * r[0] + t1 * r[1] + t2 * r[2]
        v[part + 1] = t0 * r[3] + t1 * r[4] + t2 * r[5]
        v[part + 2] = t0 * r[6] + t1 * r[7] + t2 * r[8]
    flange_jacobian(idx, joints, site_xpos, cdof, subtree_com, jac)
    rows = 6
    free = idx[I_FREE]
    if free == FREE_ALL:
        rows = 3
    elif free == FREE_AXIS:  # the rotations about two axes across the free one (world axes)
        rows = 5
        f = site_xmat[idx[I_FLANGE]]
        f0, f1, f2 = par[P_FREE_AXIS], par[P_FREE_AXIS + 1], par[P_FREE_AXIS + 2]
        a0 = f[0] * f0 + f[1] * f1 + f[2] * f2
        a1 = f[3] * f0 + f[4] * f1 + f[5] * f2
        a2 = f[6] * f0 + f[7] * f1 + f[8] * f2
        b00, b01, b02, b10, b11, b12 = perpendicular_basis(a0, a1, a2)
        for k in range(n):
            w0, w1, w2 = jac[3, k], jac[4, k], jac[5, k]
            jac[3, k] = b00 * w0 + b01 * w1 + b02 * w2
            jac[4, k] = b10 * w0 + b11 * w1 + b12 * w2
        w0, w1, w2 = v[3], v[4], v[5]
        v[3] = b00 * w0 + b01 * w1 + b02 * w2
        v[4] = b10 * w0 + b11 * w1 + b12 * w2
    grad = scratch[S_GRAD:S_GRAD + n]
    pushed = idx[I_LIMITS] != 0 and limit_push(joints, jpar, par[P_NULL_GAIN], qpos, grad)
    rhs = scratch[S_RHS:S_RHS + rows]
    for i in range(rows):
        rhs[i] = v[i]
        if pushed:
            acc = 0.0
            for k in range(n):
                acc += jac[i, k] * grad[k]
            rhs[i] = v[i] - acc
    mat, y = scratch[S_A:S_A + rows * rows], scratch[S_Y:S_Y + rows]
    damped_system(jac, rows, par[P_DAMPING_SQ], mat)
    chol_solve(mat, rows, rhs, y)
    for k in range(n):
        acc = 0.0
        for i in range(rows):
            acc += jac[i, k] * y[i]
        rates[k] = acc + grad[k] if pushed else acc


@njit(cache=True)
def pose_servo_twist(pose, idx, par, xpos, xmat, site_xpos, site_xmat, scratch, twist):
    """twist (6,): the base-frame twist that closes the error to `pose` (position (3), quaternion
    wxyz (4), base frame) with the pose time constant, each part capped at the pose speed."""
    base, site = idx[I_BASE], idx[I_FLANGE]
    r, p = xmat[base], xpos[base]
    d0, d1, d2 = site_xpos[site, 0] - p[0], site_xpos[site, 1] - p[1], site_xpos[site, 2] - p[2]
    x0 = r[0] * d0 + r[3] * d1 + r[6] * d2
    x1 = r[1] * d0 + r[4] * d1 + r[7] * d2
    x2 = r[2] * d0 + r[5] * d1 + r[8] * d2
    mat_t_mat3(r, site_xmat[site], scratch, S_REL)
    mat2quat(scratch, S_REL, scratch, S_RHS)
    c0, c1, c2, c3 = scratch[S_RHS], -scratch[S_RHS + 1], -scratch[S_RHS + 2], -scratch[S_RHS + 3]  # conjugate
    norm = math.sqrt(pose[3] * pose[3] + pose[4] * pose[4] + pose[5] * pose[5] + pose[6] * pose[6])
    t0, t1, t2, t3 = div(pose[3], norm), div(pose[4], norm), div(pose[5], norm), div(pose[6], norm)
    e0 = t0 * c0 - t1 * c1 - t2 * c2 - t3 * c3  # rotation from current to target, base axes
    e1 = t0 * c1 + t1 * c0 + t2 * c3 - t3 * c2
    e2 = t0 * c2 - t1 * c3 + t2 * c0 + t3 * c1
    e3 = t0 * c3 + t1 * c2 - t2 * c1 + t3 * c0
    if e0 < 0:
        e0, e1, e2, e3 = -e0, -e1, -e2, -e3
    vec_norm = math.sqrt(e1 * e1 + e2 * e2 + e3 * e3)
    tc = par[P_TIME_CONSTANT]
    twist[0], twist[1], twist[2] = div(pose[0] - x0, tc), div(pose[1] - x1, tc), div(pose[2] - x2, tc)
    if vec_norm > 1e-12:
        angle = 2.0 * math.atan2(vec_norm, e0)
        twist[3], twist[4], twist[5] = div(angle * e1 / vec_norm, tc), div(angle * e2 / vec_norm, tc), \
            div(angle * e3 / vec_norm, tc)
    else:
        twist[3] = twist[4] = twist[5] = div(0.0, tc)
    cap = par[P_MAX_SPEED]
    for part in (0, 3):
        norm = math.sqrt(twist[part] * twist[part] + twist[part + 1] * twist[part + 1] + twist[part + 2] * twist[part + 2])
        if norm > cap:
            scale = div(cap, norm)
            twist[part] *= scale
            twist[part + 1] *= scale
            twist[part + 2] *= scale


@njit(cache=True)
def physics_step(h, values, patient, idx, joints, par, jpar, jstate, jac, scratch, qpos, qvel, ctrl, qfrc_bias,
                 qfrc_applied, xfrc_applied, xpos, xmat, xipos, site_xpos, site_xmat, cdof, subtree_com):
    """The controller's work before one `mj_step` of `h` s: the command's joint rates (none for hold
    or a joint position target) integrated into the clamped position targets (`ctrl`), the velocity
    loop with the rates fed forward plus the gravity model (`qfrc_applied`), the patient's wrench
    at the handle moved to its body's centre of mass (`xfrc_applied`), and the sample of q, dq."""
    n = joints.shape[1]
    mode = idx[I_MODE]
    target = jstate[JS_TARGET]
    rates = scratch[S_RATE:S_RATE + n]
    moving = True
    if mode == JOINT_VELOCITY:
        for i in range(n):
            rates[i] = values[i]
    elif mode == CARTESIAN_VELOCITY:
        joint_rates(values, idx, joints, par, jpar, jac, scratch, rates, qpos, xmat, site_xpos, site_xmat, cdof,
                    subtree_com)
    elif mode == CARTESIAN_POSITION:
        twist = scratch[S_TWIST:S_TWIST + 6]
        pose_servo_twist(values, idx, par, xpos, xmat, site_xpos, site_xmat, scratch, twist)
        joint_rates(twist, idx, joints, par, jpar, jac, scratch, rates, qpos, xmat, site_xpos, site_xmat, cdof,
                    subtree_com)
    else:
        moving = False
        if mode == JOINT_POSITION:
            for i in range(n):
                target[i] = values[i]
    gravity = idx[I_GRAVITY] != 0
    for i in range(n):
        x = target[i] + rates[i] * h if moving else target[i]
        lo, hi = jpar[JP_LO, i], jpar[JP_HI, i]
        if not x >= lo and x == x:  # np.minimum(np.maximum(x, lo), hi): NaN stays NaN
            x = lo
        if not x <= hi and x == x:
            x = hi
        target[i] = x
        ctrl[joints[J_ACT, i]] = x
        dof = joints[J_DOF, i]
        qv = qvel[dof]
        servo = jpar[JP_SERVO, i] * ((rates[i] - qv) if moving else (0.0 - qv))
        qfrc_applied[dof] = servo + qfrc_bias[dof] if gravity else servo + 0.0
    b, site = idx[I_HANDLE_BODY], idx[I_HANDLE]
    l0 = site_xpos[site, 0] - xipos[b, 0]  # xfrc_applied acts at the body's centre of mass
    l1 = site_xpos[site, 1] - xipos[b, 1]
    l2 = site_xpos[site, 2] - xipos[b, 2]
    f0, f1, f2 = patient[0], patient[1], patient[2]
    xfrc_applied[b, 0], xfrc_applied[b, 1], xfrc_applied[b, 2] = f0, f1, f2
    xfrc_applied[b, 3] = patient[3] + (l1 * f2 - l2 * f1)
    xfrc_applied[b, 4] = patient[4] + (l2 * f0 - l0 * f2)
    xfrc_applied[b, 5] = patient[5] + (l0 * f1 - l1 * f0)
    for i in range(n):
        jstate[JS_Q, i] = qpos[joints[J_QPOS, i]]
        jstate[JS_DQ, i] = qvel[joints[J_DOF, i]]


@njit(cache=True)
def read_state(idx, joints, jstate, scratch, xpos, xmat, site_xpos, site_xmat, cvel, subtree_com, sensordata, out):
    """The sample into out: q, dq (as sampled before the last step), the wrist load (the opposite of
    MuJoCo's force and torque sensors), and the flange's position, quaternion (`mju_mat2Quat`) and
    twist [linear, angular] (`mj_objectVelocity` in world axes) in base axes."""
    n = joints.shape[1]
    for i in range(n):
        out[O_Q + i] = jstate[JS_Q, i]
        out[O_DQ + i] = jstate[JS_DQ, i]
    fa, ta = idx[I_FORCE], idx[I_TORQUE]
    for i in range(3):
        out[O_WRENCH + i] = -sensordata[fa + i]
        out[O_WRENCH + 3 + i] = -sensordata[ta + i]
    base, site = idx[I_BASE], idx[I_FLANGE]
    r = xmat[base]
    mat_t_mat3(r, site_xmat[site], scratch, S_REL)
    mat2quat(scratch, S_REL, out, O_QUAT)
    d0, d1, d2 = site_xpos[site, 0] - xpos[base, 0], site_xpos[site, 1] - xpos[base, 1], site_xpos[site, 2] - xpos[base, 2]
    out[O_POS] = r[0] * d0 + r[3] * d1 + r[6] * d2
    out[O_POS + 1] = r[1] * d0 + r[4] * d1 + r[7] * d2
    out[O_POS + 2] = r[2] * d0 + r[5] * d1 + r[8] * d2
    if idx[I_FLANGE_MOVES]:  # the site's velocity: the body's, moved from the subtree's centre of mass
        c, root = cvel[idx[I_FLANGE_BODY]], idx[I_FLANGE_ROOT]
        d0 = site_xpos[site, 0] - subtree_com[root, 0]
        d1 = site_xpos[site, 1] - subtree_com[root, 1]
        d2 = site_xpos[site, 2] - subtree_com[root, 2]
        w0, w1, w2 = c[0], c[1], c[2]
        v0 = c[3] - (d1 * w2 - d2 * w1)
        v1 = c[4] - (d2 * w0 - d0 * w2)
        v2 = c[5] - (d0 * w1 - d1 * w0)
    else:  # a site on a dof-less body
        w0 = w1 = w2 = v0 = v1 = v2 = 0.0
    out[O_TWIST] = r[0] * v0 + r[3] * v1 + r[6] * v2
    out[O_TWIST + 1] = r[1] * v0 + r[4] * v1 + r[7] * v2
    out[O_TWIST + 2] = r[2] * v0 + r[5] * v1 + r[8] * v2
    out[O_TWIST + 3] = r[0] * w0 + r[3] * w1 + r[6] * w2
    out[O_TWIST + 4] = r[1] * w0 + r[4] * w1 + r[7] * w2
    out[O_TWIST + 5] = r[2] * w0 + r[5] * w1 + r[8] * w2


# the same two calls on tables of their arrays (`haptics._kernel_calls.ArrayTable`), in the orders of
# `STEP_ARRAYS` and `READ_ARRAYS`: the driver's state arrays, then MjData's
STEP_ARRAYS = ("values", "patient", "idx", "joints", "par", "jpar", "jstate", "jac", "scratch", "qpos", "qvel", "ctrl",
               "qfrc_bias", "qfrc_applied", "xfrc_applied", "xpos", "xmat", "xipos", "site_xpos", "site_xmat", "cdof",
               "subtree_com")
READ_ARRAYS = ("idx", "joints", "jstate", "scratch", "xpos", "xmat", "site_xpos", "site_xmat", "cvel", "subtree_com",
               "sensordata", "out")


@njit(cache=True)
def physics_step_table(h, t):
    physics_step(h, f8_1(t, 0), f8_1(t, 1), i8_1(t, 2), i8_2(t, 3), f8_1(t, 4), f8_2(t, 5), f8_2(t, 6), f8_2(t, 7),
                 f8_1(t, 8), f8_1(t, 9), f8_1(t, 10), f8_1(t, 11), f8_1(t, 12), f8_1(t, 13), f8_2(t, 14), f8_2(t, 15),
                 f8_2(t, 16), f8_2(t, 17), f8_2(t, 18), f8_2(t, 19), f8_2(t, 20), f8_2(t, 21))


@njit(cache=True)
def read_state_table(t):
    read_state(i8_1(t, 0), i8_2(t, 1), f8_2(t, 2), f8_1(t, 3), f8_2(t, 4), f8_2(t, 5), f8_2(t, 6), f8_2(t, 7),
               f8_2(t, 8), f8_2(t, 9), f8_1(t, 10), f8_1(t, 11))


_VEC = types.Array(types.float64, 1, "A", readonly=True)


@njit(types.boolean(_VEC, types.int64, types.Array(types.int64, 1, "A"), types.Array(types.int64, 2, "A"),
                    types.Array(types.float64, 2, "A"), types.Array(types.float64, 1, "A"),
                    types.Array(types.float64, 1, "A")), cache=True)
def accept_command(command, mode, idx, joints, jstate, qpos, values):
    """Take a command's values (a float64 vector of at most 7) and mode code: a change to hold holds
    where the arm is (qpos); False, with nothing changed, when a value is NaN or infinite."""
    if not all_finite(command):
        return False
    if mode == HOLD and idx[I_MODE] != HOLD:
        for i in range(joints.shape[1]):
            jstate[JS_TARGET, i] = qpos[joints[J_QPOS, i]]
    for i in range(command.shape[0]):
        values[i] = command[i]
    idx[I_MODE] = mode
    return True


@njit(types.boolean(_VEC, types.float64[::1]), cache=True)
def take_patient_wrench(wrench, patient):
    """patient (6,) = wrench, if it is 6 finite numbers; False (patient untouched) if not."""
    if wrench.shape[0] != 6 or not all_finite(wrench):
        return False
    for i in range(6):
        patient[i] = wrench[i]
    return True
