"""Preview: the task under edit run on the patient session runtime (`studio.session.simulate.frames`:
the virtual patient practising through forces at the handle, or nobody at it), shown in the editor's
own scene as it runs: the compiled bodies move, the painted cells of a coverage goal appear on the
face, and each goal's progress is listed.

The run happens on a background thread at most as fast as real time (so it can be watched); the
edit scene is hidden meanwhile and comes back with "Back to editing". Any edit of the task (from
any tab) ends the preview at once: its bodies and paint are removed and the edit scene is shown
again, because what the preview shows no longer is the task.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

PAINT_RGB = (40, 110, 220)
FRAMES_PER_S = 20
DEFAULT_SECONDS = 8.0


def painted_points(scenario, session) -> np.ndarray:
    """World positions (N, 3) of the painted cells of a painting scenario's coverage grid, 3 mm in
    front of the face (the grid's u runs along the face's u axis, v along its v axis, from its
    centre; the scenario works in the robot's base frame)."""
    grid = scenario.grid
    rows, cols = np.nonzero(grid.painted)
    if not len(rows):
        return np.zeros((0, 3), np.float32)
    width, height = grid.size
    u = (cols + 0.5) * (width / grid.nx) - width / 2
    v = (rows + 0.5) * (height / grid.ny) - height / 2
    base = scenario.face_pos + np.outer(u, scenario.u) + np.outer(v, scenario.v) + 0.003 * scenario.normal
    return (session.base_pos + base @ session.base_rot.T).astype(np.float32)


def progress_markdown(frame, spec, seconds: float, done: bool) -> str:
    """The run's progress: each goal (`spec`: the scene's typed task) with its type's own sentence
    in words and units (`GoalType.describe`)."""
    from tasks.goals import goal_type

    lines = [f"**{'Finished' if done else 'Running'}**: {frame.time:.1f} s of {seconds:.1f} s simulated"]
    for goal in spec.goals:
        score = frame.scores.get(goal.id)
        if score is None:
            continue
        kind = goal_type(goal.type)
        mark = "✓" if score.done else "…"
        lines.append(f"- {mark} **{goal.id}** ({goal.type}): {100 * score.progress:.0f} % – "
                     f"{kind.describe(goal, score.to_json())}")
    return "\n".join(lines)


class PreviewPanel:
    """The Preview tab's widgets (built in the current GUI container) and the run they start."""

    def __init__(self, server, session, show_edit_scene: Callable[[bool], None]):
        self.server, self.session, self.show_edit_scene = server, session, show_edit_scene
        gui = server.gui
        gui.add_markdown("Runs the task as a patient session in MuJoCo: a virtual patient does it "
                         "through forces at the handle (e.g. painting strokes), right here in the scene.")
        self.seconds = gui.add_number("Seconds", DEFAULT_SECONDS, min=0.5, max=120.0, step=0.5)
        self.mode = gui.add_dropdown("Patient", ("scripted", "idle"), initial_value="scripted",
                                     hint="scripted: a virtual patient practises the task; idle: nobody at the handle")
        self.run_button = gui.add_button("Run preview", icon="player-play")
        self.stop_button = gui.add_button("Stop preview", icon="player-stop", disabled=True)
        self.back_button = gui.add_button("Back to editing", visible=False)
        self.progress = gui.add_progress_bar(0.0, animated=False)
        self.report = gui.add_markdown("")
        self.run_button.on_click(lambda e: self.start(e.client))
        self.stop_button.on_click(lambda e: self.request_stop())
        self.back_button.on_click(lambda e: self.back())
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        # Guards what the run shows: an edit bumps `_generation`, and a run only draws while the
        # generation it started in is current.
        self._lock = threading.Lock()
        self._generation = 0
        self._view = None
        self._paint: dict[str, object] = {}
        self.last_frame = None
        self.runs = 0

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, client=None) -> None:
        if self.running:
            return
        with self.session.lock:
            task = self.session.task.copy()
        seconds, mode = float(self.seconds.value), self.mode.value
        try:
            from studio.session.simulate import session_for

            run = session_for(task, mode)
        except (ValueError, RuntimeError) as exc:
            self.report.content = f"**Cannot preview:** `{' '.join(str(exc).split())}`"
            if client is not None:
                client.add_notification("Cannot preview", " ".join(str(exc).split()), color="red",
                                        auto_close_seconds=6.0)
            return
        with self._lock:
            self._clear_view()
            self._generation += 1
            generation = self._generation
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(run, seconds, generation),
                                        name="editor-preview", daemon=True)
        self.run_button.disabled, self.stop_button.disabled, self.back_button.visible = True, False, False
        self._thread.start()

    def _current(self, generation: int) -> bool:
        return generation == self._generation

    def _run(self, run, seconds: float, generation: int) -> None:
        from studio.editor.mjgeom import ModelView
        from studio.session.simulate import frames

        scene = run.scene
        model = scene.model
        with self._lock, self.server.atomic():
            if self._current(generation):
                self.show_edit_scene(False)
                # Body 0 holds the room's floor, which the editor already draws.
                self._view = ModelView(self.server.scene, "/preview", model, body_ids=range(1, model.nbody))
        started = time.perf_counter()
        frame = None
        try:
            for frame in frames(run.task, seconds, every_s=1.0 / FRAMES_PER_S, session=run):
                ahead = frame.time - (time.perf_counter() - started)
                if ahead > 0:
                    self._stop.wait(ahead)  # no faster than real time: the therapist is watching
                if self._stop.is_set():
                    break
                self._show(frame, scene, seconds, generation, done=False)
        except (ValueError, RuntimeError) as exc:
            with self._lock:
                if self._current(generation):
                    self.report.content = f"**Preview stopped:** `{' '.join(str(exc).split())}`"
        finally:
            if frame is not None:
                self._show(frame, scene, seconds, generation, done=True)
            with self._lock:
                self.last_frame = frame
                self.runs += 1
                self.run_button.disabled, self.stop_button.disabled = False, True
                self.back_button.visible = self._current(generation) and self._view is not None

    def _show(self, frame, scene, seconds: float, generation: int, done: bool) -> None:
        from studio.session.world import PaintScenario

        with self._lock, self.server.atomic():
            if not self._current(generation) or self._view is None:
                return  # the task was edited: this run's picture is gone
            self._view.update(frame.data)
            for goal_id, scenario in frame.scenarios.items():
                if isinstance(scenario, PaintScenario):
                    points = painted_points(scenario, frame.session)
                    if len(points):
                        self._paint[goal_id] = self.server.scene.add_point_cloud(f"/preview/paint_{goal_id}", points, colors=PAINT_RGB,
                                                          point_size=0.012, point_shape="square")
            self.progress.value = min(100.0, 100.0 * frame.time / seconds)
            self.report.content = progress_markdown(frame, scene.spec, seconds, done)

    def request_stop(self) -> None:
        self._stop.set()

    def _clear_view(self) -> None:
        if self._view is not None:
            self._view.remove()
            self._view = None
        for handle in self._paint.values():
            handle.remove()
        self._paint.clear()

    def back(self) -> None:
        """Leave the preview: remove its bodies and paint, show the edit scene again."""
        self.request_stop()
        if self._thread is not None:
            self._thread.join(timeout=30.0)
        self._leave()

    def _leave(self, note: str | None = None) -> None:
        with self._lock, self.server.atomic():
            self._generation += 1  # a run still going draws nothing more
            self._clear_view()
            self.show_edit_scene(True)
            self.back_button.visible = False
            self.progress.value = 0.0
            if note is not None:
                self.report.content = note

    @property
    def showing(self) -> bool:
        return self.running or self._view is not None

    def on_edit(self) -> None:
        """The task changed: stop a run and take its picture away (without waiting for the thread,
        which may be in the middle of a frame; it ends by itself and draws nothing more)."""
        if not self.showing:
            return
        self.request_stop()
        self._leave("**Preview stopped:** the scene was edited. Run it again to see the new scene.")

    def stop(self) -> None:
        self.request_stop()
        if self._thread is not None:
            self._thread.join(timeout=30.0)
