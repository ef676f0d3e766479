"""Reachability of a task's grasp and contact targets by the arm's flange, within joint limits."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from .description import SIA5, ArmDescription
from .kinematics import build_pinocchio, inverse_kinematics
from .rotations import matrix_to_quat, quat_to_matrix

# A joint limit widened to this for the diagnosis "which joint would have to go past its limit".
_UNLIMITED_RAD = 2 * np.pi


@dataclass(frozen=True)
class ReachResult:
    name: str
    reachable: bool
    q: np.ndarray | None  # joint angles (rad) when reachable, else the best attempt within limits
    position_error_m: float
    reason: str  # "" when reachable


def reachability(
    targets,
    *,
    base_pos=(0.0, 0.0, 0.0),
    base_quat=(1.0, 0.0, 0.0, 0.0),
    arm: ArmDescription = SIA5,
    tol: float = 1e-4,
    orientation_tol: float = 1e-3,
) -> list[ReachResult]:
    """For each `(name, pos_world, quat_world_or_None)` target of the flange, whether the arm mounted
    at `base_pos`/`base_quat` (wxyz, world) reaches it with every joint within its limits.

    A target beyond the arm's reach bound is reported without solving; one that IK cannot reach
    within limits but can with limits lifted names the joints that would have to pass theirs.
    """
    model = _pinocchio_model(arm)
    base = pin.SE3(quat_to_matrix(base_quat), _point(base_pos, "base_pos"))
    base_inv = base.inverse()
    results = []
    for index, target in enumerate(targets):
        name, pos_world, quat_world = _unpack(target, index)
        pos_base = base_inv.act(pos_world)
        quat_base = None if quat_world is None else matrix_to_quat(base_inv.rotation @ quat_to_matrix(quat_world))
        results.append(_reach_one(model, arm, name, pos_base, quat_base, tol, orientation_tol))
    return results


@lru_cache(maxsize=8)
def _pinocchio_model(arm: ArmDescription) -> pin.Model:
    """The arm's pinocchio model, built once per description (an editor checks targets one by one;
    nothing here changes the model)."""
    return build_pinocchio(arm)


def _reach_one(model, arm, name, pos_base, quat_base, tol, orientation_tol) -> ReachResult:
    distance = float(np.linalg.norm(pos_base - arm.shoulder_m))
    if distance > arm.max_reach_m + tol:
        return ReachResult(name, False, None, distance - arm.max_reach_m,
                           f"out of reach: {distance:.2f} m from the shoulder, arm reaches {arm.max_reach_m:.2f} m")
    fit = inverse_kinematics(model, pos_base, quat_base, tol=tol, orientation_tol=orientation_tol)
    if fit.success:
        return ReachResult(name, True, fit.q, fit.position_error_m, "")
    return ReachResult(name, False, fit.q, fit.position_error_m, _why_not(model, arm, pos_base, quat_base, tol, orientation_tol, fit))


def _why_not(model, arm, pos_base, quat_base, tol, orientation_tol, fit) -> str:
    """Name the joints whose limit stands in the way: first any single joint whose range alone,
    lifted, lets IK succeed; else the joints outside their range when every limit is lifted."""
    lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    # with every limit lifted first: a pose no configuration reaches needs no joint-by-joint search
    # (a solution with one limit lifted is one with all lifted)
    free = inverse_kinematics(model, pos_base, quat_base, q0=fit.q, tol=tol, orientation_tol=orientation_tol,
                              lower=np.full(model.nq, -_UNLIMITED_RAD), upper=np.full(model.nq, _UNLIMITED_RAD))
    beyond_all = _outside(arm, free.q) if free.success else []
    blocking = []
    for i in range(model.nq if free.success else 0):
        lo_i, hi_i = lo.copy(), hi.copy()
        lo_i[i], hi_i[i] = -_UNLIMITED_RAD, _UNLIMITED_RAD
        one = inverse_kinematics(model, pos_base, quat_base, q0=fit.q, tol=tol, orientation_tol=orientation_tol,
                                 restarts=2, lower=lo_i, upper=hi_i)
        if one.success and _outside(arm, one.q):
            blocking.append(arm.joint_names[i])
    blocking = blocking or beyond_all
    if blocking:
        many = len(blocking) > 1
        return f"needs joint{'s' if many else ''} {', '.join(blocking)} beyond {'their' if many else 'its'} limit"
    what = "pose" if quat_base is not None else "position"
    return (f"no joint solution for this {what} within limits (best: {fit.position_error_m * 1000:.1f} mm, "
            f"{np.rad2deg(fit.orientation_error_rad):.1f} deg off)")


def _outside(arm, q) -> list[str]:
    """Names of the joints whose angle (up to whole turns) is outside its range."""
    wrapped = _nearest_in_range(q, arm.lower, arm.upper)
    return [n for n, v, lo, hi in zip(arm.joint_names, wrapped, arm.lower, arm.upper) if v < lo - 1e-9 or v > hi + 1e-9]


def _nearest_in_range(q, lower, upper):
    """Each angle shifted by a multiple of 2 pi towards the middle of its range."""
    middle = (lower + upper) / 2
    return q - 2 * np.pi * np.round((q - middle) / (2 * np.pi))


def _unpack(target, index):
    try:
        name, pos, quat = target
    except (TypeError, ValueError):
        raise ValueError(f"targets[{index}]: must be (name, pos_world, quat_world_or_None)") from None
    return str(name), _point(pos, f"targets[{index}].pos"), quat


def _point(value, field):
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: must be 3 finite numbers (m)")
    return arr
