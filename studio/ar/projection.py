"""Kooima's generalized perspective projection (off-axis frustum for a tracked eye) and its
application to MuJoCo's renderer through the scene camera's frustum fields.

Screen frame: `right` (lower-left → lower-right), `up` (lower-left → upper-left), `normal` = right × up,
pointing at the viewer. Pixels: (u, v) with u to the right and v down, continuous, the centre of
pixel (i, j) at (i + 0.5, j + 0.5); the screen's lower-left corner is image (0, height).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ORTHOGONALITY_TOLERANCE = 1e-6  # |cos| between the screen's edges
MIN_EYE_DISTANCE_M = 1e-4


class ProjectionError(ValueError):
    """A screen or an eye that no projection can be built from; the message names the rule."""


@dataclass(frozen=True)
class Frustum:
    left: float
    right: float
    bottom: float
    top: float
    near: float
    far: float


@dataclass(frozen=True)
class OffAxis:
    """One eye's view of one screen. `projection` and `view` are 4×4 (OpenGL clip convention)."""

    projection: np.ndarray
    view: np.ndarray
    frustum: Frustum
    eye: np.ndarray
    basis: np.ndarray  # rows: right, up, normal (world)
    distance: float  # eye to the screen plane [m]

    def ndc(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) → normalized device coordinates (N, 3)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        clip = np.c_[pts, np.ones(len(pts))] @ (self.projection @ self.view).T
        return clip[:, :3] / clip[:, 3:4]

    def pixels(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """World points (N, 3) → image pixels (N, 2) of a `width` × `height` render."""
        ndc = self.ndc(points)
        return np.c_[(ndc[:, 0] + 1) * 0.5 * width, (1 - ndc[:, 1]) * 0.5 * height]

    def pixel_from_world(self, width: int, height: int, center_origin: bool = True) -> np.ndarray:
        """The 3×4 matrix taking homogeneous world points to homogeneous pixels (u·w, v·w, w).
        `center_origin` puts pixel (i, j)'s centre at (i, j), as cv2.remap reads a map."""
        shift = 0.5 if center_origin else 0.0
        to_pixels = np.array([[0.5 * width, 0, 0, 0.5 * width - shift],
                              [0, -0.5 * height, 0, 0.5 * height - shift],
                              [0, 0, 0, 1.0]])
        return to_pixels @ self.projection @ self.view


def screen_basis(corners: np.ndarray) -> np.ndarray:
    """Rows right, up, normal of a rectangle given by its lower-left, lower-right, upper-left corners."""
    c = np.asarray(corners, dtype=float)
    if c.shape != (3, 3):
        raise ProjectionError(f"corners: must be a (3, 3) array (lower-left, lower-right, upper-left), got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ProjectionError("corners: must be finite numbers")
    across, along = c[1] - c[0], c[2] - c[0]
    w, h = np.linalg.norm(across), np.linalg.norm(along)
    if w < 1e-9 or h < 1e-9:
        raise ProjectionError(f"corners: degenerate screen (edges {w:.3g} m and {h:.3g} m; both must be > 0)")
    right, up = across / w, along / h
    if abs(right @ up) > ORTHOGONALITY_TOLERANCE:
        angle = np.degrees(np.arccos(np.clip(right @ up, -1, 1)))
        raise ProjectionError(f"corners: the screen's edges must be at right angles (they are at {angle:.4f}°)")
    normal = np.cross(right, up)
    return np.array([right, up, normal / np.linalg.norm(normal)])


def frustum_matrix(f: Frustum) -> np.ndarray:
    """glFrustum."""
    l, r, b, t, n, fa = f.left, f.right, f.bottom, f.top, f.near, f.far
    return np.array([[2 * n / (r - l), 0, (r + l) / (r - l), 0],
                     [0, 2 * n / (t - b), (t + b) / (t - b), 0],
                     [0, 0, -(fa + n) / (fa - n), -2 * fa * n / (fa - n)],
                     [0, 0, -1, 0]])


def off_axis(corners: np.ndarray, eye: np.ndarray, near: float, far: float) -> OffAxis:
    """Kooima (2008): the asymmetric frustum from `eye` (3,) through the screen rectangle `corners`
    (3, 3: lower-left, lower-right, upper-left, world frame, metres). The screen's corners map to
    NDC (±1, ±1) and every point of the screen plane to the same pixel from any eye."""
    basis = screen_basis(corners)
    e = np.asarray(eye, dtype=float)
    if e.shape != (3,) or not np.all(np.isfinite(e)):
        raise ProjectionError(f"eye: must be 3 finite numbers, got {np.asarray(eye).tolist()!r}")
    if not (np.isfinite(near) and np.isfinite(far) and 0 < near < far):
        raise ProjectionError(f"near, far: need 0 < near < far (got near={near}, far={far})")
    c = np.asarray(corners, dtype=float)
    va, vb, vc = c[0] - e, c[1] - e, c[2] - e
    right, up, normal = basis
    d = -(normal @ va)
    if d < MIN_EYE_DISTANCE_M:
        where = "on the screen plane" if abs(d) < MIN_EYE_DISTANCE_M else f"{-d * 1000:.1f} mm behind the screen plane"
        raise ProjectionError(f"eye: is {where}; the eye must be in front of the screen")
    s = near / d
    frustum = Frustum(float(right @ va * s), float(right @ vb * s), float(up @ va * s), float(up @ vc * s),
                      float(near), float(far))
    view = np.eye(4)
    view[:3, :3] = basis
    view[:3, 3] = -basis @ e
    return OffAxis(frustum_matrix(frustum), view, frustum, e, basis, float(d))


def apply_to_mujoco(camera, view: OffAxis, near: float | None = None, far: float | None = None) -> None:
    """Write `view` into a `mujoco.MjvGLCamera` (one of `scene.camera`) after `mjv_updateScene` and
    before `mjr_render`. MuJoCo's frustum_width is the half-width at the near plane. `near`/`far`
    replace the view's clip planes (the frustum scaled to the new near plane, the same image)."""
    f = view.frustum
    if near is not None:
        s = near / f.near
        f = Frustum(f.left * s, f.right * s, f.bottom * s, f.top * s, near, far if far is not None else f.far)
    right, up, normal = view.basis
    camera.pos[:] = view.eye
    camera.forward[:] = -normal
    camera.up[:] = up
    camera.frustum_center = 0.5 * (f.left + f.right)
    camera.frustum_width = 0.5 * (f.right - f.left)
    camera.frustum_bottom = f.bottom
    camera.frustum_top = f.top
    camera.frustum_near = f.near
    camera.frustum_far = f.far
    camera.orthographic = 0


def pinhole_view(K: np.ndarray, world_from_camera: np.ndarray, width: int, height: int,
                 near: float, far: float) -> OffAxis:
    """A pinhole camera (OpenCV intrinsics K, pose as a 4×4 world-from-camera with x right, y down,
    z forward) as an off-axis view: the virtual screen is its image rectangle at depth 1 m. OpenCV puts
    pixel (0, 0)'s centre at (0, 0), so the image's edges are at -0.5 and width - 0.5."""
    K = np.asarray(K, dtype=float)
    T = np.asarray(world_from_camera, dtype=float)
    inv = np.linalg.inv(K)
    lo_u, hi_u, lo_v, hi_v = -0.5, width - 0.5, -0.5, height - 0.5
    corners_cam = np.array([inv @ [lo_u, hi_v, 1], inv @ [hi_u, hi_v, 1], inv @ [lo_u, lo_v, 1]])
    corners = corners_cam @ T[:3, :3].T + T[:3, 3]
    return off_axis(corners, T[:3, 3], near, far)
