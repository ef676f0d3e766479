"""The arm as a pinocchio model: forward kinematics, Jacobian and inverse kinematics.

Free functions over (model, data) as in pinocchio; nothing is cached between calls.
Poses are position (m) + quaternion wxyz in the arm's base frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.optimize import least_squares

from .description import SIA5, ArmDescription

FLANGE_FRAME = "flange"
# Metres of position residual that one radian of orientation residual weighs in IK.
_ORIENTATION_WEIGHT_M_PER_RAD = 0.2
# Spread (rad) of the seeds drawn around a preferred posture when the posture itself fails as a seed.
_POSTURE_SPREAD_RAD = 0.6
# A residual (m) below which a bounded solve that ran out of steps is creeping along a limit towards a
# solution (worth more steps), above which the seed has failed.
_SLOW_CONVERGENCE_M = 0.005


def build_pinocchio(arm: ArmDescription = SIA5) -> pin.Model:
    """A pinocchio model of `arm`: revolute joints named as in the description, with limits,
    velocity and torque limits, armature, damping, estimated link inertias, and an operational
    frame "flange" placed exactly as the MuJoCo site `{prefix}flange` of `add_arm`."""
    model = pin.Model()
    model.name = arm.name
    parent = 0
    for joint, lower, upper, vmax, tmax in zip(arm.joints, arm.lower, arm.upper, arm.velocity_limits, arm.torque_limits):
        placement = pin.SE3(np.eye(3), np.asarray(joint.origin_m, dtype=float))
        joint_model = pin.JointModelRevoluteUnaligned(np.asarray(joint.axis, dtype=float))
        parent = model.addJoint(parent, joint_model, placement, joint.name,
                                np.array([tmax]), np.array([vmax]), np.array([lower]), np.array([upper]))
        link = joint.link
        inertia = pin.Inertia(link.mass_kg, np.asarray(link.com_m, dtype=float), np.diag(link.inertia_diag_kg_m2))
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
        joint_frame = model.addJointFrame(parent, len(model.frames) - 1)
        model.addBodyFrame(f"{joint.name}_link", parent, pin.SE3.Identity(), joint_frame)
    model.armature = np.array([j.armature_kg_m2 for j in arm.joints], dtype=float)
    model.damping = np.array([j.damping_nm_s_per_rad for j in arm.joints], dtype=float)
    w, x, y, z = arm.flange_quat_wxyz
    flange = pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), np.asarray(arm.flange_origin_m, dtype=float))
    model.addFrame(pin.Frame(FLANGE_FRAME, parent, flange, pin.FrameType.OP_FRAME))
    return model


def flange_pose(model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flange position (3,) in m and orientation quaternion wxyz (4,) in the base frame."""
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    placement = data.oMf[model.getFrameId(FLANGE_FRAME)]
    return placement.translation.copy(), quat_wxyz(placement.rotation)


def flange_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6, nq) of the flange, frame LOCAL_WORLD_ALIGNED: rows 0-2 map dq to the
    linear velocity of the flange origin, rows 3-5 to the angular velocity, both in base axes."""
    fid = model.getFrameId(FLANGE_FRAME)
    return pin.computeFrameJacobian(model, data, np.asarray(q, dtype=float), fid, pin.LOCAL_WORLD_ALIGNED)


def quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion wxyz (w >= 0) of a rotation matrix."""
    x, y, z, w = pin.Quaternion(rotation).coeffs()
    quat = np.array([w, x, y, z])
    return quat if w >= 0 else -quat


def rotation_from_wxyz(quat) -> np.ndarray:
    """Rotation matrix of a quaternion wxyz (normalised first)."""
    q = np.asarray(quat, dtype=float)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-9:
        raise ValueError("quat_wxyz: must be 4 finite numbers with a non-zero norm")
    w, x, y, z = q / norm
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


@dataclass(frozen=True)
class IKResult:
    """q (nq,) within limits; success when both errors are within tolerance."""

    q: np.ndarray
    success: bool
    position_error_m: float
    orientation_error_rad: float  # 0.0 when no orientation was asked for


