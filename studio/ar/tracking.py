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

    def __init__(self, min_cutoff_hz: float = 1.0, beta: float = 200.0, max_lead_s: float = 0.1,
                 velocity_cutoff_hz: float = 5.0):
        # beta is per (m/s): at a 0.3 m/s head the cut-off rises to ~60 Hz, so the filter adds no lag in
        # motion; at rest it is 1 Hz (tracker noise of 0.3 mm comes out at ~0.2 mm)
        self.filter = OneEuroFilter(min_cutoff_hz, beta)
        self.max_lead_s = max_lead_s
        self.last: np.ndarray | None = None
        self.velocity = np.zeros(3)
        self.t_seen: float | None = None
        self.t_last: float | None = None
        self._v = OneEuroFilter(min_cutoff_hz=velocity_cutoff_hz, beta=0.0)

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
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE  # refined by `refine_corners`
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    return cv2.aruco.ArucoDetector(dictionary, params)


def marker_image(marker_id: int, side_px: int, border_px: int = 0) -> np.ndarray:
    """The printable marker (uint8, white quiet zone of `border_px`)."""
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY))
    image = cv2.aruco.generateImageMarker(dictionary, marker_id, side_px)
    return cv2.copyMakeBorder(image, border_px, border_px, border_px, border_px, cv2.BORDER_CONSTANT, value=255)


EDGE_SAMPLES = 24
EDGE_REACH_PX = 3.0


