"""The dashboard's AR thumbnails (studio.dashboard.thumbnails) without a browser: the JPEG shows
the projected view of the session's recorded state, at 320x200; a task without an AR set-up is
refused with a reason; nothing is rendered for a session nobody looks at."""
import cv2
import numpy as np
from tasks.compile import compile_task
from tasks.templates import make

from studio.ar.output import Projection, fixed_source, recording_source, scaled_projector
from studio.ar.setup import ArSetup
from studio.dashboard.thumbnails import Thumbnails

from .conftest import wait_for


def _record(folder, template, seconds):
    import studio.session as api
    from studio.session.runtime import run_recorded

    session = api.build(make(template), markers="none")
    run_recorded(session, folder, seconds, {})
    session.close()
    return folder


def test_the_thumbnail_is_the_projected_view_of_the_recorded_state(tmp_path):
    from dataclasses import replace

    folder = _record(tmp_path / "paint", "painting_wall", 1.0)
    task = make("painting_wall")
    thumbs = Thumbnails()
    placeholder, error = thumbs.get("s", folder, task.to_json())
    assert error is None
    jpeg = wait_for(lambda: (thumbs.get("s", folder, task.to_json())[0] != placeholder and
                             thumbs.thumbs["s"].done and thumbs.get("s", folder, task.to_json())[0]), 60,
                    "the ended session's last state drawn")
    shown = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)[..., ::-1]
    assert shown.shape == (200, 320, 3)
    # the same view rendered here from the recording's last tick, as `project --session` would
    setup = ArSetup.from_task(task)
    setup = replace(setup, projector=scaled_projector(setup.projector, 320, 200))
    scene = compile_task(task)
    projection = Projection(scene.model, setup, "off", scene.make_data())
    expected = projection.render(recording_source(scene, folder, fixed_source(setup))(1e9))
    projection.close()
    mse = np.mean((shown.astype(float) - expected.astype(float)) ** 2)
    assert expected.std() > 5 and 10 * np.log10(255 ** 2 / max(mse, 1e-12)) > 30  # JPEG loss only


def test_a_task_without_ar_is_refused_and_idle_sessions_are_not_rendered(tmp_path, monkeypatch):
    import studio.dashboard.thumbnails as module

    folder = _record(tmp_path / "drawer", "drawer", 0.2)
    thumbs = Thumbnails()
    thumbs.get("d", folder, make("drawer").to_json())
    wait_for(lambda: thumbs.get("d", folder, make("drawer").to_json())[1], 60, "a refusal")
    assert "ar" in thumbs.get("d", folder, make("drawer").to_json())[1]
    monkeypatch.setattr(module, "IDLE_S", 0.0)
    monkeypatch.setattr(module, "FORGET_S", 0.3)
    paint = _record(tmp_path / "paint", "painting_wall", 0.2)
    thumbs.get("p", paint, make("painting_wall").to_json())
    entry = thumbs.thumbs["p"]
    wait_for(lambda: not thumbs.thumbs, 30, "the unwatched sessions forgotten")
    assert entry.frames == 0 and entry.projection is None  # asked once, never looked at again: never drawn
    wait_for(lambda: thumbs._thread is None, 10, "the renderer thread ended")
