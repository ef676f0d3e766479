"""The arm as a pinocchio model: forward kinematics, Jacobian and inverse kinematics.

Free functions over (model, data) as in pinocchio; nothing is cached between calls.
Poses are position (m) + quaternion wxyz in the arm's base frame.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .description import SIA5, ArmDescription
from .rotations import matrix_to_quat, quat_to_matrix

FLANGE_FRAME = "flange"
# Metres of position residual that one radian of orientation residual weighs in IK.
_ORIENTATION_WEIGHT_M_PER_RAD = 0.2
# Spread (rad) of the seeds drawn around a preferred posture when the posture itself fails as a seed.
_POSTURE_SPREAD_RAD = 0.6
# Levenberg-Marquardt: the damping added to J'J (rad^-2 against its m^2/rad^2 entries) to start
# with, its floor, and the ceiling past which no step helps (the seed sits in a local minimum).
_LM_DAMPING, _LM_DAMPING_MIN, _LM_DAMPING_MAX = 1e-3, 1e-12, 1e4
_MAX_STEP_RAD = 0.3  # the longest step (joint-space norm) a descent takes
_CONVERGED_M = 1e-12  # pose error (m) at which a descent has nothing left to do
_STEP_TOL_RAD = 1e-12  # a step this small ends a descent
_PULL_STEP_TOL_RAD = 1e-8  # ... and one pulled towards a posture (only a start for the polish)
# A seed whose pose error has not fallen below the factor of its value this many accepted steps
# before, while still above the floor (m), is given up: converging seeds close in fast.
_STALL_WINDOW, _STALL_FLOOR_M, _STALL_FACTOR = 8, 1e-5, 0.9
# A random restart descends from this many seeds (a descent costs a fraction of a millisecond), each
# the draw nearest the target of this many uniform draws.
_SEEDS_PER_RESTART, _SCREENED_DRAWS = 2, 4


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
    flange = pin.SE3(quat_to_matrix(arm.flange_quat_wxyz), np.asarray(arm.flange_origin_m, dtype=float))
    model.addFrame(pin.Frame(FLANGE_FRAME, parent, flange, pin.FrameType.OP_FRAME))
    return model


def flange_pose(model: pin.Model, data: pin.Data, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flange position (3,) in m and orientation quaternion wxyz (4,) in the base frame."""
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    placement = data.oMf[model.getFrameId(FLANGE_FRAME)]
    return placement.translation.copy(), matrix_to_quat(placement.rotation)