def refine_corners(gray: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Sub-pixel corners (4, 2) from the marker's four outer edges: along each edge, the edge's place
    on profiles across it (the area under the normalized profile); a line fitted through those; the
    corners where adjacent lines meet. Unbiased for a symmetric blur, unlike a corner detector on a
    50-px marker (cv2's SUBPIX refinement left ~4 mm of depth bias at 1.2 m here)."""
    from scipy.ndimage import map_coordinates

    c = np.asarray(corners, float).reshape(4, 2)
    centre = c.mean(axis=0)
    s = np.linspace(0.15, 0.85, EDGE_SAMPLES)
    offsets = np.linspace(-EDGE_REACH_PX, EDGE_REACH_PX, 25)
    lines = []
    for i in range(4):
        a, b = c[i], c[(i + 1) % 4]
        direction = (b - a) / np.linalg.norm(b - a)
        normal = np.array([-direction[1], direction[0]])
        if normal @ (centre - a) > 0:
            normal = -normal  # pointing out of the (dark) marker
        base = a + s[:, None] * (b - a)
        pts = base[:, None, :] + offsets[None, :, None] * normal
        profile = map_coordinates(gray.astype(np.float32), [pts[..., 1].ravel(), pts[..., 0].ravel()], order=1,
                                  mode="nearest").reshape(pts.shape[:2])
        dark, bright = profile[:, :3].mean(axis=1), profile[:, -3:].mean(axis=1)
        ok = bright - dark > 20
        if ok.sum() < 4:
            return c
        g = np.clip((profile[ok] - dark[ok, None]) / (bright - dark)[ok, None], 0, 1)
        # a step at e has ∫ g = reach - e: exact for pixel-area sampling and any symmetric blur
        integral = np.sum(0.5 * (g[:, 1:] + g[:, :-1]), axis=1) * (offsets[1] - offsets[0])
        t = offsets[-1] - integral
        edge = base[ok] + t[:, None] * normal
        mean = edge.mean(axis=0)
        direction = np.linalg.svd(edge - mean)[2][0]
        lines.append((mean, direction))
    refined = []
    for i in range(4):  # corner i lies on the edges i-1 and i
        (p, d), (q, e) = lines[i - 1], lines[i]
        t = np.linalg.solve(np.c_[d, -e], q - p)
        refined.append(p + t[0] * d)
    refined = np.array(refined)
    return refined if np.all(np.linalg.norm(refined - c, axis=1) < 2 * EDGE_REACH_PX) else c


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
        self.corners: dict[int, np.ndarray] = {}
        h = self.size / 2
        self._object = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float32)

    def detect(self, image: np.ndarray, roi: tuple[int, int, int, int] | None = None) -> dict[int, np.ndarray]:
        """{marker id: (3,) world position of its centre} for every marker seen, searching only
        `roi` (x0, y0, x1, y1) when given. Their corners (full-image pixels) are kept in `corners`.
        An unreadable image (not 2-D/3-channel uint8) is a ValueError."""
        import cv2

        img = np.asarray(image)
        if img.dtype != np.uint8 or img.ndim not in (2, 3):
            raise ValueError(f"image: must be a uint8 grey or colour image, got {img.dtype} shape {img.shape}")
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        x0, y0, x1, y1 = roi if roi is not None else (0, 0, img.shape[1], img.shape[0])
        crop = np.ascontiguousarray(img[y0:y1, x0:x1])
        corners, ids, _ = self._detector.detectMarkers(crop)
        found, self.corners = {}, {}
        if ids is None:
            return found
        for c, marker_id in zip(corners, ids.ravel()):
            refined = refine_corners(crop, c) + [x0, y0]
            ok, rvec, tvec = cv2.solvePnP(self._object, refined.astype(np.float32), self.K, self.dist,
                                          flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if ok:
                T = self.world_from_camera
                found[int(marker_id)] = T[:3, :3] @ tvec.ravel() + T[:3, 3]
                self.corners[int(marker_id)] = refined
        return found


class HeadTracker:
    """The glasses' marker → the head's predicted position. `update(t, image)` per camera frame,
    `head(t_display)` per rendered frame. `eye_offset` (world) goes from the marker to the eyes' midpoint."""

    def __init__(self, markers: MarkerTracker, marker_id: int = HEAD_MARKER_ID,
                 eye_offset: np.ndarray | None = None, estimator: HeadEstimator | None = None):
        self.markers, self.marker_id = markers, marker_id
        self.eye_offset = np.zeros(3) if eye_offset is None else np.asarray(eye_offset, float)
        self.estimator = estimator or HeadEstimator()
        self._window: tuple[int, int, int, int] | None = None

    def update(self, t: float, image: np.ndarray) -> bool:
        """True when the marker was seen. Searches around where it was last seen first (a window of
        three marker sizes), the whole image when it is not there."""
        found = None
        if self._window is not None:
            found = self.markers.detect(image, self._window).get(self.marker_id)
        if found is None:
            found = self.markers.detect(image).get(self.marker_id)
        self._window = None
        if found is not None:
            c = self.markers.corners[self.marker_id]
            lo, hi = c.min(axis=0), c.max(axis=0)
            pad = hi - lo
            h, w = np.asarray(image).shape[:2]
            x0, y0 = np.maximum(lo - pad, 0).astype(int)
            x1, y1 = np.minimum(hi + pad, [w, h]).astype(int)
            self._window = (x0, y0, x1, y1)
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
    img = np.full((h, w), 110.0, np.float32)
    # only the marker's bounding box is rendered at `supersample`×, in whole camera pixels
    x0, y0 = (np.floor(uv.min(axis=0) / supersample).astype(int) - 1).clip(0, [w - 1, h - 1])
    x1, y1 = (np.ceil(uv.max(axis=0) / supersample).astype(int) + 2).clip(1, [w, h])
    if x1 > x0 and y1 > y0:
        uv_roi = uv - np.array([x0, y0], np.float32) * supersample
        src = np.array([[-0.5, -0.5], [side - 0.5, -0.5], [side - 0.5, side - 0.5], [-0.5, side - 0.5]], np.float32)
        H = cv2.getPerspectiveTransform(src, uv_roi.astype(np.float32))
        big = cv2.warpPerspective(marker, H, ((x1 - x0) * supersample, (y1 - y0) * supersample),
                                  flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=110)
        img[y0:y1, x0:x1] = cv2.resize(big, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA)
    if noise:
        img = img + (rng or np.random.default_rng(0)).normal(0, noise, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


class ArmMarkers:
    """Hand, elbow and shoulder from one camera image, as the Appendix D stream carries them: a marker
    not seen keeps its last position with visible = False (zeros before it was ever seen)."""

    def __init__(self, tracker: MarkerTracker, ids: dict[str, int] | None = None):
        self.tracker = tracker
        self.ids = dict(ids or ARM_MARKER_IDS)
        self.positions = np.zeros((len(self.ids), 3))

    def sample(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        found = self.tracker.detect(image)
        visible = np.array([self.ids[n] in found for n in self.ids])
        for i, name in enumerate(self.ids):
            if visible[i]:
                self.positions[i] = found[self.ids[name]]
        return self.positions.copy(), visible
