"""The projection loop and where its frames go.

`Projection(model, setup, stereo)` turns one `ArFrame` (what a frame source gives) into the
projector's image(s): for each eye, an off-axis render of the scene for the screen (the chord plane of
a curved screen, widened by `VIEW_MARGIN`), the goal feedback drawn in, then the curved-screen warp.
A frame whose eye is unusable (behind the screen, not finite) reuses the last good eye and is
flagged; a failing frame is counted and the last image shown again: the loop never raises.

Sinks: `FolderSink` (PNG files), `BrowserSink` (an MJPEG page on 127.0.0.1), `WindowSink`
(fullscreen GLFW, imported only when used).
"""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Callable

import numpy as np

from studio.ar.feedback import draw_feedback
from studio.ar.projection import OffAxis, ProjectionError, off_axis
from studio.ar.setup import ArSetup
from studio.ar.stereo import STEREO_MODES, eye_positions, eye_size, sequential_eye, side_by_side
from studio.ar.warp import CurvedScreenWarp

NEAR_M, FAR_M = 0.05, 20.0
REAL_THINGS = ("robot/", "floor", "patient/")  # present in the room: projected over, they would double
VIEW_MARGIN = 0.15  # of the screen's width and height, each side: covers a curved screen seen off-axis


@dataclass
class ArFrame:
    """One frame's input. `qpos` (None: the scene as it is), the head (eyes' midpoint, world),
    whether the tracker lost it and since when, and goal progress {goal id: (type, fraction)}."""

    t: float
    head: np.ndarray
    qpos: np.ndarray | None = None
    lost_for_s: float = 0.0
    progress: dict = field(default_factory=dict)


FrameSource = Callable[[float], ArFrame]


def view_corners(setup: ArSetup, margin: float = VIEW_MARGIN) -> np.ndarray:
    c = setup.screen.corners()
    if not setup.screen.curved:
        return c
    right, up = c[1] - c[0], c[2] - c[0]
    ll = c[0] - margin * (right + up)
    return np.array([ll, ll + (1 + 2 * margin) * right, ll + (1 + 2 * margin) * up])


class Projection:
    def __init__(self, model, setup: ArSetup, stereo: str = "off", data=None):
        """The robot arm, the floor and the stance marks are real and not drawn; the tool and the task's
        objects are."""
        import mujoco

        from studio.ar.render import ViewRenderer

        if stereo not in STEREO_MODES:
            raise ValueError(f"--stereo: must be one of {', '.join(STEREO_MODES)}, got {stereo!r}")
        p = setup.projector
        self.model, self.setup, self.stereo = model, setup, stereo
        self.data = data if data is not None else mujoco.MjData(model)
        self.eye_w, self.eye_h = eye_size(stereo, p.width, p.height)
        self.corners = view_corners(setup)
        m = VIEW_MARGIN / (1 + 2 * VIEW_MARGIN) if setup.screen.curved else 0.0
        self.screen_region = (int(m * self.eye_w), int(m * self.eye_h), int((1 - m) * self.eye_w), int((1 - m) * self.eye_h))
        self.renderer = ViewRenderer(model, self.eye_w, self.eye_h, hidden_prefixes=REAL_THINGS)
        sub = _sub_projector(p, self.eye_w, self.eye_h)
        self.warp = CurvedScreenWarp(setup.screen.mesh(), sub, (self.eye_w, self.eye_h))
        self.frames = 0
        self.failed = 0
        self.held = 0
        self.last_error = ""
        self._last_views: tuple[OffAxis, OffAxis] | None = None
        self._last_image: np.ndarray | None = None

    def views(self, frame: ArFrame) -> tuple[tuple[OffAxis, OffAxis], bool]:
        """(left, right) views (the same one twice for mono) and whether the last good ones were held."""
        try:
            ipd = self.setup.ipd_m if self.stereo != "off" else 0.0
            left, right = eye_positions(frame.head, self.corners, ipd)
            views = (off_axis(self.corners, left, NEAR_M, FAR_M), off_axis(self.corners, right, NEAR_M, FAR_M))
            self._last_views = views
            return views, False
        except (ProjectionError, ValueError) as exc:
            self.last_error = str(exc)
            if self._last_views is None:
                raise
            return self._last_views, True

    def eye_image(self, view: OffAxis, frame: ArFrame, eye: int) -> np.ndarray:
        image = self.renderer.render(self.data, view)
        draw_feedback(image, frame.progress, frame.lost_for_s, self.screen_region)
        return self.warp.warp(image, view, slot=eye)

    def warm_up(self, frame: ArFrame) -> None:
        """Render `frame` once, uncounted: the first draw compiles the renderer's shaders (0.75 s
        here, more on a busy machine), which would make the first frame of a live session that late."""
        self.render(frame)
        self.frames = self.failed = self.held = 0
        self.last_error = ""

    def render(self, frame: ArFrame) -> np.ndarray:
        """The projector image of this frame (H, W, 3); never raises."""
        import mujoco

        try:
            if frame.qpos is not None:
                self.data.qpos[:] = frame.qpos
            mujoco.mj_forward(self.model, self.data)
            (left, right), held = self.views(frame)
            self.held += held
            if self.stereo == "off":
                image = self.eye_image(left, frame, 0)
            elif self.stereo == "sbs":
                image = side_by_side(self.eye_image(left, frame, 0), self.eye_image(right, frame, 1))
            else:
                eye = sequential_eye(self.frames)
                image = self.eye_image((left, right)[eye], frame, eye)
            self._last_image = image
        except Exception as exc:  # noqa: BLE001 - a projector keeps showing; the error is counted and kept
            self.failed += 1
            self.last_error = f"{type(exc).__name__}: {exc}"
            image = self._last_image if self._last_image is not None else np.zeros(
                (self.setup.projector.height, self.setup.projector.width, 3), np.uint8)
        self.frames += 1
        return image

    def close(self) -> None:
        self.renderer.close()


