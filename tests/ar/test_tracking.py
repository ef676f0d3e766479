"""Head tracking: ArUco on synthetic renders, the one-euro filter, prediction, misregistration on
replay, lost markers."""

import numpy as np
import pytest
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from studio.ar.feedback import draw_feedback
from studio.ar.projection import off_axis
from studio.ar.tracking import (ARM_MARKER_IDS, ArmMarkers, HeadEstimator, HeadTracker, MarkerTracker, OneEuroFilter,
                                render_marker_view)

K = np.array([[900.0, 0, 639.5], [0, 900.0, 359.5], [0, 0, 1]])
SIZE = (1280, 720)
MARKER_M = 0.08


def camera_from_marker(pos, euler_deg):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", euler_deg, degrees=True).as_matrix()
    T[:3, 3] = pos
    return T


def test_one_euro_with_zero_beta_is_a_first_order_low_pass():
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.normal(size=300))
    rate, cutoff = 30.0, 1.5
    f = OneEuroFilter(min_cutoff_hz=cutoff, beta=0.0)
    ours = np.array([f(i / rate, v) for i, v in enumerate(x)])
    tau = 1 / (2 * np.pi * cutoff)
    a = 1 / (1 + tau * rate)
    ref = lfilter([a], [1, -(1 - a)], x[1:], zi=[(1 - a) * x[0]])[0]
    assert np.allclose(ours[1:], ref, atol=1e-12)


def test_one_euro_follows_fast_motion_better_with_beta_and_smooths_rest():
    t = np.arange(0, 3, 1 / 30)
    rng = np.random.default_rng(1)
    truth = np.where(t < 1.5, 0.0, 0.3 * (t - 1.5))  # rest, then 0.3 m/s
    noisy = truth + rng.normal(0, 0.001, len(t))
    lag = {}
    for beta in (0.0, 2.0):
        f = OneEuroFilter(1.0, beta)
        out = np.array([f(a, b) for a, b in zip(t, noisy)])
        lag[beta] = np.abs(out - truth)[t > 2.5].mean()
        assert out[(t > 0.5) & (t < 1.5)].std() < 0.5 * noisy[(t > 0.5) & (t < 1.5)].std()
    assert lag[2.0] < 0.5 * lag[0.0]


@pytest.mark.parametrize("pos, euler", [([0.05, -0.03, 1.2], [195, 10, 5]), ([-0.1, 0.05, 1.1], [170, -20, 30]),
                                        ([0.0, 0.0, 1.4], [180, 0, 0])])
def test_aruco_head_pose_bias_and_jitter_on_synthetic_renders(pos, euler):
    T = camera_from_marker(pos, euler)
    rng = np.random.default_rng(2)
    tracker = MarkerTracker(K, None, MARKER_M)
    estimates = []
    for _ in range(15):
        image = render_marker_view(K, SIZE, 0, MARKER_M, T, noise=2.0, rng=rng)
        estimates.append(tracker.detect(image)[0])
    estimates = np.array(estimates)
    h = MARKER_M / 2
    corners = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]]) @ T[:3, :3].T + T[:3, 3]
    px = corners @ K.T
    px = px[:, :2] / px[:, 2:]
    assert np.linalg.norm(px[1] - px[0]) >= 50  # the marker is ≥ 50 px
    assert np.linalg.norm(estimates.mean(axis=0) - T[:3, 3]) <= 0.002
    assert np.linalg.norm(estimates.std(axis=0)) <= 0.0005


def misregistration(latency_s, predict=True, seconds=4.0):
    """Screen-plane error [m] of content within 0.3 m of the screen, head moving at up to 0.3 m/s,
    tracked at 30 Hz (noise 0.3 mm) with `latency_s`, rendered at 120 Hz."""
    screen = np.array([[0, -0.28, 0.52], [0, 0.28, 0.52], [0, -0.28, 1.37]], float)
    D = 0.8
    rng = np.random.default_rng(3)

    def head(t):  # peak speed 0.3 m/s
        return np.array([D, 0.15 * np.sin(2 * t), 0.95 + 0.05 * np.sin(1.3 * t)])

    est = HeadEstimator(max_lead_s=0.2 if predict else 0.0)
    content = np.array([[dx, y, z] for dx in (-0.3, -0.15, 0.15, 0.3) for y in (-0.2, 0.2) for z in (0.6, 1.2)])
    errors, next_sample = [], 0.0
    for t in np.arange(0, seconds, 1 / 120):
        while next_sample + latency_s <= t:  # measurements arrive `latency_s` after they were taken
            est.measure(next_sample, head(next_sample) + rng.normal(0, 0.0003, 3))
            next_sample += 1 / 30
        if t < 1.0:
            continue
        eye = est.predict(t).position
        true_view, our_view = off_axis(screen, head(t), 0.05, 10), off_axis(screen, eye, 0.05, 10)
        # where content lands on the screen (metres on the screen plane)
        half_size = np.array([0.28, 0.425])  # NDC ±1 spans the screen's width and height
        errors.append(np.linalg.norm((true_view.ndc(content)[:, :2] - our_view.ndc(content)[:, :2]) * half_size, axis=1))
    return np.max(errors)