def flange_jacobian(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Geometric Jacobian (6, nq) of the flange, frame LOCAL_WORLD_ALIGNED: rows 0-2 map dq to the
    linear velocity of the flange origin, rows 3-5 to the angular velocity, both in base axes."""
    fid = model.getFrameId(FLANGE_FRAME)
    return pin.computeFrameJacobian(model, data, np.asarray(q, dtype=float), fid, pin.LOCAL_WORLD_ALIGNED)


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

    Bounded Levenberg-Marquardt (`_descend`: numpy over pinocchio's frame Jacobian) on the position
    residual and the weighted rotation log error, at most `max_iter` iterations a seed, a seed that
    stops closing in given up early; seeds are q0 (or the middle of the range), then `restarts`
    uniform draws from a seeded generator, stopping at the first success. A target further from the
    first joint than the chain's length is refused after a single descent (the arm stretched
    towards it). Limits default to the model's; the best (lowest residual) solution is returned on
    failure.

    With `posture` (nq,) (a natural configuration, e.g. `ready_posture`) the arm's redundancy is
    used for it: each seed is solved with an extra residual `posture_weight` * (q - posture) (m per
    rad), then polished without it, then slid along the self-motion towards `posture`; of the
    solutions from the posture (and q0) seeds, else from `restarts` draws around the posture, else
    from the uniform draws, the one nearest `posture` (joint space) is returned. Deterministic for
    a given seed.
    """
    target_pos = _vector(target_pos, 3, "target_pos")
    target_rot = None if target_quat is None else quat_to_matrix(target_quat)
    lo = model.lowerPositionLimit.copy() if lower is None else np.asarray(lower, dtype=float)
    hi = model.upperPositionLimit.copy() if upper is None else np.asarray(upper, dtype=float)
    error = _PoseError(model, target_pos, target_rot)
    rng = np.random.default_rng(seed)
    seeds = [np.clip(_vector(q0, model.nq, "q0"), lo, hi) if q0 is not None else (lo + hi) / 2]
    if posture is not None:
        posture = np.clip(_vector(posture, model.nq, "posture"), lo, hi)
    if _beyond_reach(model, target_pos, tol):
        start = seeds[0] if q0 is not None or posture is None else posture
        return _ik_result(error, _descend(error, start, lo, hi, max_iter)[0], tol, orientation_tol)
    # each restart `_SEEDS_PER_RESTART` descents, from the draws nearest the target (least pose
    # error) of `_SCREENED_DRAWS` uniform draws each: a cheap FK per draw spares descents from seeds
    # far off the target, which mostly end in a local minimum
    seeds += _screened(error, rng.uniform(lo, hi, size=(restarts * _SEEDS_PER_RESTART * _SCREENED_DRAWS, model.nq)),
                       restarts * _SEEDS_PER_RESTART)
    if posture is not None:
        found = []
        draws = np.clip(posture + rng.normal(0.0, _POSTURE_SPREAD_RAD, (restarts * _SEEDS_PER_RESTART, model.nq)), lo, hi)
        near = list(draws)
        # the posture (and q0) seeds first, then draws around the posture, then the uniform draws:
        # each tier only when the ones before it found no solution
        for tier in ([posture] + seeds[:1] * (q0 is not None), near, seeds[1:]):
            found += [_posture_solve(error, start, posture, posture_weight, lo, hi, max_iter, tol, orientation_tol)
                      for start in tier]
            solved = [r for r in found if r.success]
            if solved:
                return min(solved, key=lambda r: float(np.linalg.norm(r.q - posture)))
        return min(found, key=_score)
    best = None
    for start in seeds:
        result = _ik_result(error, _descend(error, start, lo, hi, max_iter)[0], tol, orientation_tol)
        if best is None or _score(result) < _score(best):
            best = result
        if result.success:
            break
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


class _PoseError:
    """The flange's pose error at q and its Jacobian (d error / dq): position (m), then, with a
    target rotation, `_ORIENTATION_WEIGHT_M_PER_RAD` x the rotation log of target^T x current (rad)."""

    def __init__(self, model: pin.Model, target_pos: np.ndarray, target_rot: np.ndarray | None):
        self.model, self.data = model, model.createData()
        self.fid = model.getFrameId(FLANGE_FRAME)
        self.target_pos = target_pos
        self.target_rot_t = None if target_rot is None else np.ascontiguousarray(target_rot.T)

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, self.fid)
        j_local = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL)
        rot = placement.rotation
        r_pos = placement.translation - self.target_pos
        j_pos = rot @ j_local[:3]
        if self.target_rot_t is None:
            return r_pos, j_pos
        offset = self.target_rot_t @ rot
        w = _ORIENTATION_WEIGHT_M_PER_RAD
        return (np.concatenate([r_pos, w * pin.log3(offset)]),
                np.vstack([j_pos, w * (pin.Jlog3(offset) @ j_local[3:])]))

    def weighted_norm(self, q: np.ndarray) -> float:
        """The norm of the error vector at q (no Jacobian)."""
        pin.forwardKinematics(self.model, self.data, q)
        placement = pin.updateFramePlacement(self.model, self.data, self.fid)
        squared = float(np.sum((placement.translation - self.target_pos) ** 2))
        if self.target_rot_t is not None:
            rot = pin.log3(self.target_rot_t @ placement.rotation)
            squared += _ORIENTATION_WEIGHT_M_PER_RAD ** 2 * float(rot @ rot)
        return math.sqrt(squared)

    def errors(self, q: np.ndarray) -> tuple[float, float]:
        """(position error m, orientation error rad; 0.0 without a target rotation) at q."""
        pin.framesForwardKinematics(self.model, self.data, q)
        placement = self.data.oMf[self.fid]
        pos_err = float(np.linalg.norm(placement.translation - self.target_pos))
        if self.target_rot_t is None:
            return pos_err, 0.0
        return pos_err, float(np.linalg.norm(pin.log3(self.target_rot_t @ placement.rotation)))


