"""Head and arm tracking: ArUco markers (`cv2.aruco.ArucoDetector`, pose by `solvePnP` IPPE_SQUARE),
the one-euro filter (Casiez, Roussel & Vogel, CHI 2012) and constant-velocity prediction that covers
the tracker's latency. A lost marker holds its last pose and says so (`lost`, `lost_for_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

HEAD_MARKER_ID = 0
ARM_MARKER_IDS = {"hand": 1, "elbow": 2, "shoulder": 3}
DICTIONARY = "DICT_4X4_50"


class OneEuroFilter:
    """Casiez 2012: a low-pass whose cut-off rises with speed (little jitter at rest, little lag in
    motion). Works on arrays; `__call__(t, x)` with t in seconds."""

    def __init__(self, min_cutoff_hz: float = 1.0, beta: float = 0.5, d_cutoff_hz: float = 1.0):
        self.min_cutoff, self.beta, self.d_cutoff = min_cutoff_hz, beta, d_cutoff_hz
        self.t = self.x = self.dx = None

    @staticmethod
    def _alpha(dt: float, cutoff: float) -> float:
        tau = 1.0 / (2 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, t: float, x) -> np.ndarray:
        x = np.asarray(x, float)
        if self.t is None or t <= self.t:
            self.t, self.x, self.dx = t, x.copy(), np.zeros_like(x)
            return self.x.copy()
        dt = t - self.t
        dx = (x - self.x) / dt
        a_d = self._alpha(dt, self.d_cutoff)
        self.dx = a_d * dx + (1 - a_d) * self.dx
        cutoff = self.min_cutoff + self.beta * np.linalg.norm(self.dx)
        a = self._alpha(dt, cutoff)
        self.x = a * x + (1 - a) * self.x
        self.t = t
        return self.x.copy()


@dataclass
class TrackedPoint:
    position: np.ndarray  # (3,) world [m]
    t: float  # time of the measurement it comes from [s]
    lost: bool = False
    lost_for_s: float = 0.0


class HeadEstimator:
    """Filters tracker measurements and predicts the head to a display time.

    `measure(t, position | None)`: a measurement taken at `t` (None: the marker was not seen).
    `predict(t_display)`: the filtered head moved on by its filtered velocity to `t_display`
    (capped at `max_lead_s`); when lost, the last pose held, flagged."""

    def __init__(self, min_cutoff_hz: float = 1.0, beta: float = 2.0, max_lead_s: float = 0.1):
        self.filter = OneEuroFilter(min_cutoff_hz, beta)
        self.max_lead_s = max_lead_s
        self.last: np.ndarray | None = None
        self.velocity = np.zeros(3)
        self.t_seen: float | None = None
        self.t_last: float | None = None
        self._v = OneEuroFilter(min_cutoff_hz=2.0, beta=0.0)

    def measure(self, t: float, position) -> None:
        self.t_last = t
        if position is None or not np.all(np.isfinite(position)):
            return
        prev, prev_t = self.last, self.t_seen
        self.last = self.filter(t, position)
        if prev is not None and prev_t is not None and t > prev_t:
            self.velocity = self._v(t, (self.last - prev) / (t - prev_t))
        self.t_seen = t

    def predict(self, t_display: float) -> TrackedPoint | None:
        if self.last is None:
            return None
        lost = self.t_last is not None and self.t_seen is not None and self.t_last > self.t_seen
        if lost:
            return TrackedPoint(self.last.copy(), self.t_seen, True, t_display - self.t_seen)
        lead = float(np.clip(t_display - self.t_seen, 0.0, self.max_lead_s))
        return TrackedPoint(self.last + self.velocity * lead, self.t_seen)


def _detector():
    import cv2

    params = cv2.aruco.DetectorParameters()
    # AprilTag's edge refinement: the least depth bias on small (50–60 px) markers of the refiners
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    return cv2.aruco.ArucoDetector(dictionary, params)


def marker_image(marker_id: int, side_px: int, border_px: int = 0) -> np.ndarray:
    """The printable marker (uint8, white quiet zone of `border_px`)."""
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    image = cv2.aruco.generateImageMarker(dictionary, marker_id, side_px)
    return cv2.copyMakeBorder(image, border_px, border_px, border_px, border_px, cv2.BORDER_CONSTANT, value=255)


class MarkerTracker:
    """Marker positions (centre, camera frame or world via `world_from_camera`) from camera images."""

    def __init__(self, K: np.ndarray, dist: np.ndarray | None, marker_size_m: float,
                 world_from_camera: np.ndarray | None = None):
        if not (np.isfinite(marker_size_m) and marker_size_m > 0):
            raise ValueError(f"marker_size_m: must be > 0, got {marker_size_m}")
        self.K = np.asarray(K, float)
        self.dist = np.zeros(5) if dist is None else np.asarray(dist, float)
        self.size = float(marker_size_m)
        self.world_from_camera = np.eye(4) if world_from_camera is None else np.asarray(world_from_camera, float)
        self._detector = _detector()
        h = self.size / 2
        self._object = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float32)

    def detect(self, image: np.ndarray) -> dict[int, np.ndarray]:
        """{marker id: (3,) world position of its centre} for every marker seen. An unreadable image
        (not 2-D/3-channel uint8) is a ValueError."""
        import cv2

        img = np.asarray(image)
        if img.dtype != np.uint8 or img.ndim not in (2, 3):
            raise ValueError(f"image: must be a uint8 grey or colour image, got {img.dtype} shape {img.shape}")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        corners, ids, _ = self._detector.detectMarkers(img)
        found = {}
        if ids is None:
            return found
        for c, marker_id in zip(corners, ids.ravel()):
            ok, rvec, tvec = cv2.solvePnP(self._object, c.reshape(4, 2), self.K, self.dist,
                                          flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if ok:
                T = self.world_from_camera
                found[int(marker_id)] = T[:3, :3] @ tvec.ravel() + T[:3, 3]
        return found


class HeadTracker:
    """The glasses' marker → the head's predicted position. `update(t, image)` per camera frame,
    `head(t_display)` per rendered frame. `eye_offset` (world) goes from the marker to the eyes' midpoint."""

    def __init__(self, markers: MarkerTracker, marker_id: int = HEAD_MARKER_ID,
                 eye_offset: np.ndarray | None = None, estimator: HeadEstimator | None = None):
        self.markers, self.marker_id = markers, marker_id
        self.eye_offset = np.zeros(3) if eye_offset is None else np.asarray(eye_offset, float)
        self.estimator = estimator or HeadEstimator()

    def update(self, t: float, image: np.ndarray) -> bool:
        """True when the marker was seen."""
        found = self.markers.detect(image).get(self.marker_id)
        self.estimator.measure(t, None if found is None else found + self.eye_offset)
        return found is not None

    def head(self, t_display: float) -> TrackedPoint | None:
        return self.estimator.predict(t_display)


