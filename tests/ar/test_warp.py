"""The curved-screen warp, closed loop against trimesh ray casting: eye → surface → projector."""

import cv2
import numpy as np
import pytest

from studio.ar.output import view_corners
from studio.ar.projection import off_axis
from studio.ar.setup import ArSetup, Projector, Screen, pose_matrix
from studio.ar.synthetic import look_at
from studio.ar.warp import CurvedScreenWarp

VIEW = (640, 400)
PROJ = (640, 400)


@pytest.fixture(scope="module")
def rig():
    """The ch. 7 screen (85 cm tall, 75 cm deep, 56 cm wide) on a table, a projector above it that
    covers all of it, and the warp built once."""
    screen = Screen(0.56, 0.85, 0.75, pose_matrix({"pos": [0.6, 0.0, 0.95], "quat": [0, 0, 0, 1]}))
    w, h = PROJ
    K = np.array([[1.1 * w, 0, w / 2 - 0.5 + 12], [0, 1.1 * w, h / 2 - 0.5 - 7], [0, 0, 1]])
    projector = Projector(w, h, K, look_at([0.2, 0.02, 2.6], [0.6, 0.0, 0.9], up=(-1, 0, 0)))
    setup = ArSetup(screen, projector)
    mesh = screen.mesh()
    return setup, mesh, CurvedScreenWarp(mesh, projector, VIEW)


def eye_rays(setup, mesh, eye, step=1):
    """Every `step`-th pixel of the eye's view: trimesh's hit on the screen mesh and that point's
    projector pixel."""
    corners = view_corners(setup)
    view = off_axis(corners, eye, 0.05, 10)
    u, v = np.meshgrid(np.arange(0, VIEW[0], step) + 0.5, np.arange(0, VIEW[1], step) + 0.5)
    px = np.c_[u.ravel(), v.ravel()]
    right, up = corners[1] - corners[0], corners[2] - corners[0]
    targets = corners[0] + right * (px[:, :1] / VIEW[0]) + up * (1 - px[:, 1:] / VIEW[1])
    d = targets - eye
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits, ray, _ = mesh.ray.intersects_location(np.repeat(eye[None], len(d), 0), d, multiple_hits=False)
    return view, px[ray], setup.projector.pixels(hits)


def inside(pp, warp, border=2):
    y0, y1, x0, x1 = warp.box
    ok = (pp[:, 0] >= x0 + border) & (pp[:, 0] < x1 - 1 - border) & (pp[:, 1] >= y0 + border) & (pp[:, 1] < y1 - 1 - border)
    iu, iv = np.clip(pp[:, 0].astype(int), 0, PROJ[0] - 2), np.clip(pp[:, 1].astype(int), 0, PROJ[1] - 2)
    hit = warp.hit[iv, iu] & warp.hit[iv + 1, iu + 1] & warp.hit[iv, iu + 1] & warp.hit[iv + 1, iu]
    return ok & hit  # the four projector pixels bilinear sampling reads all light the screen


EYES = [np.array(e) for e in ([-0.1, 0.0, 1.65], [0.0, -0.3, 1.5], [-0.3, 0.25, 1.8])]


@pytest.mark.parametrize("eye", EYES)
def test_each_projector_pixel_shows_the_eye_pixel_whose_ray_lands_there(rig, eye):
    setup, mesh, warp = rig
    view, eye_px, proj_px = eye_rays(setup, mesh, eye, step=7)
    keep = inside(proj_px, warp)
    assert keep.mean() > 0.5
    fmap = warp.float_map(view)
    y0, _, x0, _ = warp.box
    sample = lambda ch: cv2.remap(np.ascontiguousarray(fmap[..., ch]), (proj_px[keep, 0] - x0).astype(np.float32)[:, None],  # noqa: E731
                                  (proj_px[keep, 1] - y0).astype(np.float32)[:, None], cv2.INTER_LINEAR).ravel()
    back = np.c_[sample(0), sample(1)] + 0.5  # the map is in cv2's pixel-centre convention
    assert np.max(np.linalg.norm(back - eye_px[keep], axis=1)) <= 0.5


