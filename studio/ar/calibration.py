"""Projector calibration from decoded structured light (RoomAlive's approach): each decoded
projector pixel paired with the 3-D point (camera frame, from a depth camera) the camera saw it on;
`cv2.calibrateCamera` on those pairs gives the projector's intrinsics and its pose in the camera
frame (the camera–projector extrinsics). A flat scene cannot separate focal length from distance,
so it is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_POINTS = 200
MIN_FLATNESS = 0.03  # out-of-plane spread / in-plane spread of the points
MAX_POINTS = 1500  # calibrateCamera's cost grows fast with the points; more add little here
OUTLIER_PX = 1.0  # after a first fit, pairs further than this from the model are dropped


class CalibrationError(ValueError):
    """A calibration that cannot be fitted; the message names the count or the rule."""


@dataclass
class ProjectorCalibration:
    K: np.ndarray
    dist: np.ndarray
    projector_from_camera: np.ndarray  # 4×4
    rms_px: float
    projector_size: tuple[int, int]
    points: int
    world_from_projector: np.ndarray | None = None

    def to_json(self) -> dict:
        listed = lambda a: None if a is None else np.asarray(a, float).tolist()  # noqa: E731
        return {"K": listed(self.K), "dist": listed(self.dist.ravel()),
                "projector_from_camera": listed(self.projector_from_camera), "rms_px": float(self.rms_px),
                "projector_size": list(self.projector_size), "points": int(self.points),
                "world_from_projector": listed(self.world_from_projector)}


def depth_to_points(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W) depth along the optical axis [m] → (H, W, 3) points in the camera frame (OpenCV)."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K).T
    return rays * depth[..., None]


def correspondences(x: np.ndarray, y: np.ndarray, valid: np.ndarray, points: np.ndarray,
                    projector_size: tuple[int, int], min_samples: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Per projector pixel seen by ≥ `min_samples` camera pixels: the mean 3-D point (N, 3) of those
    pixels and the projector pixel's centre (N, 2)."""
    width, height = projector_size
    ok = valid & np.all(np.isfinite(points), axis=-1)
    ids = (y[ok].astype(np.int64) * width + x[ok])
    counts = np.bincount(ids, minlength=width * height)
    sums = np.stack([np.bincount(ids, points[ok][:, k], minlength=width * height) for k in range(3)], axis=1)
    keep = np.flatnonzero(counts >= min_samples)
    obj = sums[keep] / counts[keep, None]
    img = np.c_[keep % width, keep // width].astype(float)
    return obj, img


def _dlt_intrinsics(obj: np.ndarray, img: np.ndarray) -> np.ndarray:
    """An initial K from the direct linear transform (normalized points)."""
    import cv2

    def normalizer(p):
        c, s = p.mean(axis=0), np.sqrt(2 if p.shape[1] == 2 else 3) / np.mean(np.linalg.norm(p - p.mean(axis=0), axis=1))
        T = np.eye(p.shape[1] + 1)
        T[:-1, :-1] *= s
        T[:-1, -1] = -s * c
        return T

    T3, T2 = normalizer(obj), normalizer(img)
    X = np.c_[obj, np.ones(len(obj))] @ T3.T
    u = np.c_[img, np.ones(len(img))] @ T2.T
    rows = np.zeros((2 * len(X), 12))
    rows[0::2, 0:4], rows[0::2, 8:12] = X, -u[:, 0:1] * X
    rows[1::2, 4:8], rows[1::2, 8:12] = X, -u[:, 1:2] * X
    P = np.linalg.inv(T2) @ np.linalg.svd(rows, full_matrices=False)[2][-1].reshape(3, 4) @ T3
    K = cv2.decomposeProjectionMatrix(P)[0]
    K = K / K[2, 2]
    K = K @ np.diag(np.sign(np.diag(K)))
    K[0, 1] = 0.0  # calibrateCamera fits no skew
    return K


def check_not_flat(obj: np.ndarray) -> None:
    centred = obj - obj.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False) / np.sqrt(len(obj))
    if s[2] < MIN_FLATNESS * s[0]:
        raise CalibrationError(
            f"calibration: the surface is flat (out-of-plane spread {s[2] * 1000:.1f} mm against "
            f"{s[0] * 1000:.0f} mm across; needs ≥ {MIN_FLATNESS:.0%}); projector intrinsics cannot be fitted "
            "from a flat scene: add objects of different depths (a box, the curved screen) and capture again")


def _fit(obj, img, projector_size, K, dist):
    import cv2

    flags = cv2.CALIB_USE_INTRINSIC_GUESS | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K3
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 60, 1e-10)
    return cv2.calibrateCamera([obj.astype(np.float32)], [img.astype(np.float32)],
                               tuple(int(v) for v in projector_size), K, dist, flags=flags, criteria=criteria)


def calibrate_projector(obj: np.ndarray, img: np.ndarray, projector_size: tuple[int, int],
                        world_from_camera: np.ndarray | None = None, seed: int = 0) -> ProjectorCalibration:
    """Projector intrinsics, distortion (k1, k2) and pose from 3-D points `obj` (N, 3, camera frame)
    and the projector pixels `img` (N, 2) that lit them."""
    import cv2

    obj, img = np.asarray(obj, float).reshape(-1, 3), np.asarray(img, float).reshape(-1, 2)
    if len(obj) < MIN_POINTS:
        raise CalibrationError(f"calibration: {len(obj)} decoded points, needs at least {MIN_POINTS} "
                               "(is the projector lighting what the camera sees?)")
    check_not_flat(obj)
    rng = np.random.default_rng(seed)
    K, dist = _dlt_intrinsics(obj, img), None
    for _ in range(2):  # fit, drop the pairs the fit disowns (depth edges, mixed pixels), fit again
        pick = rng.choice(len(obj), min(MAX_POINTS, len(obj)), replace=False)
        rms, K, dist, rvecs, tvecs = _fit(obj[pick], img[pick], projector_size, K, dist)
        error = np.linalg.norm(cv2.projectPoints(obj, rvecs[0], tvecs[0], K, dist)[0].reshape(-1, 2) - img, axis=1)
        inliers = error < max(OUTLIER_PX, 3 * np.median(error))
        if inliers.sum() < MIN_POINTS:
            raise CalibrationError(f"calibration: {int(inliers.sum())} points agree with the fit, needs at least {MIN_POINTS}")
        obj, img = obj[inliers], img[inliers]
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvecs[0])[0]
    T[:3, 3] = tvecs[0].ravel()
    world = None if world_from_camera is None else np.asarray(world_from_camera, float) @ np.linalg.inv(T)
    return ProjectorCalibration(K, dist.ravel(), T, float(rms), tuple(projector_size), len(obj), world)