def _descend(error: _PoseError, q, lo, hi, max_iter: int, posture=None, weight: float = 0.0,
             give_up: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt from q on the pose error (and, with `posture`, the residual
    weight * (q - posture)), kept within [lo, hi] by projection: a joint at a limit that the
    gradient pushes past it is held there for the step, the others take the damped Gauss-Newton
    step. Stops when converged, when no step helps even heavily damped (a local minimum), or, with
    `give_up`, when `_STALL_WINDOW` accepted steps have not cut the pose error by a tenth while it
    is still above `_STALL_FLOOR_M` (a seed that will not reach the target). Steps are at most
    `_MAX_STEP_RAD` long. Returns (q, pose error)."""
    q = np.clip(np.asarray(q, dtype=float), lo, hi)
    n = len(q)
    identity = np.eye(n)
    r, jac = error(q)
    pull = weight * (q - posture) if posture is not None else None
    cost = _cost(r, pull)
    damping = _LM_DAMPING
    history = [math.sqrt(r @ r)]
    for _ in range(max_iter):
        if history[-1] <= _CONVERGED_M and pull is None:
            break
        grad, hessian = jac.T @ r, jac.T @ jac
        if pull is not None:
            grad, hessian = grad + weight * pull, hessian + weight * weight * identity
        held = ((q <= lo) & (grad > 0)) | ((q >= hi) & (grad < 0))
        step = np.zeros(n)
        if held.any():
            free = ~held
            step[free] = -np.linalg.solve(hessian[np.ix_(free, free)] + damping * identity[:free.sum(), :free.sum()],
                                          grad[free])
        else:
            step = -np.linalg.solve(hessian + damping * identity, grad)
        length = float(np.linalg.norm(step))
        if length > _MAX_STEP_RAD:  # a trust region: long Gauss-Newton leaps land in far-off branches
            step *= _MAX_STEP_RAD / length
        trial = np.clip(q + step, lo, hi)
        r_trial, jac_trial = error(trial)
        pull_trial = weight * (trial - posture) if pull is not None else None
        cost_trial = _cost(r_trial, pull_trial)
        if cost_trial < cost:
            moved = float(np.linalg.norm(trial - q))
            q, r, jac, pull, cost = trial, r_trial, jac_trial, pull_trial, cost_trial
            damping = max(damping / 3.0, _LM_DAMPING_MIN)
            history.append(math.sqrt(r @ r))
            if moved < (_STEP_TOL_RAD if pull is None else _PULL_STEP_TOL_RAD):
                break
            if (give_up and len(history) > _STALL_WINDOW and history[-1] > _STALL_FLOOR_M
                    and history[-1] > _STALL_FACTOR * history[-1 - _STALL_WINDOW]):
                break
        else:
            damping *= 5.0
            if damping > _LM_DAMPING_MAX:
                break
    return q, r


def _screened(error: _PoseError, draws: np.ndarray, count: int) -> list[np.ndarray]:
    """The `count` draws (rows) nearest the target by pose error, nearest first (stable order)."""
    if count <= 0:
        return []
    errors = [error.weighted_norm(q) for q in draws]
    return [draws[i] for i in np.argsort(errors, kind="stable")[:count]]


def _cost(r: np.ndarray, pull: np.ndarray | None) -> float:
    return float(r @ r) + (0.0 if pull is None else float(pull @ pull))


def _posture_solve(error, start, posture, weight, lo, hi, max_iter, tol, orientation_tol) -> IKResult:
    """A seed solved with the pull towards `posture` (a short phase), polished to the pose alone
    (from next to the pulled solution, so it keeps its posture), then slid along the self-motion
    towards `posture` when it reached the pose."""
    q, _ = _descend(error, start, lo, hi, max(1, max_iter // 5), posture=posture, weight=weight, give_up=False)
    q, r = _descend(error, q, lo, hi, max_iter)
    result = _ik_result(error, q, tol, orientation_tol)
    if not result.success:
        return result
    return _ik_result(error, _slide_towards(error, q, r, posture, lo, hi), tol, orientation_tol)


def _slide_towards(error, q, r, posture, lo, hi, steps: int = 40, tol: float = 1e-9):
    """Move a solution along the arm's self-motion (the Jacobian's null space, where the pose does
    not change) towards `posture`, re-projecting onto the pose after each step; a step is kept only
    if it stays on the pose and comes nearer (a full step first, then shorter ones)."""
    best = q
    bound = max(float(np.linalg.norm(r)), tol)
    for _ in range(steps):
        _, jac = error(best)
        pull = posture - best
        tangent = pull - jac.T @ np.linalg.solve(jac @ jac.T + 1e-12 * np.eye(len(jac)), jac @ pull)
        if np.linalg.norm(tangent) < 1e-6:
            break
        distance = np.linalg.norm(best - posture)
        for fraction in (1.0, 0.5, 0.25):
            trial, r_trial = _descend(error, best + fraction * tangent, lo, hi, 5, give_up=False)
            if np.linalg.norm(r_trial) <= bound and np.linalg.norm(trial - posture) < distance:
                break
        else:
            break
        best = trial
    return best


def _beyond_reach(model: pin.Model, target_pos: np.ndarray, tol: float) -> bool:
    """Whether the target is further from the first joint's origin than the chain up to the flange
    is long (then no configuration reaches it; every joint revolute, so that origin never moves)."""
    frame = model.frames[model.getFrameId(FLANGE_FRAME)]
    length, joint = float(np.linalg.norm(frame.placement.translation)), frame.parentJoint
    while model.parents[joint] != 0:
        if not _revolute(model.joints[joint]):
            return False
        length += float(np.linalg.norm(model.jointPlacements[joint].translation))
        joint = model.parents[joint]
    if not _revolute(model.joints[joint]):
        return False
    return float(np.linalg.norm(target_pos - model.jointPlacements[joint].translation)) > length + tol


def _revolute(joint) -> bool:
    name = joint.shortname()
    return "Revolute" in name or name in ("JointModelRX", "JointModelRY", "JointModelRZ")


def _ik_result(error: _PoseError, q: np.ndarray, tol: float, orientation_tol: float) -> IKResult:
    pos_err, rot_err = error.errors(q)
    return IKResult(q=q, success=pos_err <= tol and rot_err <= orientation_tol,
                    position_error_m=pos_err, orientation_error_rad=rot_err)


def _score(result: IKResult) -> float:
    return result.position_error_m + _ORIENTATION_WEIGHT_M_PER_RAD * result.orientation_error_rad


def _vector(value, n: int, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: must be {n} finite numbers")
    return arr
