"""The IK solver against an independent one: scipy's bounded trust-region least squares (the solver
IK used before), multi-started the same way, on random reachable and unreachable targets."""
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import least_squares

from haptics.robot import SIA5, build_pinocchio, flange_pose, inverse_kinematics, ready_posture
from haptics.robot.kinematics import FLANGE_FRAME
from haptics.robot.rotations import quat_to_matrix as rotation_from_wxyz

TOL, ORIENTATION_TOL, WEIGHT = 1e-4, 1e-3, 0.2


def scipy_ik(model, pos, quat, seed, restarts=8):
    """Bounded TRF on the position and weighted rotation-log residual with a finite-difference-free
    Jacobian from pinocchio; seeds: the middle of the ranges, then `restarts` uniform draws."""
    data, fid = model.createData(), model.getFrameId(FLANGE_FRAME)
    target = rotation_from_wxyz(quat)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit

    def residual(q):
        pin.framesForwardKinematics(model, data, q)
        m = data.oMf[fid]
        return np.concatenate([m.translation - pos, WEIGHT * pin.log3(target.T @ m.rotation)])

    def jacobian(q):
        pin.framesForwardKinematics(model, data, q)
        j_local = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
        rot = data.oMf[fid].rotation
        return np.vstack([rot @ j_local[:3], WEIGHT * pin.Jlog3(target.T @ rot) @ j_local[3:]])

    rng = np.random.default_rng(seed)
    for start in [(lo + hi) / 2] + [rng.uniform(lo, hi) for _ in range(restarts)]:
        fit = least_squares(residual, start, jac=jacobian, bounds=(lo, hi), method="trf",
                            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=100)
        r = residual(np.clip(fit.x, lo, hi))
        if np.linalg.norm(r[:3]) <= TOL and np.linalg.norm(r[3:]) / WEIGHT <= ORIENTATION_TOL:
            return True
    return False


def targets(seed=11):
    """100 poses of random configurations (reachable), 80 random poses inside the reach sphere
    (mostly unreachable: the orientation is arbitrary) and 20 beyond it."""
    model = build_pinocchio()
    data = model.createData()
    rng = np.random.default_rng(seed)
    out = [flange_pose(model, data, q) for q in rng.uniform(SIA5.lower, SIA5.upper, size=(100, SIA5.nq))]
    for radius in np.concatenate([rng.uniform(0.1, SIA5.max_reach_m, 80), rng.uniform(SIA5.max_reach_m + 0.01, 1.5, 20)]):
        direction = rng.normal(size=3)
        quat = rng.normal(size=4)
        out.append((SIA5.shoulder_m + radius * direction / np.linalg.norm(direction), quat / np.linalg.norm(quat)))
    return out


def assert_solution(model, fit, pos, quat):
    """A success is a real one: forward kinematics (framesForwardKinematics, independent of the
    solver's Jacobian path) within both tolerances, every joint within its limits."""
    got_pos, got_quat = flange_pose(model, model.createData(), fit.q)
    assert np.linalg.norm(got_pos - pos) <= TOL
    assert np.linalg.norm(pin.log3(rotation_from_wxyz(quat).T @ rotation_from_wxyz(got_quat))) <= ORIENTATION_TOL
    assert np.all(fit.q >= SIA5.lower) and np.all(fit.q <= SIA5.upper)
    assert fit.position_error_m <= TOL and fit.orientation_error_rad <= ORIENTATION_TOL


@pytest.mark.slow
def test_ik_solves_every_target_scipy_solves_on_200_random_targets():
    model = build_pinocchio()
    cases = targets()
    solved_ref, solved_new, solved_posture, posture_misses = 0, 0, 0, 0
    for i, (pos, quat) in enumerate(cases):
        beyond = np.linalg.norm(pos - SIA5.shoulder_m) > SIA5.max_reach_m
        reference = False if beyond else scipy_ik(model, pos, quat, seed=i)  # beyond: no configuration reaches it
        fit = inverse_kinematics(model, pos, quat, seed=i)
        natural = inverse_kinematics(model, pos, quat, seed=i, posture=ready_posture(SIA5, pos), restarts=2)
        for result in (fit, natural):
            if result.success:
                assert_solution(model, result, pos, quat)
            else:
                assert np.all(result.q >= SIA5.lower) and np.all(result.q <= SIA5.upper)
        if reference:
            assert fit.success, (i, fit)
            # with a posture and two restarts (9 seeds, 5 of them near the posture): scipy with as
            # many random restarts (3 seeds) rarely solves one it misses (both are local solvers)
            posture_misses += not natural.success and scipy_ik(model, pos, quat, seed=i, restarts=2)
        if beyond:
            assert not fit.success and not natural.success
            assert fit.position_error_m >= np.linalg.norm(pos - SIA5.shoulder_m) - SIA5.max_reach_m - 1e-9
        solved_ref += reference
        solved_new += fit.success
        solved_posture += natural.success
    assert solved_new >= solved_ref >= 100 * 0.95  # the reachable hundred, nearly all, by both
    assert solved_posture >= solved_ref and posture_misses <= 2


def test_ik_within_narrowed_limits_and_deterministic():
    model = build_pinocchio()
    q_true = np.array([0.4, 0.3, -0.2, 0.5, 0.1, -0.3, 0.2])
    pos, quat = flange_pose(model, model.createData(), q_true)
    lower, upper = q_true - 0.25, q_true + 0.25
    fit = inverse_kinematics(model, pos, quat, lower=lower, upper=upper, restarts=4)
    assert fit.success
    assert np.all(fit.q >= lower) and np.all(fit.q <= upper)
    again = inverse_kinematics(model, pos, quat, lower=lower, upper=upper, restarts=4)
    np.testing.assert_array_equal(fit.q, again.q)


def test_ik_solution_on_a_joint_limit():
    """A target whose only nearby solution has a joint at its limit (U at +115 deg): the descent
    holds the joint there and still reaches the pose exactly."""
    model = build_pinocchio()
    q_true = np.deg2rad([20.0, 30.0, 10.0, 115.0, 20.0, -40.0, 10.0])
    pos, quat = flange_pose(model, model.createData(), q_true)
    fit = inverse_kinematics(model, pos, quat, q0=q_true + np.deg2rad([3, -3, 2, 0, 2, 2, -2]), restarts=0)
    assert fit.success
    assert_solution(model, fit, pos, quat)


def test_ik_refuses_a_target_beyond_the_chain_and_returns_its_nearest_stretch():
    model = build_pinocchio()
    pos = SIA5.shoulder_m + np.array([0.0, 0.9, 0.2])
    fit = inverse_kinematics(model, pos)
    distance = float(np.linalg.norm(pos - SIA5.shoulder_m))
    assert not fit.success
    # the best attempt is the arm stretched towards it: no further off than the reach bound allows
    # by much, and never closer than it (the bound holds for every configuration)
    assert distance - SIA5.max_reach_m - 1e-9 <= fit.position_error_m < distance - SIA5.max_reach_m + 0.05
    assert np.all(fit.q >= SIA5.lower) and np.all(fit.q <= SIA5.upper)
