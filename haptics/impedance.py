"""Impedance control with time-delay estimation (TDE), thesis ch. 4 eq. 4.1-4.7 and appendix A.

Robot dynamics (4.1), with f_p the force the person applies to the end-effector:
    M(q) q'' + C(q, q') q' + g(q) + f(q, q') = tau + J^T f_p
Desired task-space impedance (4.5), e = x - x_d:
    M_d (x'' - x_d'') + B_d (x' - x_d') + K_d (x - x_d) = f_p
Control law (4.7), with nominal model terms (bars) and the TDE estimate of everything the nominal
model gets wrong, taken from the previous sample (4.4):
    q''_des = J^+ (x_d'' + M_d^-1 [f_p - B_d e' - K_d e] - J' q') + null-space damping
    N~      = tau(t-T) + J^T f_p(t-T) - M_bar q''(t-T) - (C_bar q' + g_bar + f_bar)(t-T)
    tau     = M_bar q''_des + C_bar q' + g_bar + f_bar + N~ - J^T f_p
(The printed eq. 4.7 also shows a "+ M_bar q''" term; it does not follow from 4.2-4.6 and is left
out. J^T, not J, maps the force to joint torques.)

Two robots: the thesis's 2-DOF planar model (appendix A) and the full 7-DOF arm through pinocchio
(CRBA for M, RNEA for C q' + g, frame Jacobian and its time derivative).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

PLANAR_PARAM_KEYS = ("m1", "m2", "L1", "Lc1", "Lc2", "I1", "I2", "theta1_os", "theta2_os")


# ---------------------------------------------------------------------------------------------
# Appendix A: the 2-DOF planar model
# ---------------------------------------------------------------------------------------------
def planar_2dof_dynamics(q, dq, params: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """(M (2, 2), C (2, 2)) of the thesis's 2-DOF model (eq. A.6 and A.9), C from the Christoffel
    symbols of M (A.7-A.8). Angles as the robot's controller reports them (rad), offsets
    theta1_os/theta2_os in `params` (rad), lengths in m, masses in kg, I1/I2 in kg m^2 (I33 terms)."""
    p = _planar_params(params)
    q = np.asarray(q, dtype=float)
    return planar_2dof_mass_matrix(q, p), christoffel_coriolis(planar_2dof_mass_matrix_partials(q, p), dq)


def planar_2dof_mass_matrix(q, params: Mapping[str, float]) -> np.ndarray:
    """M (A.6): m1 Jc1^T Jc1 + m2 Jc2^T Jc2 + rotational terms. Link 2's direction angle is
    pi/2 - (theta2 + theta2_os - theta1), hence psi = theta2' + theta1_os below."""
    p = _planar_params(params)
    s = np.sin(_psi(q, p))
    m2, l1, lc2, i2 = p["m2"], p["L1"], p["Lc2"], p["I2"]
    m11 = m2 * l1**2 + 2 * m2 * l1 * lc2 * s + p["m1"] * p["Lc1"] ** 2 + m2 * lc2**2 + p["I1"] + i2
    m12 = -m2 * l1 * lc2 * s - m2 * lc2**2 - i2
    m22 = m2 * lc2**2 + i2
    return np.array([[m11, m12], [m12, m22]])


def planar_2dof_mass_matrix_partials(q, params: Mapping[str, float]) -> np.ndarray:
    """dM[i] = dM/dq_i, shape (2, 2, 2). M depends on theta2 only (through psi)."""
    p = _planar_params(params)
    h = p["m2"] * p["L1"] * p["Lc2"] * np.cos(_psi(q, p))
    dm = np.zeros((2, 2, 2))
    dm[1] = [[2 * h, -h], [-h, 0.0]]
    return dm


def christoffel_coriolis(dm: np.ndarray, dq) -> np.ndarray:
    """C with C[k, j] = sum_i c_ijk dq_i and c_ijk = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k).
    dm[i] = dM/dq_i. With this C, dM/dt - 2C is skew-symmetric."""
    dq = np.asarray(dq, dtype=float)
    # dm[a, r, s] = dM_rs/dq_a, rearranged to [i, j, k] for each of the three terms.
    c = 0.5 * (np.einsum("ikj->ijk", dm) + np.einsum("jki->ijk", dm) - np.einsum("kij->ijk", dm))
    return np.einsum("ijk,i->kj", c, dq)


def planar_2dof_kinematics(q, dq, params: Mapping[str, float]):
    """End-effector position x (2,), Jacobian J (2, 2) and J' q' (2,) from eq. A.2 (needs "L2")."""
    p = _planar_params(params)
    if "L2" not in params:
        raise ValueError("params.L2: the end-effector length is needed for the task-space controller")
    l1, l2 = p["L1"], float(params["L2"])
    a = q[0] + p["theta1_os"]
    b = q[1] + p["theta2_os"] - q[0]
    x = np.array([l1 * np.cos(a) + l2 * np.sin(b), l1 * np.sin(a) + l2 * np.cos(b)])
    jac = np.array([[-l1 * np.sin(a) - l2 * np.cos(b), l2 * np.cos(b)],
                    [l1 * np.cos(a) + l2 * np.sin(b), -l2 * np.sin(b)]])
    da, db = dq[0], dq[1] - dq[0]
    # x'' at q'' = 0: second time derivative of x with a' = da, b' = db.
    djdq = np.array([-l1 * np.cos(a) * da**2 - l2 * np.sin(b) * db**2,
                     -l1 * np.sin(a) * da**2 - l2 * np.cos(b) * db**2])
    return x, jac, djdq


