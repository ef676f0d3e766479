"""The editor's state without the browser: one task under edit (a `tasks.TaskEditor`, which owns the
document, its validation and the undo history), the selection, snapping settings, and the file it
belongs to in the server-side task folder.

Every method takes the session lock: viser runs GUI callbacks on a thread pool, and several browser
tabs edit the same session. Refused edits raise `tasks.editing.EditError` (a ValueError whose
`path` and `rule` the page shows); nothing is changed then.
"""

from __future__ import annotations

import json
import threading
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import assets
import tasks
from tasks.editing import EditError, TaskEditor

from studio.editor import placement, snapping
from studio.editor.spec_view import params_by_object, spec_of
from studio.editor.storage import Autosaver, TaskFolder, safe_name

MAX_UPLOAD_BYTES = 5 * 1024 * 1024


@lru_cache(maxsize=4096)
def _world_surfaces(object_id: str, asset_id: str, params_json: str, pos: tuple, quat: tuple) -> tuple:
    """One object's support surfaces in world coordinates, named `object/surface`; cached because
    every snapped move and every add looks at all the other objects, most of which did not move."""
    return tuple(snapping.Surface(f"{object_id}/{surface.name}", surface.center, surface.yaw_rad, surface.size)
                 for surface in snapping.surfaces_of(pos, quat, _supports(asset_id, params_json)))


class OverwriteRefused(EditError):
    """Saving would replace a file that holds another task; save again with `overwrite=True`."""

    def __init__(self, file_name: str, other_name: str):
        super().__init__("file", f"{file_name} holds another task ({other_name!r}); confirm to replace it")
        self.file_name, self.other_name = file_name, other_name


@lru_cache(maxsize=1024)
def _supports(asset_id: str, params_json: str) -> tuple:
    """The item's support affordances (item frame) for these parameters; cached because every
    snapped move looks at every other object's surfaces."""
    item = assets.get(asset_id)
    try:
        affordances = item.affordances(item.resolve(json.loads(params_json)))
    except ValueError:
        return ()  # invalid parameters: a validation error, shown elsewhere; nothing to stand on
    return tuple(a for a in affordances if a.kind == "support")


@lru_cache(maxsize=1)
def _template_signatures() -> tuple[tuple[str, str, tuple], ...]:
    """(template, task name, (item ids, goal types)) of every built-in template."""
    result = []
    for name in tasks.templates.names():
        task = tasks.templates.make(name)
        result.append((name, task.name, _signature(task)))
    return tuple(result)


def _signature(task: tasks.Task) -> tuple:
    return (tuple(sorted(o["asset"] for o in task.objects)), tuple(sorted(g["type"] for g in task.goals)))


def templates_like(task: tasks.Task) -> str | None:
    """The built-in template `task` was made from, by its name, else by its items and goal types."""
    known = _template_signatures()
    by_name = [name for name, task_name, _ in known if task_name == task.name]
    if by_name:
        return by_name[0]
    signature = _signature(task)
    return next((name for name, _, sig in known if sig == signature and task.objects), None)