def _sub_projector(p, width: int, height: int):
    """The projector as seen by one eye's image: side-by-side halves the columns (the projector
    stretches each half back to the full width)."""
    return scaled_projector(p, width, height)


def scaled_projector(p, width: int, height: int):
    """The projector `p` with an image of width x height: the same field of view and pose, the
    intrinsics scaled per axis (pixel centres kept: (c + 0.5) scales)."""
    from dataclasses import replace

    if (width, height) == (p.width, p.height):
        return p
    K = p.K.copy()
    sx, sy = width / p.width, height / p.height
    K[0, 0] *= sx
    K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K[1, 1] *= sy
    K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return replace(p, width=width, height=height, K=K)


# ------------------------------------------------------------------ frame sources

def fixed_source(setup: ArSetup, progress: dict | None = None) -> FrameSource:
    return lambda t: ArFrame(t, setup.default_eye.copy(), progress=dict(progress or {}))


def replay_source(path, progress: dict | None = None, latency_s: float = 0.0) -> FrameSource:
    """Head positions from a CSV file (time_s, x, y, z in metres), fed through the head estimator
    (one-euro filter + prediction), as a tracker would deliver them."""
    from studio.ar.tracking import HeadEstimator
    from studio.biomech.io import read_csv_table

    table = read_csv_table(path)
    try:
        times, pos = table["time_s"], np.c_[table["x"], table["y"], table["z"]]
    except KeyError as exc:
        raise ValueError(f"{path}: missing column {exc.args[0]!r} (need time_s, x, y, z in metres)") from None
    if len(times) < 1:
        raise ValueError(f"{path}: no samples")
    estimator = HeadEstimator()
    state = {"next": 0}

    def source(t: float) -> ArFrame:
        t_file = times[0] + t
        while state["next"] < len(times) and times[state["next"]] + latency_s <= t_file:
            i = state["next"]
            estimator.measure(times[i], pos[i])
            state["next"] += 1
        head = estimator.predict(t_file)
        eye = pos[0] if head is None else head.position
        return ArFrame(t, eye, lost_for_s=0.0 if head is None else head.lost_for_s, progress=dict(progress or {}))

    return source


def recording_source(scene, folder, eyes: FrameSource) -> FrameSource:
    """A recorded patient session replayed into the projected view: the arm's joints from the
    session's `robot.q` and each goal's progress from its `goal_progress` events, at session time t
    (the last sample at or before t; the end holds), the eye from `eyes`. A session recorded on
    another task is refused, naming both hashes."""
    from studio.recording import open_session

    session = open_session(folder)
    _check_task(scene, session, folder)
    times, joints = session.signal("robot.q")
    if len(times) == 0:
        raise ValueError(f"{folder}: the recording holds no robot.q samples")
    kinds = _goal_kinds(scene)
    progress = [(e.t, e.payload["goal"], float(e.payload["progress"])) for e in session.events("goal_progress")
                if e.payload.get("goal") in kinds]
    arm_qpos = np.asarray(scene.ids.arm_qpos, dtype=int)
    qpos0 = scene.make_data().qpos.copy()

    def source(t: float) -> ArFrame:
        i = max(0, int(np.searchsorted(times, t, side="right")) - 1)
        qpos = qpos0.copy()
        qpos[arm_qpos] = joints[i]
        frame = eyes(t)
        frame.qpos = qpos
        frame.progress = {gid: (kind, 0.0) for gid, kind in kinds.items()}
        for when, gid, value in progress:
            if when > t:
                break
            frame.progress[gid] = (kinds[gid], value)
        return frame

    return source