def _psi(q, p):
    return q[1] + p["theta2_os"] + p["theta1_os"]


def _planar_params(params: Mapping[str, float]) -> dict[str, float]:
    if not isinstance(params, Mapping):
        raise ValueError("params: must be a mapping with keys " + ", ".join(PLANAR_PARAM_KEYS))
    out = {}
    for key in PLANAR_PARAM_KEYS:
        if key not in params:
            raise ValueError(f"params.{key}: missing (needs {', '.join(PLANAR_PARAM_KEYS)})")
        value = float(params[key])
        if not np.isfinite(value) or (key[0] in "mLI" and value < 0):
            raise ValueError(f"params.{key}: must be a finite number" + (" >= 0" if key[0] in "mLI" else ""))
        out[key] = value
    return out


# ---------------------------------------------------------------------------------------------
# Robots the controller can drive: nominal dynamics and task-space kinematics
# ---------------------------------------------------------------------------------------------
@dataclass
class TaskTerms:
    """Nominal terms at (q, q'): M (n, n), h = C q' + g + f (n,), J (m, n), J' q' (m,),
    task error e = x - x_d (m,)."""

    mass_matrix: np.ndarray
    bias: np.ndarray
    jacobian: np.ndarray
    jacobian_dot_dq: np.ndarray
    error: np.ndarray


class Planar2DOFRobot:
    """The thesis's 2-DOF model (appendix A) in the horizontal plane: g_bar = 0, f_bar = 0."""

    def __init__(self, params: Mapping[str, float]):
        self.params = {**_planar_params(params), "L2": float(params.get("L2", np.nan))}
        planar_2dof_kinematics(np.zeros(2), np.zeros(2), params)  # validates L2
        self.nv, self.task_dim = 2, 2

    def terms(self, q, dq, x_d) -> TaskTerms:
        m, c = planar_2dof_dynamics(q, dq, self.params)
        x, jac, djdq = planar_2dof_kinematics(q, dq, self.params)
        return TaskTerms(m, c @ dq, jac, djdq, x - np.asarray(x_d, dtype=float))


class PinocchioArm:
    """A pinocchio model (e.g. `haptics.robot.build_pinocchio()`) controlled at a frame.

    orientation=False: a 3-D translational impedance, x_d is a position (3,).
    orientation=True: a 6-D impedance, x_d is (position (3,), quaternion wxyz (4,)); the rotation
    error is log3(R R_d^T) in base axes. Forces/wrenches are in base axes, torques about the frame
    origin. f_bar is the model's viscous joint damping."""

    def __init__(self, model, frame: str = "flange", orientation: bool = False):
        import pinocchio as pin

        self._pin = pin
        self.model = model
        self.data = model.createData()
        self.frame_id = model.getFrameId(frame)
        if self.frame_id >= len(model.frames):
            raise ValueError(f"frame: {frame!r} is not a frame of the model")
        self.orientation = orientation
        self.nv = model.nv
        self.task_dim = 6 if orientation else 3
        self._rows = slice(0, self.task_dim)

    def terms(self, q, dq, x_d) -> TaskTerms:
        pin, model, data, fid = self._pin, self.model, self.data, self.frame_id
        mass = pin.crba(model, data, q)  # also computes the joint Jacobians at q
        bias = pin.nonLinearEffects(model, data, q, dq) + model.damping * dq
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)  # forward kinematics at (q, dq)
        pin.updateFramePlacement(model, data, fid)
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[self._rows]
        djac = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[self._rows]
        return TaskTerms(mass, bias, jac, djac @ dq, self._error(data.oMf[fid], x_d))

    def pose(self, q) -> np.ndarray:
        """The frame's position (3,) at q."""
        self._pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.frame_id].translation.copy()

    def _error(self, placement, x_d) -> np.ndarray:
        if not self.orientation:
            return placement.translation - x_d
        from .robot.rotations import quat_to_matrix

        pos_d, quat_d = x_d
        rot_err = self._pin.log3(placement.rotation @ quat_to_matrix(quat_d).T)
        return np.concatenate([placement.translation - pos_d, rot_err])


# ---------------------------------------------------------------------------------------------
# The TDE impedance controller
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ImpedanceParams:
    mass: float  # N s^2/m
    damping: float  # N s/m
    stiffness: float  # N/m
    source: str


