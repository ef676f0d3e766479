"""Projected AR (thesis ch. 7): head-tracked off-axis views, stereo, the curved-screen warp,
projector–camera calibration, head and arm marker tracking, and the projector output.

Public API
----------
- `off_axis(corners, eye, near, far)` → `OffAxis` (`.projection`, `.view` 4×4 OpenGL clip convention,
  `.frustum` left/right/bottom/top/near/far); `apply_to_mujoco(scene_camera, view)` writes it into
  MuJoCo's camera frustum fields; `ViewRenderer(model, w, h).render(data, view)` renders through it.
- Stereo: `stereo_views(head, corners, ipd_m, near, far)`, `side_by_side`, `sequential_eye`.
- `CurvedScreenWarp(mesh, projector, view_size).warp(view_image, view)`: projector rays cast once,
  each frame one CV_16SC2 `cv2.remap` (maps rebuilt only when the eye moves).
- Structured light: `gray_code_patterns(width, height)`, `decode_gray_code(captures, projector_size)`
  → `(x, y, valid)`; `correspondences`, `calibrate_projector` (refuses flat scenes and too few points).
- Tracking: `MarkerTracker` (ArUco + IPPE_SQUARE), `HeadTracker`, `HeadEstimator` (one-euro filter +
  constant-velocity prediction, lost marker held and flagged), `ArmMarkers`; `studio.ar.markers`:
  the Appendix D UDP stream (`MarkerSender`, `MarkerReceiver`, `replay`).
- `ArSetup.from_task(task, task_path)`: the task's `ar` section as arrays (+ its calibration file).
- `Projection(model, setup, stereo)`: one `ArFrame` → the projector image; never raises.

Plugging in a session (the frame-source interface)
--------------------------------------------------
A frame source is any callable `source(t: float) -> ArFrame`, called once per projector frame with
the frame's time in seconds since the start:

    ArFrame(t, head,                  # (3,) eyes' midpoint, world frame [m]
            qpos=None,                # MuJoCo qpos for the task's compiled model (None: leave as is)
            lost_for_s=0.0,           # how long the head tracker has lost the marker (0: tracking)
            progress={goal_id: (goal_type, fraction_0_to_1)})

`fixed_source`, `replay_source` (a head CSV) and `tracker_source` (camera + ArUco) are the built-in
ones. A live session supplies its own: read the latest robot/scene state and goal progress from the
session's shared state, take the head from a `HeadTracker` (or a recording's head signal), and return
an `ArFrame`; a recording does the same from its logged signals at time t. The projector never
waits on the session: a source returns what it has.
"""

from studio.ar.calibration import CalibrationError, ProjectorCalibration, calibrate_projector, correspondences
from studio.ar.graycode import decode_gray_code, gray_code_patterns
from studio.ar.output import ArFrame, FrameSource, Projection
from studio.ar.projection import Frustum, OffAxis, ProjectionError, apply_to_mujoco, off_axis
from studio.ar.render import ViewRenderer
from studio.ar.setup import ArSetup, ArSetupError
from studio.ar.stereo import side_by_side, stereo_views
from studio.ar.tracking import ArmMarkers, HeadEstimator, HeadTracker, MarkerTracker, OneEuroFilter
from studio.ar.warp import CurvedScreenWarp

__all__ = [
    "ArFrame", "ArSetup", "ArSetupError", "ArmMarkers", "CalibrationError", "CurvedScreenWarp", "FrameSource",
    "Frustum", "HeadEstimator", "HeadTracker", "MarkerTracker", "OffAxis", "OneEuroFilter", "Projection",
    "ProjectorCalibration", "ProjectionError", "ViewRenderer",
    "apply_to_mujoco", "calibrate_projector", "correspondences", "decode_gray_code", "gray_code_patterns",
    "off_axis", "side_by_side", "stereo_views",
]