def inverse_kinematics(
    model: pin.Model,
    target_pos,
    target_quat=None,
    q0=None,
    *,
    tol: float = 1e-4,
    orientation_tol: float = 1e-3,
    max_iter: int = 100,
    restarts: int = 8,
    seed: int = 0,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    posture: np.ndarray | None = None,
    posture_weight: float = 0.02,
) -> IKResult:
    """Joint angles that put the flange at `target_pos` (and `target_quat` wxyz, if given).

    Bounded nonlinear least squares (scipy, trust-region reflective) on the position residual and
    the weighted rotation log error, with the analytic Jacobian; seeds are q0 (or the middle of the
    range), then `restarts` uniform draws from a seeded generator, stopping at the first success.
    Limits default to the model's; the best (lowest residual) solution is returned on failure.

    With `posture` (nq,) (a natural configuration, e.g. `ready_posture`) the arm's redundancy is
    used for it: each seed is solved with an extra residual `posture_weight` * (q - posture) (m per
    rad), then polished without it; of the solutions from the posture (and q0) seeds, else from
    `restarts` draws around the posture, else from the uniform draws, the one nearest `posture`
    (joint space) is returned. Deterministic for a given seed.
    """
    target_pos = _vector(target_pos, 3, "target_pos")
    target_rot = None if target_quat is None else rotation_from_wxyz(target_quat)
    lo = model.lowerPositionLimit.copy() if lower is None else np.asarray(lower, dtype=float)
    hi = model.upperPositionLimit.copy() if upper is None else np.asarray(upper, dtype=float)
    data = model.createData()
    fid = model.getFrameId(FLANGE_FRAME)
    residual, jacobian = _residual_functions(model, data, fid, target_pos, target_rot)
    rng = np.random.default_rng(seed)
    seeds = [np.clip(_vector(q0, model.nq, "q0"), lo, hi) if q0 is not None else (lo + hi) / 2]
    seeds += [rng.uniform(lo, hi) for _ in range(restarts)]
    if posture is not None:
        posture = np.clip(_vector(posture, model.nq, "posture"), lo, hi)
        solve = _posture_solver(residual, jacobian, posture, posture_weight, lo, hi, max_iter)
        found = []
        near = [np.clip(posture + rng.normal(0.0, _POSTURE_SPREAD_RAD, model.nq), lo, hi) for _ in range(restarts)]
        # the posture (and q0) seeds first, then draws around the posture, then the uniform draws:
        # each tier only when the ones before it found no solution
        for tier in ([posture] + seeds[:1] * (q0 is not None), near, seeds[1:]):
            found += [_ik_result(model, data, fid, solve(start), target_pos, target_rot, tol, orientation_tol)
                      for start in tier]
            solved = [r for r in found if r.success]
            if solved:
                return min(solved, key=lambda r: float(np.linalg.norm(r.q - posture)))
        return min(found, key=_score)
    best = None
    for start in seeds:
        fit = least_squares(residual, start, jac=jacobian, bounds=(lo, hi), method="trf",
                            x_scale=1.0, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_iter)
        result = _ik_result(model, data, fid, np.clip(fit.x, lo, hi), target_pos, target_rot, tol, orientation_tol)
        if best is None or _score(result) < _score(best):
            best = result
        if result.success:
            break
    return best


