"""The projected AR view's thumbnail on each live session's card: GET /api/live/{id}/ar.jpg.

One renderer thread in the server process (never in a session's worker, whose 1 kHz tick stays
alone): for each session whose thumbnail was asked for in the last `IDLE_S`, at most `RATE_HZ`, it
follows the session's growing recording (`studio.ar.output.LiveSessionSource`, as `project
--follow` does), renders the task's projected view offscreen (MuJoCo, MUJOCO_GL=egl) at
`SIZE` with the task's screen, projector (scaled down) and the viewer's default eye, and keeps
the JPEG. A request only reads the latest JPEG; before the first render it gets a dark
placeholder, and a task without an AR set-up gets 404 naming why.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field, replace

import numpy as np
from starlette.responses import JSONResponse, Response
from starlette.routing import Route

SIZE = (320, 200)  # px
RATE_HZ = 2.0
IDLE_S = 5.0  # no request this long: stop rendering that session
FORGET_S = 60.0  # ... and this long: free its renderer


@dataclass
class _Thumb:
    folder: str
    task: dict
    asked: float = field(default_factory=time.monotonic)
    jpeg: bytes | None = None
    error: str | None = None
    frames: int = 0
    render_s: list = field(default_factory=list)  # per frame: follow + render + JPEG, seconds
    setup_s: float | None = None  # compiling the scene, the warp's maps, opening the recording
    projection: object = None
    source: object = None
    done: bool = False  # the session ended and its last state is drawn


class Thumbnails:
    """The renderer thread and each session's latest thumbnail; `get` is all a request does."""

    def __init__(self, size=SIZE, rate_hz: float = RATE_HZ):
        self.size, self.period = size, 1.0 / rate_hz
        self.thumbs: dict[str, _Thumb] = {}
        self.lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self.placeholder = _jpeg(np.full((size[1], size[0], 3), 24, np.uint8))

    def get(self, live_id: str, folder: str, task: dict) -> tuple[bytes | None, str | None]:
        """(the latest JPEG or the placeholder, an error) for a session; asks for renders."""
        with self.lock:
            thumb = self.thumbs.setdefault(live_id, _Thumb(str(folder), task))
            thumb.asked = time.monotonic()
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="ar-thumbnails", daemon=True)
                self._thread.start()
        return thumb.jpeg or self.placeholder, thumb.error

    def _run(self) -> None:
        while True:
            started = time.monotonic()
            with self.lock:
                items = list(self.thumbs.items())
            for live_id, thumb in items:
                idle = started - thumb.asked
                if idle > FORGET_S:
                    self._forget(live_id, thumb)
                elif idle <= IDLE_S and thumb.error is None and not thumb.done:
                    self._render(thumb)
            with self.lock:
                if not self.thumbs:  # nothing asked for a while: end; the next request starts a thread again
                    self._thread = None
                    return
            time.sleep(max(0.0, self.period - (time.monotonic() - started)))  # at most RATE_HZ

    def _render(self, thumb: _Thumb) -> None:
        from studio.ar.setup import ArSetupError

        try:
            if thumb.projection is None:
                began = time.perf_counter()
                if not self._open(thumb):
                    return
                thumb.setup_s = time.perf_counter() - began
            began = time.perf_counter()
            frame = thumb.source(0.0)
            image = thumb.projection.render(frame)
            thumb.jpeg = _jpeg(image)
            thumb.frames += 1
            thumb.render_s.append(time.perf_counter() - began)
            del thumb.render_s[:-100]
            thumb.done = thumb.source.ended
        except ArSetupError as exc:
            thumb.error = str(exc)
        except Exception as exc:  # noqa: BLE001 - a thumbnail never takes the server down; the card shows why
            thumb.error = f"the AR view could not be rendered ({type(exc).__name__}: {exc})"

    def _open(self, thumb: _Thumb) -> bool:
        """Set up the renderer and the follower; False while the session has no recording yet."""
        from pathlib import Path

        import tasks
        from tasks.compile import compile_task

        from studio.ar.output import LiveSessionSource, Projection, fixed_source, scaled_projector
        from studio.ar.setup import ArSetup
        from studio.recording.folder import METADATA

        if not (Path(thumb.folder) / METADATA).is_file():
            return False
        task = tasks.Task.from_json(thumb.task)
        setup = ArSetup.from_task(task)
        setup = replace(setup, projector=scaled_projector(setup.projector, *self.size))
        scene = compile_task(task)
        source = LiveSessionSource(scene, thumb.folder, fixed_source(setup), wait_s=0.0, stale_s=None)
        thumb.projection, thumb.source = Projection(scene.model, setup, "off", scene.make_data()), source
        return True

    def _forget(self, live_id: str, thumb: _Thumb) -> None:
        with self.lock:
            self.thumbs.pop(live_id, None)
        if thumb.projection is not None:
            thumb.projection.close()
            thumb.source.close()

    def cost(self) -> dict:
        """Per rendered thumbnail (follow + render + JPEG): mean and max seconds, over all sessions."""
        thumbs = list(self.thumbs.values())
        times = [s for t in thumbs for s in t.render_s]
        setups = [t.setup_s for t in thumbs if t.setup_s is not None]
        return {"frames": len(times), "mean_s": sum(times) / len(times) if times else None,
                "max_s": max(times) if times else None, "setup_s": max(setups) if setups else None}


def _jpeg(image) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".jpg", image[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])
    return buf.tobytes()


def _thumbnails(app) -> Thumbnails:
    if getattr(app.state, "thumbnails", None) is None:
        app.state.thumbnails = Thumbnails()
    return app.state.thumbnails


async def ar_thumbnail(request):
    from studio.dashboard.app import api

    async def handler(request, principal, dash):
        from studio.clinic.access import require

        live = dash.live.get(request.path_params["live_id"])
        require(principal, "session.read", patient_id=live.spec.patient_id)
        jpeg, error = _thumbnails(request.app).get(live.id, live.folder, live.spec.task)
        if error is not None:
            return JSONResponse({"error": error}, status_code=404)
        return Response(jpeg, media_type="image/jpeg", headers={"Cache-Control": "no-store"})

    return await api(handler)(request)


def routes() -> list:
    return [Route("/api/live/{live_id}/ar.jpg", ar_thumbnail)]