def _check_task(scene, session, folder) -> None:
    from studio.recording.folder import task_hash

    recorded, here = session.metadata.get("task_hash"), task_hash(scene.task.to_json())
    if recorded != here:
        raise ValueError(f"{folder}: recorded on another task ({recorded}), not this one ({here})")


def _goal_kinds(scene) -> dict:
    return {g["id"]: g["type"] for g in scene.task.goals}


FOLLOW_WAIT_S = 30.0  # for a session folder that is not there yet
FOLLOW_STALE_S = 5.0  # a session whose recording stopped growing this long, without closing, has died
EVENTS_EVERY_S = 0.1  # goal progress is recorded every 0.1 s at most: no need to open the database more often
EVENTS_LOCK_WAIT_S = 0.02  # a live view never waits long on the recorder's lock: it reads the events next time


class LiveSessionSource:
    """A session being recorded, followed into the projected view: every frame reads what the
    recorder has written since the last (`studio.recording.Session.tail`: whole MCAP chunks, about
    10 ms each) and the new events, and shows the arm's latest `robot.q` and each goal's progress;
    the eye from `eyes`. No IPC of its own: it follows a `run` or a dashboard session alike.

    `ended` once the session closed its recording (`status`: completed, interrupted, faulted) or,
    with `stale_s`, stopped writing without closing while it ran (`status` "stalled": its processes
    died; a session not started yet, or paused from the dashboard, is waited for).
    `lags`: per shown frame, the wall time from the latest tick shown to the frame being shown
    (needs a real-time session: its `clock` event ties session time to the wall clock)."""

    def __init__(self, scene, folder, eyes: FrameSource, wait_s: float = FOLLOW_WAIT_S,
                 stale_s: float | None = FOLLOW_STALE_S):
        from studio.recording import open_session
        from studio.recording.folder import METADATA

        self.folder = Path(folder)
        deadline = time.monotonic() + wait_s
        while not (self.folder / METADATA).is_file():
            if time.monotonic() > deadline:
                raise ValueError(f"--session: {folder}: no session started there within {wait_s:g} s")
            time.sleep(0.05)
        self.session = open_session(self.folder)  # metadata.json comes by an atomic rename: whole or absent
        _check_task(scene, self.session, folder)
        self.eyes, self.stale_s = eyes, stale_s
        self.tail = self.session.tail()
        self.kinds = _goal_kinds(scene)
        self.progress = {gid: (kind, 0.0) for gid, kind in self.kinds.items()}
        self.arm_qpos = np.asarray(scene.ids.arm_qpos, dtype=int)
        self.qpos = scene.make_data().qpos.copy()
        self.t: float | None = None  # session time of the latest tick read
        self.ticks = 0
        self.ended, self.status = False, None
        self.clock: tuple[float, float] | None = None  # (wall s, session s) from the clock event
        self.lags: list[float] = []
        self._event_id = 0
        self._grew = time.monotonic()
        self._events_read = -np.inf
        self.paused = False
        self.last_error = ""

    def update(self) -> None:
        """Read what was written since the last call."""
        from studio.recording import SessionError
        from studio.recording.folder import SUMMARY

        if self.ended:
            return
        closed = (self.folder / SUMMARY).is_file()  # before the read: all it covers is then on disk
        new = self.tail.read()
        t, q = new.get("robot.q", (np.empty(0), None))
        if len(t):
            self.qpos[self.arm_qpos] = q[-1]
            self.t, self.ticks, self._grew = float(t[-1]), self.ticks + len(t), time.monotonic()
        events = []
        if closed or time.monotonic() - self._events_read >= EVENTS_EVERY_S:
            self._events_read = time.monotonic()
            try:
                events = self.session.events(after_id=self._event_id, timeout_s=EVENTS_LOCK_WAIT_S)
            except SessionError as exc:  # being created this very moment, or locked: next time
                self.last_error = str(exc)
        for event in events:
            self._event_id = max(self._event_id, event.id)
            if event.kind == "goal_progress" and event.payload.get("goal") in self.kinds:
                gid = event.payload["goal"]
                self.progress[gid] = (self.kinds[gid], float(event.payload["progress"]))
            elif event.kind == "clock" and self.clock is None:
                self.clock = (float(event.payload["wall_time_s"]), float(event.payload["t"]))
            elif event.kind == "command" and event.payload.get("kind") in ("pause", "start") \
                    and not event.payload.get("error"):  # a dashboard session paused writes no ticks
                self.paused = event.payload["kind"] == "pause"
        if self.paused or self.t is None:  # paused, or not started yet: not a death
            self._grew = time.monotonic()
        if closed:
            self.ended = True
            self.status = json.loads((self.folder / SUMMARY).read_text()).get("status", "interrupted")
        elif self.stale_s is not None and time.monotonic() - self._grew > self.stale_s:
            self.ended, self.status = True, "stalled"

    def __call__(self, t: float) -> ArFrame:
        self.update()
        frame = self.eyes(t)
        frame.qpos = self.qpos.copy()
        frame.progress = dict(self.progress)
        return frame

    def latest_wall(self) -> float | None:
        """The wall time (s since the epoch) of the latest tick read, if the session's clock is known."""
        if self.clock is None or self.t is None:
            return None
        return self.clock[0] + (self.t - self.clock[1])

    def shown(self) -> None:
        """A frame of the latest state was shown: keep its lag."""
        wall = self.latest_wall()
        if wall is not None:
            self.lags.append(time.time() - wall)

    def report(self) -> dict:
        lags = np.asarray(self.lags)
        lag = None if not len(lags) else {"frames": int(len(lags)), "p50_s": float(np.percentile(lags, 50)),
                                          "p95_s": float(np.percentile(lags, 95)), "max_s": float(lags.max())}
        return {"status": self.status, "ticks": self.ticks, "last_t": self.t, "lag": lag}

    def close(self) -> None:
        self.tail.close()