def test_the_eye_sees_its_image_again_through_projector_and_screen(rig):
    setup, mesh, warp = rig
    eye = EYES[1]
    u, v = np.meshgrid(np.arange(VIEW[0]), np.arange(VIEW[1]))
    image = (127.5 + 60 * np.sin(u / 23.0) * np.cos(v / 17.0) + 50 * np.sin((u + 2 * v) / 41.0))
    image = np.clip(image, 0, 255).astype(np.uint8)[..., None].repeat(3, axis=2)
    view, eye_px, proj_px = eye_rays(setup, mesh, eye, step=6)
    projected = warp.warp(image, view)
    keep = inside(proj_px, warp)
    seen = cv2.remap(projected[..., 0].astype(np.float32), proj_px[keep, 0].astype(np.float32)[:, None],
                     proj_px[keep, 1].astype(np.float32)[:, None], cv2.INTER_LINEAR).ravel()
    original = image[(eye_px[keep, 1] - 0.5).astype(int), (eye_px[keep, 0] - 0.5).astype(int), 0].astype(float)
    mse = np.mean((seen - original) ** 2)
    psnr = 10 * np.log10(255 ** 2 / mse)
    assert psnr >= 30


def test_the_maps_are_cv_16sc2_built_once_per_eye_pose(rig):
    setup, mesh, warp = rig
    view = off_axis(view_corners(setup), EYES[0], 0.05, 10)
    m1 = warp.maps(view, slot=5)
    assert m1[0].dtype == np.int16 and m1[0].shape[2] == 2 and m1[1].dtype == np.uint16
    assert warp.maps(view, slot=5) is m1  # the same eye: no rebuild
    before = m1[0].copy()
    m2 = warp.maps(off_axis(view_corners(setup), EYES[2], 0.05, 10), slot=5)
    assert not np.array_equal(m2[0], before)  # another eye: rebuilt in the slot's buffers


def test_a_projector_that_misses_the_screen_is_refused():
    screen = Screen(0.5, 0.5, 0.0, np.eye(4))
    w, h = 64, 40
    K = np.array([[60.0, 0, 31.5], [0, 60.0, 19.5], [0, 0, 1]])
    away = Projector(w, h, K, look_at([3.0, 0, 0], [6.0, 0, 0]))
    with pytest.raises(ValueError, match="does not see the screen"):
        CurvedScreenWarp(screen.mesh(), away, (64, 40))


def test_the_fused_fixed_point_maps_equal_cv2_convert_maps_of_the_float_map(rig):
    setup, _, warp = rig
    view = off_axis(view_corners(setup), EYES[2], 0.05, 10)
    xy, frac = warp.maps(view)
    ref_xy, ref_frac = cv2.convertMaps(warp.float_map(view), None, cv2.CV_16SC2)

    def fixed(a, f):  # position in 1/32 px
        return np.stack([a[..., 0].astype(int) * 32 + (f & 31), a[..., 1].astype(int) * 32 + (f >> 5)], -1)

    inside = np.all(np.abs(ref_xy) < 30000, axis=-1)
    assert inside.mean() > 0.3
    assert np.max(np.abs(fixed(xy, frac) - fixed(ref_xy, ref_frac))[inside]) <= 1  # float32 vs float64 rounding


def test_on_a_flat_screen_the_warp_is_a_homography():
    screen = Screen(0.8, 0.5, 0.0, pose_matrix({"pos": [0.0, 0.0, 1.0], "quat": [1, 0, 0, 0]}))
    w, h = 320, 200
    K = np.array([[300.0, 0, 170], [0, 300.0, 95], [0, 0, 1]])
    projector = Projector(w, h, K, look_at([1.5, 0.3, 2.0], [0.0, 0.0, 1.0]))
    setup = ArSetup(screen, projector)
    warp = CurvedScreenWarp(screen.mesh(), projector, (320, 200))
    view = off_axis(view_corners(setup), np.array([1.2, -0.2, 1.1]), 0.05, 10)
    fmap = warp.float_map(view)
    y0, y1, x0, x1 = warp.box
    v, u = np.mgrid[y0:y1, x0:x1]
    hit = warp.hit[y0:y1, x0:x1]
    hit[1:-1, 1:-1] &= hit[:-2, 1:-1] & hit[2:, 1:-1] & hit[1:-1, :-2] & hit[1:-1, 2:]  # away from the edge
    src = np.c_[u[hit], v[hit]].astype(np.float64)
    dst = fmap[hit].astype(np.float64)
    H, _ = cv2.findHomography(src, dst, 0)
    fitted = cv2.perspectiveTransform(src[:, None], H)[:, 0]
    assert len(src) > 1000 and np.max(np.linalg.norm(fitted - dst, axis=1)) <= 0.01