IMPEDANCE_PRESETS: dict[str, ImpedanceParams] = {
    "ch4_demonstration": ImpedanceParams(4.94, 80.52, 0.0, "thesis ch. 4: demonstrations (free movement)"),
    "ch4_reproduction": ImpedanceParams(4.94, 80.52, 311.29, "thesis ch. 4: imitation (a third of 911.29 N/m)"),
}
# Rotational axes of a 6-D impedance: OUR choices (the thesis controls translation only).
ROTATIONAL_DEFAULTS = ImpedanceParams(0.05, 1.0, 10.0, "ours: kg m^2, N m s/rad, N m/rad")


class TDEImpedance:
    """The joint-torque law of eq. 4.7 for a robot with `terms(q, dq, x_d) -> TaskTerms`.

    mass, damping, stiffness: desired impedance per task axis (scalars or (task_dim,)).
    null_damping, null_stiffness: joint damping (1/s) and posture stiffness (1/s^2) as accelerations
    in the Jacobian's null space (redundant arms), the posture being `rest_q` or the first q after
    reset(); they keep the self-motion of a 7-DOF arm from drifting towards a singularity.
    tde=False gives the plain nominal-model (computed-torque) impedance controller for comparison.
    step() returns tau (nv,). Call it once per sample with the measured q, q' and f_p.
    """

    def __init__(self, robot, mass, damping, stiffness=0.0, dt: float = 0.001, *, null_damping: float = 10.0,
                 null_stiffness: float = 25.0, rest_q=None, tde: bool = True, damping_lambda: float = 1e-3):
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError("dt: must be a positive number of seconds")
        self.robot, self.dt, self.tde = robot, float(dt), tde
        m = robot.task_dim
        self.mass = _task_vector(mass, m, "mass", positive=True)
        self.damping = _task_vector(damping, m, "damping")
        self.stiffness = _task_vector(stiffness, m, "stiffness")
        self._inv_mass = 1.0 / self.mass
        self._null_damping = float(null_damping)
        self._null_stiffness = float(null_stiffness)
        self._rest_q_given = None if rest_q is None else np.asarray(rest_q, dtype=float)
        self._lambda2 = float(damping_lambda) ** 2
        self._eye_task = np.eye(m)
        self._eye_joint = np.eye(robot.nv)
        self.reset()

    @classmethod
    def from_preset(cls, robot, name: str, dt: float = 0.001, **kwargs) -> "TDEImpedance":
        """A controller with the thesis's translational impedance `name` from IMPEDANCE_PRESETS; for a
        6-D task the rotational axes get ROTATIONAL_DEFAULTS."""
        if name not in IMPEDANCE_PRESETS:
            raise ValueError(f"preset: must be one of {', '.join(IMPEDANCE_PRESETS)}")
        p, r = IMPEDANCE_PRESETS[name], ROTATIONAL_DEFAULTS
        n_lin = min(robot.task_dim, 3)
        n_rot = robot.task_dim - n_lin

        def column(attr):
            return np.r_[np.full(n_lin, getattr(p, attr)), np.full(n_rot, getattr(r, attr))]

        return cls(robot, column("mass"), column("damping"), column("stiffness"), dt, **kwargs)

    def reset(self) -> None:
        self._previous = None  # (tau, J^T f, M, h, dq) of the last sample
        self._rest_q = self._rest_q_given

    def step(self, q, dq, f_ext, x_d, dx_d=None, ddx_d=None) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        f_ext = np.asarray(f_ext, dtype=float)
        t = self.robot.terms(q, dq, x_d)
        jac = t.jacobian
        e_dot = jac @ dq if dx_d is None else jac @ dq - dx_d
        ddx = self._inv_mass * (f_ext - self.damping * e_dot - self.stiffness * t.error)
        if ddx_d is not None:
            ddx = ddx + ddx_d
        jac_pinv = jac.T @ np.linalg.solve(jac @ jac.T + self._lambda2 * self._eye_task, self._eye_task)
        ddq = jac_pinv @ (ddx - t.jacobian_dot_dq)
        if self.robot.nv > self.robot.task_dim:
            if self._rest_q is None:
                self._rest_q = q.copy()
            posture = self._null_damping * dq + self._null_stiffness * (q - self._rest_q)
            ddq -= (self._eye_joint - jac_pinv @ jac) @ posture
        jt_f = jac.T @ f_ext
        tau = t.mass_matrix @ ddq + t.bias - jt_f
        if self.tde and self._previous is not None:
            tau_prev, jt_f_prev, mass_prev, bias_prev, dq_prev = self._previous
            ddq_prev = (dq - dq_prev) / self.dt
            tau = tau + (tau_prev + jt_f_prev - mass_prev @ ddq_prev - bias_prev)
        self._previous = (tau, jt_f, t.mass_matrix, t.bias, dq)
        return tau


def _task_vector(value, m: int, field: str, positive: bool = False) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,) or not np.isfinite(arr).all():
        raise ValueError(f"{field}: must be a number or {m} numbers")
    if np.any(arr <= 0) if positive else np.any(arr < 0):
        raise ValueError(f"{field}: must be {'> 0' if positive else '>= 0'}")
    return arr