def simulated_source(scene, eyes: FrameSource, max_steps_per_frame: int = 2000) -> FrameSource:
    """The task's scene stepping in MuJoCo with the robot idle (its actuators hold the start), goal
    progress from the task's live goal trackers (`tasks.goals`), the eye from `eyes`."""
    import mujoco

    from tasks.goals import make_trackers
    from tasks.goals.base import GoalState

    model, data = scene.model, scene.make_data()
    trackers = make_trackers(scene)
    state = GoalState(model, data)
    kinds = {g["id"]: g["type"] for g in scene.task.goals}

    def source(t: float) -> ArFrame:
        steps = 0
        while data.time < t and steps < max_steps_per_frame:  # a slow frame lets the scene lag, not pile up
            mujoco.mj_step(model, data)
            steps += 1
        for tracker in trackers.values():
            tracker.update(state, float(data.time))
        frame = eyes(t)
        frame.qpos = data.qpos.copy()
        frame.progress = {gid: (kinds[gid], float(tr.score().progress)) for gid, tr in trackers.items()}
        return frame

    return source


def static_progress(task) -> dict:
    return {g["id"]: (g["type"], 0.0) for g in task.goals}


# ------------------------------------------------------------------ sinks

class FolderSink:
    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.count = 0

    def show(self, image: np.ndarray) -> None:
        import cv2

        cv2.imwrite(str(self.folder / f"frame_{self.count:05d}.png"), image[..., ::-1])
        self.count += 1

    def close(self) -> None:
        pass


class BrowserSink:
    """The latest frame as an MJPEG stream at http://127.0.0.1:PORT/ (a page with one <img>)."""

    PAGE = (b"<!doctype html><title>Rehab Studio projector view</title>"
            b"<body style='margin:0;background:#000'><img id='view' src='/stream' style='width:100%'></body>")

    def __init__(self, port: int = 0, host: str = "127.0.0.1"):
        self._jpeg = b""
        self._cond = threading.Condition()
        sink = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_GET(self):
                if self.path == "/":
                    self.send_response(200)
                    self.send_header("Content-Type", "text/html")
                    self.end_headers()
                    self.wfile.write(sink.PAGE)
                elif self.path == "/frame.jpg":
                    with sink._cond:
                        data = sink._jpeg
                    self.send_response(200)
                    self.send_header("Content-Type", "image/jpeg")
                    self.end_headers()
                    self.wfile.write(data)
                elif self.path == "/stream":
                    self.send_response(200)
                    self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                    self.end_headers()
                    try:
                        while True:
                            with sink._cond:
                                sink._cond.wait(timeout=1.0)
                                data = sink._jpeg
                            self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\n\r\n" + data + b"\r\n")
                    except (BrokenPipeError, ConnectionResetError):
                        return
                else:
                    self.send_error(404)

        self.server = ThreadingHTTPServer((host, port), Handler)
        self.server.daemon_threads = True
        self.url = f"http://{host}:{self.server.server_address[1]}/"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def show(self, image: np.ndarray) -> None:
        import cv2

        ok, buf = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
        with self._cond:
            self._jpeg = buf.tobytes()
            self._cond.notify_all()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


