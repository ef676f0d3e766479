"""The AR set-up of a task (its `ar` section) as arrays: the screen's rectangle and mesh, the
projector's intrinsics and pose, the viewer's IPD and default eye.

Frames. Screen: origin at the centre of its bounding box, +x towards the viewer (the flat screen's
normal), +y to the viewer's right, +z up. A curved screen (depth_m > 0) is a cove: a quarter ellipse
in the x–z plane, from its front bottom edge (x = +depth/2, z = -height/2) to its back top edge
(x = -depth/2, z = +height/2), extruded along y; it opens towards the viewer and the projector above.
Projector: OpenCV camera convention (x right, y down, z along the optical axis); without a
calibration its focal length is throw_ratio × width and its principal point the image centre.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEFAULT_IPD_M = 0.063
DEFAULT_EYE_HEIGHT_M = 1.65
PROFILE_SEGMENTS = 96
WIDTH_SEGMENTS = 8


class ArSetupError(ValueError):
    """An `ar` section (or calibration file) that cannot be used; the message names the field."""


def pose_matrix(pose: dict) -> np.ndarray:
    from tasks.frames import pose_matrix as _pose

    return _pose(pose["pos"], pose["quat"])


@dataclass
class Screen:
    width_m: float
    height_m: float
    depth_m: float
    world_from_screen: np.ndarray  # 4×4

    @property
    def curved(self) -> bool:
        return self.depth_m > 0

    def _world(self, local: np.ndarray) -> np.ndarray:
        T = self.world_from_screen
        return np.asarray(local, float) @ T[:3, :3].T + T[:3, 3]

    def corners(self) -> np.ndarray:
        """Lower-left, lower-right, upper-left (world) of the flat screen; of a curved screen, of the
        chord plane through its front bottom and back top edges."""
        w, h, d = self.width_m / 2, self.height_m / 2, self.depth_m / 2
        return self._world(np.array([[d, -w, -h], [d, w, -h], [-d, -w, h]]))

    def mesh(self, profile_segments: int = PROFILE_SEGMENTS, width_segments: int = WIDTH_SEGMENTS):
        """The screen surface as a trimesh.Trimesh (world frame), faces towards the viewer."""
        import trimesh

        w, h, d = self.width_m / 2, self.height_m / 2, self.depth_m / 2
        if self.curved:
            theta = np.linspace(0, np.pi / 2, profile_segments + 1)
            profile = np.c_[d - 2 * d * np.sin(theta), h - 2 * h * np.cos(theta)]  # (x, z)
        else:
            profile = np.array([[0.0, -h], [0.0, h]])
        ys = np.linspace(-w, w, width_segments + 1)
        verts = np.array([[x, y, z] for x, z in profile for y in ys])
        n = len(ys)
        faces = []
        for i in range(len(profile) - 1):
            for j in range(n - 1):
                a, b, c, e = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
                faces += [[a, b, e], [a, e, c]]
        return trimesh.Trimesh(self._world(verts), np.array(faces), process=False)


@dataclass
class Projector:
    width: int
    height: int
    K: np.ndarray  # 3×3 OpenCV intrinsics
    world_from_projector: np.ndarray  # 4×4, OpenCV camera frame
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    refresh_hz: float = 60.0
    stereo: bool = False

    def pixels(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) → projector pixels (N, 2), OpenCV convention (pixel centres at integers)."""
        T = np.linalg.inv(self.world_from_projector)
        cam = np.asarray(points, float) @ T[:3, :3].T + T[:3, 3]
        uvw = cam @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]


@dataclass
class ArSetup:
    screen: Screen
    projector: Projector
    ipd_m: float = DEFAULT_IPD_M
    default_eye: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, DEFAULT_EYE_HEIGHT_M]))
    world_from_tracker: np.ndarray | None = None
    calibration_file: Path | None = None

    @classmethod
    def from_task(cls, task, task_path: str | Path | None = None) -> "ArSetup":
        """From a validated task; `task_path` resolves a relative `ar.calibration_file` (which, when it
        exists, replaces the projector's nominal intrinsics and pose)."""
        data = task.to_json() if hasattr(task, "to_json") else task
        ar = data.get("ar")
        if not ar or "screen" not in ar or "projector" not in ar:
            raise ArSetupError("ar: the task has no AR set-up (ar.screen and ar.projector are needed)")
        s, p, v = ar["screen"], ar["projector"], ar.get("viewer") or {}
        screen = Screen(float(s["width_m"]), float(s["height_m"]), float(s["depth_m"]), pose_matrix(s["pose"]))
        width, height = (int(x) for x in p["resolution"])
        focal = float(p["throw_ratio"]) * width
        K = np.array([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1]])
        projector = Projector(width, height, K, pose_matrix(p["pose"]), refresh_hz=float(p.get("refresh_hz", 60.0)),
                              stereo=bool(p.get("stereo", False)))
        stance = np.asarray(data["patient"]["stance"]["pos"], float)
        eye = np.array([stance[0], stance[1], float(v.get("eye_height_m", DEFAULT_EYE_HEIGHT_M))])
        tracker = pose_matrix(v["tracker_pose"]) if "tracker_pose" in v else None
        setup = cls(screen, projector, float(v.get("ipd_m", DEFAULT_IPD_M)), eye, tracker)
        if ar.get("calibration_file"):
            base = Path(task_path).parent if task_path else Path.cwd()
            setup.calibration_file = base / ar["calibration_file"]
            if setup.calibration_file.exists():
                setup.apply_calibration(load_calibration(setup.calibration_file))
        return setup

    def apply_calibration(self, calibration: dict) -> None:
        size = tuple(calibration["projector_size"])
        if size != (self.projector.width, self.projector.height):
            raise ArSetupError(f"ar.calibration_file: calibrated for a {size[0]}x{size[1]} projector, the task's is "
                               f"{self.projector.width}x{self.projector.height}")
        self.projector.K = np.asarray(calibration["K"], float)
        self.projector.dist = np.asarray(calibration["dist"], float)
        if calibration.get("world_from_projector") is not None:
            self.projector.world_from_projector = np.asarray(calibration["world_from_projector"], float)


CALIBRATION_FORMAT = "rehab-studio/projector-calibration"


def save_calibration(path: str | Path, result) -> Path:
    """Write a `ProjectorCalibration` as JSON (no pickle)."""
    path = Path(path)
    path.write_text(json.dumps({"format": CALIBRATION_FORMAT, "version": 1, **result.to_json()}, indent=2),
                    encoding="utf-8")
    return path


def load_calibration(path: str | Path) -> dict:
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ArSetupError(f"{path}: cannot read the calibration file ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != CALIBRATION_FORMAT:
        raise ArSetupError(f"{path}: not a projector calibration (format must be {CALIBRATION_FORMAT!r})")
    for key, shape in (("K", (3, 3)), ("dist", None), ("projector_size", (2,))):
        arr = np.asarray(data.get(key), dtype=float) if data.get(key) is not None else None
        if arr is None or (shape and arr.shape != shape) or not np.all(np.isfinite(arr)):
            raise ArSetupError(f"{path}: {key}: missing or malformed")
    return data