def _posture_solver(residual, jacobian, posture, weight, lo, hi, max_iter):
    """seed -> joint angles: least squares pulled towards `posture`, then polished to the pose alone
    (the polish starts next to the pulled solution, so it keeps its posture)."""
    n = len(posture)

    def pulled(q):
        return np.concatenate([residual(q), weight * (q - posture)])

    def pulled_jacobian(q):
        return np.vstack([jacobian(q), weight * np.eye(n)])

    def solve(start):
        fit = least_squares(pulled, start, jac=pulled_jacobian, bounds=(lo, hi), method="trf",
                            xtol=1e-8, ftol=1e-8, gtol=1e-8, max_nfev=max_iter // 5)
        fit = least_squares(residual, np.clip(fit.x, lo, hi), jac=jacobian, bounds=(lo, hi), method="trf",
                            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_iter)
        if 1e-9 < np.linalg.norm(fit.fun) < _SLOW_CONVERGENCE_M:  # near a joint limit TRF creeps: more steps
            fit = least_squares(residual, np.clip(fit.x, lo, hi), jac=jacobian, bounds=(lo, hi), method="trf",
                                xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2 * max_iter)
        return _slide_towards(np.clip(fit.x, lo, hi), posture, residual, jacobian, lo, hi)

    return solve


def _slide_towards(q, posture, residual, jacobian, lo, hi, steps: int = 40, tol: float = 1e-9):
    """Move a solution along the arm's self-motion (the Jacobian's null space, where the pose does
    not change) towards `posture`, re-projecting onto the pose after each step (Gauss-Newton);
    a step is kept only if it stays on the pose and comes nearer."""
    best = q
    start_error = float(np.linalg.norm(residual(q)))
    for _ in range(steps):
        jac = jacobian(best)
        pinv = np.linalg.pinv(jac)
        step = (np.eye(len(q)) - pinv @ jac) @ (posture - best)
        if np.linalg.norm(step) < 1e-6:
            break
        trial = np.clip(best + 0.5 * step, lo, hi)
        for _ in range(3):  # back onto the pose
            trial = np.clip(trial - np.linalg.pinv(jacobian(trial)) @ residual(trial), lo, hi)
        if (np.linalg.norm(residual(trial)) > max(start_error, tol)
                or np.linalg.norm(trial - posture) >= np.linalg.norm(best - posture)):
            break
        best = trial
    return best


def ready_posture(arm: ArmDescription = SIA5, target_pos=None) -> np.ndarray:
    """The arm's natural working posture (`arm.ready_deg`, rad) with joint S turned to face
    `target_pos` (base frame, m) when one is given: what IK's `posture` prefers."""
    q = np.deg2rad(np.asarray(arm.ready_deg, dtype=float))
    if target_pos is not None:
        x, y = float(target_pos[0]), float(target_pos[1])
        if np.hypot(x, y) > 1e-6:
            q[0] = np.clip(np.arctan2(y, x), arm.lower[0], arm.upper[0])
    return q


def _residual_functions(model, data, fid, target_pos, target_rot):
    weight = _ORIENTATION_WEIGHT_M_PER_RAD

    def placement(q):
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[fid]

    def residual(q):
        m = placement(q)
        if target_rot is None:
            return m.translation - target_pos
        return np.concatenate([m.translation - target_pos, weight * pin.log3(target_rot.T @ m.rotation)])

    def jacobian(q):
        j_local = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        rot = data.oMf[fid].rotation
        j_pos = rot @ j_local[:3]
        if target_rot is None:
            return j_pos
        j_rot = pin.Jlog3(target_rot.T @ rot) @ j_local[3:]
        return np.vstack([j_pos, weight * j_rot])

    return residual, jacobian


def _ik_result(model, data, fid, q, target_pos, target_rot, tol, orientation_tol) -> IKResult:
    pin.framesForwardKinematics(model, data, q)
    m = data.oMf[fid]
    pos_err = float(np.linalg.norm(m.translation - target_pos))
    rot_err = 0.0 if target_rot is None else float(np.linalg.norm(pin.log3(target_rot.T @ m.rotation)))
    return IKResult(q=q, success=pos_err <= tol and rot_err <= orientation_tol,
                    position_error_m=pos_err, orientation_error_rad=rot_err)


def _score(result: IKResult) -> float:
    return result.position_error_m + _ORIENTATION_WEIGHT_M_PER_RAD * result.orientation_error_rad


def _vector(value, n: int, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: must be {n} finite numbers")
    return arr