class WindowSink:
    """A fullscreen window on the projector's monitor (GLFW; needs a display and a GPU)."""

    def __init__(self, width: int, height: int, monitor_index: int = -1):
        try:
            import glfw
        except ImportError as exc:
            raise RuntimeError("the projector window needs glfw (pip install glfw)") from exc
        if not glfw.init():
            raise RuntimeError("GLFW cannot start: no display here; use --output FOLDER or --serve")
        monitors = glfw.get_monitors()
        monitor = monitors[monitor_index] if monitors else None
        self.glfw = glfw
        self.window = glfw.create_window(width, height, "Rehab Studio projector", monitor, None)
        if not self.window:
            glfw.terminate()
            raise RuntimeError("GLFW could not open the projector window")
        glfw.make_context_current(self.window)
        self.width, self.height = width, height

    def show(self, image: np.ndarray) -> None:
        from OpenGL import GL  # PyOpenGL comes with MuJoCo's viewer dependencies

        GL.glRasterPos2f(-1, 1)
        GL.glPixelZoom(1, -1)
        GL.glDrawPixels(image.shape[1], image.shape[0], GL.GL_RGB, GL.GL_UNSIGNED_BYTE, np.ascontiguousarray(image))
        self.glfw.swap_buffers(self.window)
        self.glfw.poll_events()

    @property
    def closed(self) -> bool:
        return bool(self.glfw.window_should_close(self.window))

    def close(self) -> None:
        self.glfw.terminate()


def run(projection: Projection, source: FrameSource, sink, frames: int | None, rate_hz: float,
        realtime: bool = True) -> int:
    """Render `frames` frames (None: until the sink closes, a followed session ends, or Ctrl+C) at
    `rate_hz`."""
    start = time.monotonic()
    i = 0
    try:
        while frames is None or i < frames:
            t = i / rate_hz
            if realtime:
                time.sleep(max(0.0, start + t - time.monotonic()))
            sink.show(projection.render(source(t)))
            i += 1
            if hasattr(source, "shown"):  # a live source measures its lag
                source.shown()
            if getattr(sink, "closed", False) or getattr(source, "ended", False):
                break
    except KeyboardInterrupt:
        pass
    return i


def tracker_source(setup: ArSetup, camera_index: int | str, K: np.ndarray, dist: np.ndarray | None,
                   marker_size_m: float, progress: dict | None = None) -> FrameSource:
    """Head from the glasses' ArUco marker seen by camera `camera_index` (or a video file; pose:
    ar.viewer.tracker_pose).
    The camera is read on a thread of its own, so a frame never waits for the camera; an unreadable
    camera frame counts as a lost marker."""
    import cv2

    from studio.ar.tracking import HeadTracker, MarkerTracker

    if setup.world_from_tracker is None:
        raise ValueError("ar.viewer.tracker_pose: the tracker camera's pose is needed for --eye-from tracker")
    capture = cv2.VideoCapture(camera_index)
    if not capture.isOpened():
        raise ValueError(f"--tracker-camera {camera_index}: no camera with that index")
    tracker = HeadTracker(MarkerTracker(K, dist, marker_size_m, setup.world_from_tracker))
    lock = threading.Lock()
    start = time.monotonic()

    def read_camera() -> None:
        while capture.isOpened():
            ok, image = capture.read()
            now = time.monotonic() - start
            with lock:
                if ok:
                    tracker.update(now, cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
                else:
                    tracker.estimator.measure(now, None)
            if not ok:
                time.sleep(0.01)

    threading.Thread(target=read_camera, daemon=True).start()

    def source(t: float) -> ArFrame:
        now = time.monotonic() - start
        with lock:
            head = tracker.head(now)
        if head is None:  # not seen yet
            return ArFrame(t, setup.default_eye.copy(), lost_for_s=now, progress=dict(progress or {}))
        return ArFrame(t, head.position, lost_for_s=head.lost_for_s, progress=dict(progress or {}))

    return source