class EditorSession:
    """One task being edited. `listen(fn)` gets every `tasks.editing.Change` plus session-level
    changes (selection, file, snapping) as `fn(kind, detail)`."""

    def __init__(self, folder: TaskFolder, task: tasks.Task | None = None, file_name: str | None = None,
                 autosave_delay_s: float | None = 2.0):
        self.folder = folder
        self.lock = threading.RLock()
        self.editor = TaskEditor(task if task is not None else tasks.Task(tasks.new_task_data()))
        self.file_name = safe_name(file_name) if file_name else None
        self.selection: str | None = None
        self.snap = snapping.SnapSettings()
        self._listeners: list[Callable[[str, Any], None]] = []
        self.editor.subscribe(self._on_change)
        self.pending_autosave: Path | None = self._newer_autosave()
        self._autosaver = Autosaver(self.autosave, autosave_delay_s) if autosave_delay_s else None

    # -- observing ------------------------------------------------------------------------------

    def listen(self, listener: Callable[[str, Any], None]) -> None:
        self._listeners.append(listener)

    def _emit(self, kind: str, detail: Any = None) -> None:
        for listener in list(self._listeners):
            listener(kind, detail)

    def _on_change(self, change) -> None:
        if self.selection is not None and self.selection not in self.task.object_ids():
            self.selection = None
        if self._autosaver is not None:
            self._autosaver.touch()
        self._emit("task", change)

    @property
    def task(self) -> tasks.Task:
        return self.editor.task

    # -- selection and snapping -----------------------------------------------------------------

    def select(self, object_id: str | None) -> None:
        with self.lock:
            if object_id is not None and object_id not in self.task.object_ids():
                raise EditError("objects", f"no object with id {object_id!r}")
            if object_id != self.selection:
                self.selection = object_id
                self._emit("selection", object_id)

    def set_snap(self, **fields) -> None:
        with self.lock:
            self.snap = snapping.SnapSettings(**{**self.snap.__dict__, **fields})
            self._emit("snap", self.snap)

    def surfaces(self, exclude: str | None = None) -> list[snapping.Surface]:
        """Support surfaces of every object except `exclude`, in world coordinates."""
        result = []
        params = params_by_object(self.task)
        for obj in self.task.objects:
            if obj["id"] != exclude:
                result += _world_surfaces(obj["id"], obj["asset"], json.dumps(params[obj["id"]], sort_keys=True),
                                          tuple(obj["pose"]["pos"]), tuple(obj["pose"]["quat"]))
        return result

    # -- editing --------------------------------------------------------------------------------

    def add_from_palette(self, asset_id: str, near: tuple[float, float] | None = None) -> str | None:
        """Add a library item: a tool goes on the robot's flange (returns None), anything else is
        placed at a free spot the arm reaches, as near `near` (x, y: e.g. the middle of the view) as
        there is one, facing the robot, and selected (returns its id)."""
        with self.lock:
            item = assets.get(asset_id)
            if item.is_tool:
                self.editor.set_tool(asset_id)
                return None
            x, y, quat = placement.free_spot(self.task, asset_id, near, self.snap.angle_deg)
            height, _ = snapping.drop_height((x, y, 2.0), self.surfaces())
            object_id = self.editor.add_object(asset_id, pose=((x, y, height), quat))
            self.select(object_id)
            return object_id

    def _object(self, object_id: str) -> dict:
        """The object, or EditError when it is gone (e.g. deleted from another tab meanwhile)."""
        if object_id not in self.task.object_ids():
            raise EditError("objects", f"no object with id {object_id!r}")
        return self.task.object(object_id)

    def move(self, object_id: str, pos, quat=None, snap: bool = True) -> dict:
        """Move an object; with `snap`, the pose is snapped (grid, angles, onto a surface) first.
        Returns the pose stored."""
        with self.lock:
            current = self._object(object_id)["pose"]
            quat = current["quat"] if quat is None else quat
            if snap:
                pos, quat, _ = snapping.snap_pose(pos, quat, self.surfaces(exclude=object_id), self.snap)
            self.editor.move_object(object_id, pos, quat)
            return self.task.object(object_id)["pose"]

    def set_params(self, object_id: str, values: dict[str, Any]) -> list[str]:
        """Set several parameters as one undo step (all or none). Values equal to the current
        effective value (the active difficulty level's, where it sets one) are skipped; a parameter
        the active level sets is changed in that level. Returns the names changed."""
        with self.lock:
            item = assets.get(self._object(object_id)["asset"])
            current = item.resolve(self.task.object_params(object_id))
            changed = [name for name, value in values.items() if current.get(name) != value]
            level_sets = self.task.active_overrides().get(object_id, {})
            if changed:
                with self.editor.batch(f"set {object_id} " + ", ".join(changed)):
                    for name in changed:
                        if name not in level_sets:
                            self.editor.set_param(object_id, name, values[name])
                    in_level = {name: values[name] for name in changed if name in level_sets}
                    if in_level:
                        overrides = {**self.task.active_overrides(), object_id: {**level_sets, **in_level}}
                        self.editor.set_difficulty(spec_of(self.task).difficulty.active, overrides)
            return changed

    def reset_params(self, object_id: str) -> None:
        with self.lock:
            names = list(self._object(object_id)["params"])
            if names:
                with self.editor.batch(f"defaults for {object_id}"):
                    for name in names:
                        self.editor.set_param(object_id, name, None)

    def duplicate_selected(self) -> str | None:
        with self.lock:
            if self.selection is None:
                return None
            new_id = self.editor.duplicate_object(self.selection)
            self.select(new_id)
            return new_id

    def delete_selected(self) -> str | None:
        with self.lock:
            removed = self.selection
            if removed is not None:
                self.editor.remove_object(removed)
            return removed

    def undo(self) -> bool:
        with self.lock:
            return self.editor.undo()

    def redo(self) -> bool:
        with self.lock:
            return self.editor.redo()

    def apply_template(self, name: str) -> None:
        """Open template `name` as a new, unsaved task (no file name: Save asks for one)."""
        with self.lock:
            self.selection = None
            self.editor.apply_template(name)
            self._set_file(None)

    def template_of_task(self) -> str | None:
        """The template the task under edit was made from: the one with its name, else the one with
        its objects' items and goal types; None if none fits."""
        return templates_like(self.task)

    def new_empty(self) -> None:
        with self.lock:
            self.editor.replace(tasks.Task(tasks.new_task_data()), "new task")
            self._set_file(None)

    # -- files ----------------------------------------------------------------------------------

    def _set_file(self, name: str | None) -> None:
        self.file_name = safe_name(name) if name else None
        self._emit("file", self.file_name)

    def save(self, name: str | None = None, overwrite: bool = False) -> Path:
        """Validate and write the task to the folder (as `name`, else its current file name). A file
        other than the task's own that holds another task is replaced only with `overwrite`
        (else `OverwriteRefused`)."""
        with self.lock:
            name = name or self.file_name
            if not name:
                raise EditError("file", "give the task a file name before saving")
            if not overwrite and safe_name(name) != self.file_name:
                self._refuse_overwrite(name)
            path = tasks.save(self.task, self.folder.path(name))
            self.editor.mark_saved()
            self._set_file(name)
            return path

    def _refuse_overwrite(self, name: str) -> None:
        path = self.folder.path(name)
        if not path.is_file():
            return
        try:
            other = tasks.loads(path.read_bytes())
        except (OSError, ValueError):
            raise OverwriteRefused(path.name, "an unreadable task") from None
        if other.to_json() != self.task.to_json():
            raise OverwriteRefused(path.name, other.name)

    def load(self, name: str) -> None:
        """Open a task file from the folder (validated) in place of the current one, undoably."""
        with self.lock:
            task = tasks.load(self.folder.path(name))
            self._replace(task, f"open {safe_name(name)}", name)

    def upload(self, name: str, content: bytes) -> None:
        """Open an uploaded task (validated; nothing changes when it is refused)."""
        with self.lock:
            if len(content) > MAX_UPLOAD_BYTES:
                raise EditError("upload", f"file larger than {MAX_UPLOAD_BYTES // 1024 // 1024} MB")
            task = tasks.loads(content)
            self._replace(task, f"upload {name}", name)

    def _replace(self, task: tasks.Task, label: str, name: str | None) -> None:
        self.selection = None
        self.editor.replace(task, label)
        self.editor.mark_saved()
        self._set_file(name)

    def download(self) -> tuple[str, bytes]:
        """The task as a file name and the bytes `tasks.save` would write."""
        with self.lock:
            return (self.file_name or "task.json"), tasks.dumps(self.task).encode("utf-8")

    def _newer_autosave(self) -> Path | None:
        """The autosave of this file (or of an untitled task) if it is newer than the saved file and
        differs from what is open: work from an editor that was closed before saving."""
        path = self.folder.autosave_path(self.file_name or "untitled")
        if not path.is_file():
            return None
        saved = self.folder.path(self.file_name) if self.file_name else None
        if saved is not None and saved.is_file() and saved.stat().st_mtime >= path.stat().st_mtime:
            return None
        try:
            if path.read_text(encoding="utf-8") == tasks.dumps(self.task):
                return None
        except (OSError, ValueError):
            return None
        return path

    def restore_autosave(self) -> None:
        """Open the newer autosave in place of the file (undoably; unsaved until saved)."""
        with self.lock:
            path = self.pending_autosave
            if path is None:
                raise EditError("autosave", "there is no newer autosave to restore")
            task = tasks.loads(path.read_bytes())  # validated: a broken autosave is refused, kept
            self.selection = None
            self.editor.replace(task, "restore autosave")
            self.pending_autosave = None
            self._emit("autosave_prompt", None)
            self.autosave()

    def discard_autosave(self) -> None:
        """Keep the file as saved; the older autosave is removed."""
        with self.lock:
            if self.pending_autosave is not None:
                self.pending_autosave.unlink(missing_ok=True)
                self.pending_autosave = None
                self._emit("autosave_prompt", None)

    def autosave(self) -> Path | None:
        """Write the current state, valid or not, to the folder's `.autosave/` (never the file).
        While a newer autosave from before waits for restore or discard, it is not overwritten."""
        with self.lock:
            if self.pending_autosave is not None:
                return None
            path = self.folder.autosave_path(self.file_name or "untitled")
            tmp = path.with_suffix(".tmp")
            tmp.write_text(tasks.dumps(self.task), encoding="utf-8")
            tmp.replace(path)
            self._emit("autosave", path)
            return path

    def close(self) -> None:
        if self._autosaver is not None:
            self._autosaver.stop()