def render_marker_view(K: np.ndarray, size: tuple[int, int], marker_id: int, marker_size_m: float,
                       camera_from_marker: np.ndarray, supersample: int = 4, noise: float = 0.0,
                       rng: np.random.Generator | None = None) -> np.ndarray:
    """A synthetic camera image of a flat marker at a known pose (homography of the marker image,
    rendered at `supersample`× and area-averaged), grey background, Gaussian `noise`."""
    import cv2

    w, h = size
    side = 8 * 40  # marker image: 4x4 bits + border = 6 cells; a white quiet zone of one cell each side
    marker = marker_image(marker_id, 6 * 40, border_px=40).astype(np.float32)
    half = marker_size_m / 2 * side / (6 * 40)  # the quiet zone extends the square
    quad = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]])
    cam = quad @ camera_from_marker[:3, :3].T + camera_from_marker[:3, 3]
    Ks = K.copy()
    Ks[:2, :2] *= supersample
    Ks[:2, 2] = (Ks[:2, 2] + 0.5) * supersample - 0.5
    uv = cam @ Ks.T
    uv = (uv[:, :2] / uv[:, 2:3]).astype(np.float32)
    src = np.array([[-0.5, -0.5], [side - 0.5, -0.5], [side - 0.5, side - 0.5], [-0.5, side - 0.5]], np.float32)
    H = cv2.getPerspectiveTransform(src, uv)
    big = cv2.warpPerspective(marker, H, (w * supersample, h * supersample), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=110)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    if noise:
        img = img + (rng or np.random.default_rng(0)).normal(0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