def test_replay_misregistration_at_0_3_m_per_s_with_30_hz_tracking():
    with_prediction = misregistration(latency_s=0.05)
    without = misregistration(latency_s=0.05, predict=False)
    assert with_prediction <= 0.005
    assert with_prediction < 0.5 * without  # prediction is what covers the latency


def test_a_lost_marker_holds_the_last_pose_and_is_flagged_then_shown():
    T = camera_from_marker([0.0, 0.0, 1.0], [180, 0, 0])
    tracker = HeadTracker(MarkerTracker(K, None, MARKER_M))
    seen = render_marker_view(K, SIZE, 0, MARKER_M, T)
    blank = np.full((SIZE[1], SIZE[0]), 110, np.uint8)
    assert tracker.update(0.0, seen) and tracker.update(1 / 30, seen)
    held = tracker.head(1 / 30).position
    assert not tracker.update(2 / 30, blank)
    p = tracker.head(0.9)
    assert p.lost and np.allclose(p.position, held) and p.lost_for_s == pytest.approx(0.9 - 1 / 30)
    quiet = draw_feedback(np.zeros((200, 320, 3), np.uint8), {}, lost_for_s=0.1)
    notice = draw_feedback(np.zeros((200, 320, 3), np.uint8), {}, lost_for_s=p.lost_for_s)
    assert quiet.max() == 0 and notice.max() > 0
    assert tracker.update(1.0, seen) and not tracker.head(1.0).lost
    with pytest.raises(ValueError, match="image: must be a uint8"):
        tracker.update(1.1, np.zeros((10, 10), np.float64))


def test_arm_markers_are_found_by_their_ids():
    tracker = MarkerTracker(K, None, 0.05)
    truth = {"hand": [-0.2, 0.05, 1.0], "elbow": [0.0, -0.05, 1.1], "shoulder": [0.2, 0.0, 1.2]}
    image = np.full((SIZE[1], SIZE[0]), 110, np.uint8)
    for name, pos in truth.items():
        one = render_marker_view(K, SIZE, ARM_MARKER_IDS[name], 0.05, camera_from_marker(pos, [180, 5, 0]))
        mask = one != 110
        image[mask] = one[mask]
    found = tracker.detect(image)
    for name, pos in truth.items():
        assert np.linalg.norm(found[ARM_MARKER_IDS[name]] - pos) <= 0.003
    arm = ArmMarkers(tracker)
    positions, visible = arm.sample(image)
    assert visible.all() and np.allclose(positions, list(truth.values()), atol=0.003)
    held, visible = arm.sample(np.full_like(image, 110))  # all hidden: last positions, flagged
    assert not visible.any() and np.array_equal(held, positions)


def test_goal_feedback_draws_the_fill_indicator_and_progress_bars():
    empty = draw_feedback(np.zeros((400, 640, 3), np.uint8), {"paint": ("paint_coverage", 0.0)})
    half = draw_feedback(np.zeros((400, 640, 3), np.uint8), {"paint": ("paint_coverage", 0.5)})
    full = draw_feedback(np.zeros((400, 640, 3), np.uint8), {"paint": ("paint_coverage", 1.0)})
    green = lambda im: int(((im[..., 1] > 150) & (im[..., 0] < 100)).sum())  # noqa: E731
    assert green(empty) < green(half) < green(full)
    assert green(half) == pytest.approx(green(full) / 2, rel=0.1)
    bars = draw_feedback(np.zeros((400, 640, 3), np.uint8), {"open": ("drawer_open", 0.25), "lift": ("crate_transfer", 0.75)})
    blue = (bars[..., 2] > 200) & (bars[..., 0] < 100)
    rows = np.flatnonzero(blue.any(axis=1))
    assert len(rows) and blue[rows[0]].sum() < blue[rows[-1]].sum()  # the drawer bar is shorter than the crates'
