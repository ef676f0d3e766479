"""Off-axis projection (Kooima), its application to MuJoCo's renderer, and stereo disparity."""

import mujoco
import numpy as np
import pytest
from scipy import ndimage

from studio.ar.projection import ProjectionError, off_axis
from studio.ar.render import ViewRenderer
from studio.ar.stereo import eye_positions, side_by_side, stereo_views

W, H = 1280, 800
RNG = np.random.default_rng(7)


def random_screen(rng):
    """A random rectangle: centre, two orthonormal edges, a size."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    right, up = q[:, 0], q[:, 1]
    centre = rng.uniform(-1, 1, 3)
    w, h = rng.uniform(0.3, 2.0, 2)
    ll = centre - w / 2 * right - h / 2 * up
    return np.array([ll, ll + w * right, ll + h * up]), np.cross(right, up)


def eye_in_front(corners, normal, rng):
    centre = corners[0] + 0.5 * (corners[1] - corners[0]) + 0.5 * (corners[2] - corners[0])
    lateral = rng.uniform(-0.8, 0.8, 3)
    lateral -= (lateral @ normal) * normal
    return centre + rng.uniform(0.2, 3.0) * normal + lateral


@pytest.mark.parametrize("trial", range(20))
def test_screen_corners_land_on_the_ndc_corners(trial):
    rng = np.random.default_rng(trial)
    corners, normal = random_screen(rng)
    view = off_axis(corners, eye_in_front(corners, normal, rng), 0.01, 10.0)
    upper_right = corners[1] + corners[2] - corners[0]
    ndc = view.ndc(np.vstack([corners, upper_right]))
    assert np.allclose(ndc[:, :2], [[-1, -1], [1, -1], [-1, 1], [1, 1]], atol=1e-12)
    assert np.all(np.abs(ndc[:, 2]) <= 1)


def test_points_on_the_screen_plane_keep_their_pixel_from_any_eye():
    for trial in range(20):
        rng = np.random.default_rng(100 + trial)
        corners, normal = random_screen(rng)
        ab = rng.uniform(-0.5, 1.5, (50, 2))  # inside and outside the rectangle, on its plane
        points = corners[0] + ab[:, :1] * (corners[1] - corners[0]) + ab[:, 1:] * (corners[2] - corners[0])
        expected = np.c_[ab[:, 0] * W, (1 - ab[:, 1]) * H]
        for _ in range(5):
            view = off_axis(corners, eye_in_front(corners, normal, rng), 0.05, 50.0)
            assert np.max(np.abs(view.pixels(points, W, H) - expected)) <= 1e-9


def test_a_centred_eye_gives_a_symmetric_frustum_and_an_offset_eye_does_not():
    corners = np.array([[0, -0.28, 0.52], [0, 0.28, 0.52], [0, -0.28, 1.37]], float)
    f = off_axis(corners, [0.9, 0.0, 0.945], 0.1, 10).frustum
    assert f.left == pytest.approx(-f.right, abs=1e-12) and f.bottom == pytest.approx(-f.top, abs=1e-12)
    assert f.right - f.left == pytest.approx(0.56 * 0.1 / 0.9) and f.near == 0.1 and f.far == 10
    g = off_axis(corners, [0.9, 0.2, 1.2], 0.1, 10).frustum
    assert g.left + g.right < -0.01 and g.bottom + g.top < -0.01  # eye right of and above the centre


@pytest.mark.parametrize("corners, eye, match", [
    ([[0, -1, 0], [0, 1, 0], [0, -1, 1]], [0, 0, 0.5], "on the screen plane"),
    ([[0, -1, 0], [0, 1, 0], [0, -1, 1]], [-1, 0, 0.5], "behind the screen plane"),
    ([[0, 0, 0], [0, 0, 0], [0, 0, 1]], [1, 0, 0], "degenerate screen"),
    ([[0, 0, 0], [0, 1, 0], [0, 0.5, 1]], [1, 0, 0], "right angles"),
    ([[0, 0, 0], [0, 1, 0]], [1, 0, 0], "corners: must be a \\(3, 3\\) array"),
    ([[0, -1, 0], [0, 1, 0], [0, -1, 1]], [np.nan, 0, 0], "eye: must be 3 finite numbers"),
])
def test_bad_screens_and_eyes_are_refused_with_the_rule(corners, eye, match):
    with pytest.raises(ProjectionError, match=match):
        off_axis(np.array(corners, float), np.array(eye, float), 0.1, 10)


# ------------------------------------------------------------- MuJoCo renders at 1280×800

SCREEN = np.array([[0, -0.5, 0.5], [0, 0.5, 0.5], [0, -0.5, 1.1]])  # normal +x
ON_SCREEN = np.array([[0, 0.0, 0.8], [0, 0.3, 0.6], [0, -0.2, 1.0], [0, -0.46, 0.54], [0, 0.46, 1.06]])


def disc_scene(centres, normal_axis_quat=(0.7071068, 0, 0.7071068, 0), radius=0.01):
    """Thin discs (their axis along x, so they lie flat in planes of constant x)."""
    spec = mujoco.MjSpec()
    for p in centres:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[radius, 0.0002, 0], pos=list(p),
                                quat=list(normal_axis_quat))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def centroids(seg, n):
    ids = seg[..., 0]
    return np.array([(cx + 0.5, cy + 0.5) for cy, cx in ndimage.center_of_mass(np.ones_like(ids), ids, range(n))])


@pytest.fixture(scope="module")
def disc_renderer():
    model, data = disc_scene(ON_SCREEN)
    with ViewRenderer(model, W, H) as r:
        yield r, data


@pytest.mark.parametrize("eye", [[1.0, 0.0, 0.8], [0.8, 0.3, 1.0], [1.2, -0.4, 0.5], [0.6, 0.6, 1.3]])
def test_mujoco_renders_points_on_the_screen_at_the_same_pixel_from_any_eye(disc_renderer, eye):
    renderer, data = disc_renderer
    view = off_axis(SCREEN, np.array(eye, float), 0.05, 10)
    seg = renderer.render(data, view, mode="segmentation")
    ab = np.c_[(ON_SCREEN[:, 1] + 0.5) / 1.0, (ON_SCREEN[:, 2] - 0.5) / 0.6]
    expected = np.c_[ab[:, 0] * W, (1 - ab[:, 1]) * H]  # independent of the eye
    assert np.max(np.linalg.norm(centroids(seg, len(ON_SCREEN)) - expected, axis=1)) <= 0.5


def test_stereo_disparity_matches_ipd_times_depth_ratio_in_math_and_in_mujoco():
    ipd, head = 0.063, np.array([0.9, 0.05, 0.85])
    D = head[0]  # the screen plane is x = 0
    depths = np.array([0.45, 0.6, 0.9, 1.4, 2.0])  # in front of, on and behind the screen
    points = np.c_[D - depths, np.full(5, 0.05) + [-0.15, -0.1, 0.0, 0.1, 0.2], np.full(5, 0.8)]
    left, right = stereo_views(head, SCREEN, ipd, 0.05, 10)
    px_per_m = W / 1.0
    expected = ipd * (D - depths) / depths * px_per_m  # x_left - x_right on the screen, in pixels
    math_disparity = left.pixels(points, W, H)[:, 0] - right.pixels(points, W, H)[:, 0]
    assert np.max(np.abs(math_disparity - expected)) <= 1e-6
    model, data = disc_scene(points, radius=0.006)
    with ViewRenderer(model, W, H) as r:
        cl = centroids(r.render(data, left, mode="segmentation"), 5)
        cr = centroids(r.render(data, right, mode="segmentation"), 5)
    assert np.max(np.abs((cl[:, 0] - cr[:, 0]) - expected)) <= 0.5
    assert np.max(np.abs(cl[:, 1] - cr[:, 1])) <= 0.5  # no vertical parallax


def test_eyes_are_ipd_apart_along_the_screen_right_and_side_by_side_joins_halves():
    left, right = eye_positions([1, 0, 1], SCREEN, 0.063)
    assert np.allclose(right - left, [0, 0.063, 0])
    a, b = np.zeros((4, 3, 3), np.uint8), np.ones((4, 3, 3), np.uint8)
    joined = side_by_side(a, b)
    assert joined.shape == (4, 6, 3) and joined[:, :3].max() == 0 and joined[:, 3:].min() == 1
    with pytest.raises(ValueError, match="ipd_m"):
        eye_positions([1, 0, 1], SCREEN, 0.5)
