"""The session's per-tick float paths against the numpy forms they replace."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from haptics.admittance import Admittance
from haptics.robot.rotations import quat_to_matrix
from studio.session.humans import Abilities, Hand
from studio.session.runtime import ROTATIONS_BLOCKED, OrientationHold, _mean


def test_the_mean_of_progress_equals_numpys_bit_for_bit():
    rng = np.random.default_rng(0)
    for n in range(1, 12):
        for _ in range(500):
            values = list(rng.random(n) * rng.choice([1e-3, 1.0, 1e3]))
            assert _mean(values) == float(np.mean(values))


class _State:
    def __init__(self, quat):
        self.flange_quat = np.asarray(quat, float)


@pytest.mark.parametrize("free", [None, "all", (1.0, 0.0, 0.0), (0.0, 0.6, 0.8)])
def test_orientation_hold_equals_the_numpy_form(free):
    rng = np.random.default_rng(1)
    for seed in range(50):
        target = Rotation.random(random_state=seed).as_quat()[[3, 0, 1, 2]]
        current = Rotation.random(random_state=seed + 100).as_quat()[[3, 0, 1, 2]] * rng.uniform(0.5, 2.0)
        state = _State(current)
        hold = OrientationHold(Admittance(2.0, 20.0, dt=0.001, axes=ROTATIONS_BLOCKED), lambda: state, target,
                               free_axis_flange=free)
        wrench = rng.normal(size=6)
        out = hold.step(wrench)
        # the numpy form: the admittance's command with the error quaternion's vector part as the angular
        reference = Admittance(2.0, 20.0, dt=0.001, axes=ROTATIONS_BLOCKED).step(wrench).copy()
        tw, tx, ty, tz = target
        cw, cx, cy, cz = current
        err = np.array([-tw * cx + tx * cw - ty * cz + tz * cy, -tw * cy + tx * cz + ty * cw - tz * cx,
                        -tw * cz - tx * cy + ty * cx + tz * cw])
        reference[3:] = 2.0 * hold.gain * np.sign(tw * cw + tx * cx + ty * cy + tz * cz) * err
        if free == "all":
            reference[3:] = 0.0
        elif free is not None:
            axis = quat_to_matrix(current) @ (np.asarray(free) / np.linalg.norm(free))
            reference[3:] -= (reference[3:] @ axis) * axis
        assert np.allclose(out, reference, rtol=1e-12, atol=1e-12)


def test_orientation_hold_refuses_a_zero_quaternion_as_the_checked_rotation_does():
    state = _State([0.0, 0.0, 0.0, 0.0])
    hold = OrientationHold(Admittance(2.0, 20.0, dt=0.001, axes=ROTATIONS_BLOCKED), lambda: state, (1, 0, 0, 0),
                           free_axis_flange=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="quat_wxyz"):
        hold.step(np.zeros(6))


def numpy_hand_step(hand, dt, x, v, x_ref, v_ref, press, noise):
    """Hand.step as it was written with numpy arrays, given the noise it draws."""
    def spring(error, rate):
        if hand.axis is None:
            return hand.k * error + hand.b * rate
        a = hand.axis
        ea, ra = float(error @ a), float(rate @ a)
        return hand.k * (error - ea * a) + hand.b * (rate - ra * a) + (hand.k_axial * ea + hand.b_axial * ra) * a
    error = x_ref - x
    force = spring(error, v_ref - v) + hand.learnt
    if press is not None:
        force = force + press
    learnt = hand.learnt
    if hand.ki:
        learnt = learnt + hand.ki * spring(error, np.zeros(3)) * dt
        learnt = learnt * min(1.0, hand.max_force() / max(float(np.linalg.norm(learnt)), 1e-9))
    force = force + noise
    norm = float(np.linalg.norm(force))
    if norm > hand.max_force():
        force = force * (hand.max_force() / norm)
    return force, learnt


@pytest.mark.parametrize("axis", [None, (0.0, 0.6, 0.8)])
def test_the_hands_float_step_equals_the_numpy_form(axis):
    rng = np.random.default_rng(2)
    hand = Hand(Abilities(max_force_n=30.0, noise_n=0.5), 400.0, 25.0, axis=axis, axial_stiffness=100.0,
                axial_damping=5.0, integral_per_s=2.0, seed=3)
    twin = np.random.default_rng(3)  # the hand's own noise stream, drawn alongside
    for _ in range(200):
        x, v, x_ref, v_ref, press = (rng.normal(scale=0.05, size=3) for _ in range(5))
        before = hand.learnt.copy()
        hand.learnt = before
        expected_hand = Hand(hand.abilities, hand.k, hand.b, axis=axis, axial_stiffness=100.0, axial_damping=5.0,
                             integral_per_s=2.0)
        expected_hand.learnt, expected_hand.work_s = before, hand.work_s
        force, learnt = numpy_hand_step(expected_hand, 0.001, x, v, x_ref, v_ref, press, twin.normal(0.0, 0.5, 3))
        out = hand.step(0.001, x, v, x_ref, v_ref, press)
        assert np.allclose(out, force, rtol=1e-12, atol=1e-12)
        assert np.allclose(hand.learnt, learnt, rtol=1e-12, atol=1e-12)


def numpy_arm_markers(arm, hand, force, dt, effort):
    """`ArmModel.markers` as it was written in numpy (the reference for its float form)."""
    from studio.session.body import EASY_REACH, FOREARM_M, SHRUG_M_PER_N, SWIVEL_PER_N, UPPER_ARM_M, POSTURE_TIME_S

    magnitude = float(np.linalg.norm(force))
    effort = magnitude if effort is None else effort + (magnitude - effort) * min(1.0, dt / POSTURE_TIME_S)
    reach = UPPER_ARM_M + FOREARM_M
    shoulder = arm.rest + arm.up * SHRUG_M_PER_N * effort
    to_hand = hand - shoulder
    d = float(np.linalg.norm(to_hand))
    axis = to_hand / d
    if d > EASY_REACH * reach:
        shoulder = shoulder + axis * (d - EASY_REACH * reach)
        d = EASY_REACH * reach
    a = float(np.arccos(np.clip((UPPER_ARM_M ** 2 + d ** 2 - FOREARM_M ** 2) / (2 * UPPER_ARM_M * d), -1.0, 1.0)))
    down = -arm.up - float(-arm.up @ axis) * axis
    down /= np.linalg.norm(down)
    swivel = arm.swivel_rest + SWIVEL_PER_N * effort
    around = np.cos(swivel) * down + np.sin(swivel) * np.cross(axis, down)
    elbow = shoulder + UPPER_ARM_M * (np.cos(a) * axis + np.sin(a) * around)
    return np.concatenate([hand, elbow, shoulder]), effort


def test_the_virtual_arms_float_markers_equal_the_numpy_form_and_keep_its_segment_lengths():
    from studio.session.arm import ArmModel
    from studio.session.body import FOREARM_M, UPPER_ARM_M

    rng = np.random.default_rng(3)
    for seed in range(100):
        up = rng.normal(size=3)
        up /= np.linalg.norm(up)
        rest = rng.normal(0.0, 0.3, 3)
        arm, effort = ArmModel(rest, up, np.random.default_rng(seed)), None
        for _ in range(10):
            hand, force = arm.rest + rng.normal(0.0, 0.35, 3), rng.normal(0.0, 20.0, 3)
            expected, effort = numpy_arm_markers(arm, hand, force, 0.05, effort)
            got = arm.markers(hand, force, 0.05)
            np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
            h, e, s = got.reshape(3, 3)
            assert np.linalg.norm(e - s) == pytest.approx(UPPER_ARM_M, abs=1e-12)
            if np.linalg.norm(h - s) < UPPER_ARM_M + FOREARM_M - 1e-9:  # within reach: the forearm fits
                assert np.linalg.norm(h - e) == pytest.approx(FOREARM_M, abs=1e-9)
