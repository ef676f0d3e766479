"""The editor's page: the 3-D scene (`EditScene`) and one class per tab (Library, Scene, Object, Task,
Checks, Preview, Files) around one `EditorSession`, wired by one refresh table.

What an edit changed comes from `tasks.editing.Change`: its `actions` (add, remove, move, param,
...) and the ids it touched. `REFRESH` says which parts of the page follow which action; an undo or
redo of a command refreshes what the command itself did.

Inputs sit in folders with an Apply button, not in viser forms: the page sends every GUI message
through one sender throttled to 50 ms that keeps only the newest message, and a form's "dirty"
message sent with the first keystroke can replace that keystroke's value update.

All GUI and scene handles are server-wide, so every browser tab shows the same task, selection and
checks; a change made in one tab is broadcast to all. Every edit from the page runs under the
session lock. Refused edits are shown next to the control that caused them (in the field's words),
and as a notification to the tab that made them.
"""

from __future__ import annotations

import json
from typing import Any, Callable

from tasks.editing import ACTIONS, EditError

from studio.editor.checks import CheckRunner
from studio.editor.checks_panel import ChecksPanel
from studio.editor.fields import refusal
from studio.editor.files_panel import FilesPanel, restore_prompt
from studio.editor.library_panel import CATEGORY_TITLES, LibraryPanel, thumbnail_html
from studio.editor.object_panel import ObjectPanel
from studio.editor.preview import PreviewPanel
from studio.editor.scene_panel import ScenePanel
from studio.editor.scene_view import EditScene
from studio.editor.session import EditorSession
from studio.editor.task_panel import TaskPanel

__all__ = ["CATEGORY_TITLES", "EditorApp", "REFRESH", "thumbnail_html"]

_EVERYTHING = frozenset({"objects", "robot", "stance", "people", "outliner", "inspector", "goals", "task",
                         "library"})
# Which parts of the page follow which action of an edit (see `tasks.editing.ACTIONS`).
REFRESH: dict[str, frozenset[str]] = {
    "replace": _EVERYTHING,
    "add": frozenset({"objects", "outliner", "inspector", "goals"}),
    "remove": frozenset({"objects", "outliner", "inspector", "goals"}),
    "rename": frozenset({"objects", "outliner", "inspector", "goals", "task"}),
    "param": frozenset({"objects", "inspector", "goals"}),  # goals: e.g. an item's paintable faces
    "move": frozenset({"objects", "inspector"}),
    "difficulty": frozenset({"objects", "inspector", "task"}),
    "goal": frozenset({"goals"}),
    "tool": frozenset({"robot"}),
    "robot": frozenset({"robot", "people"}),
    "patient": frozenset({"stance", "people"}),
    "metadata": frozenset({"task"}),
    "edit": frozenset(),  # admittance, robot home: nothing on the page shows them
}
assert set(REFRESH) == set(ACTIONS)
# Shown in the browser tab's title: a hidden element's attribute the page copies into `document.title`
# (an attribute, not text, so that the page's visible text does not hold the title twice).
TITLE_ID = "rehab-studio-title"
_TITLE_SCRIPT = ("setInterval(function () { var e = document.getElementById(" + json.dumps(TITLE_ID) + ");"
                 " if (e && document.title !== e.dataset.title) document.title = e.dataset.title; }, 250);")


def parts_for(change) -> frozenset[str]:
    """The parts of the page that follow `change` (None: all of them)."""
    if change is None:
        return _EVERYTHING
    parts: set[str] = set()
    for action in change.actions:
        parts |= REFRESH.get(action, _EVERYTHING)
    return frozenset(parts)


class EditorApp:
    """Builds the page on `server` (a `viser.ViserServer`) for `session`."""

    def __init__(self, server, session: EditorSession):
        self.server, self.session = server, session
        self.gui = server.gui
        self._panel_label = self._title = ""
        with session.lock:
            self.view = EditScene(server, session, self._guarded)
            self._build_gui()
            self.checks = CheckRunner(self._show_checks)
            self._parts: dict[str, Callable[[Any], None]] = {
                "objects": lambda change: self.view.sync_objects((change.object_ids or None) if change else None),
                "robot": lambda change: self.view.sync_robot(),
                "stance": lambda change: self.view.sync_stance(),
                "people": self.task_panel.refresh_people,
                "outliner": self.scene_panel.refresh,
                "inspector": self.object_panel.refresh,
                "goals": lambda change: self.goals.refresh(),
                "task": self.task_panel.refresh,
                "library": self.library.refresh,
            }
            self._refresh(None)
            session.listen(self._on_session)

    # ------------------------------------------------------------------ the parts of the page

    @property
    def nodes(self):
        return self.view.nodes

    @property
    def goals(self):
        return self.task_panel.goals

    def _build_gui(self) -> None:
        gui = self.gui
        gui.configure_theme(control_width="large", show_share_button=False)
        gui.set_panel_label("Rehab Studio editor")
        self.status = gui.add_markdown("")
        self.title = gui.add_html("")
        gui._websock_interface.queue_message(_run_javascript(_TITLE_SCRIPT))
        self.restore_prompt = restore_prompt(gui, self.session, self._guarded)
        check_summary = gui.add_markdown("")
        with gui.add_folder(None):
            self.undo_button = gui.add_button("Undo", icon="arrow-back-up", hint="Ctrl+Z")
            self.redo_button = gui.add_button("Redo", icon="arrow-forward-up", hint="Ctrl+Shift+Z")
        self.undo_button.on_click(lambda e: self._guarded(e.client, self.session.undo))
        self.redo_button.on_click(lambda e: self._guarded(e.client, self.session.redo))
        tabs = gui.add_tab_group()
        with tabs.add_tab("Library", icon="box"):
            self.library = LibraryPanel(gui, self.session, self._guarded)
        with tabs.add_tab("Scene", icon="list"):
            self.scene_panel = ScenePanel(gui, self.session, self._guarded)
        with tabs.add_tab("Object", icon="adjustments"):
            self.object_panel = ObjectPanel(gui, self.session, self._guarded)
        with tabs.add_tab("Task", icon="target"):
            self.task_panel = TaskPanel(gui, self.session, self._guarded)
        with tabs.add_tab("Checks", icon="alert-triangle"):
            self.checks_panel = ChecksPanel(gui, check_summary)
        with tabs.add_tab("Preview", icon="player-play"):
            self.preview = PreviewPanel(self.server, self.session, self.view.set_visible)
        with tabs.add_tab("Files", icon="file"):
            self.files = FilesPanel(gui, self.session, self._guarded)
        self._build_shortcuts()

    def _build_shortcuts(self) -> None:
        session = self.session
        bindings = [
            ("Undo", "Z", "cmd/ctrl", session.undo),
            ("Redo", "Z", "cmd/ctrl+shift", session.redo),
            ("Redo (Y)", "Y", "cmd/ctrl", session.redo),
            ("Duplicate selected", "D", "cmd/ctrl", session.duplicate_selected),
            ("Delete selected", "delete", None, session.delete_selected),
            ("Deselect", "escape", None, lambda: session.select(None)),
        ]
        for label, key, modifier, action in bindings:
            command = self.gui.add_command(label, hotkey=key, modifier=modifier)
            command.on_trigger(lambda e, act=action: self._guarded(e.client, act))
        save = self.gui.add_command("Save", hotkey="S", modifier="cmd/ctrl")
        save.on_trigger(lambda e: self.files.save(e.client))

    # ------------------------------------------------------------------ reacting to changes

    def _refresh(self, change) -> None:
        """Refresh the parts `change` touched (None: everything), then ask for new checks."""
        wanted = parts_for(change)
        with self.server.atomic():
            for name, refresh in self._parts.items():  # the scene first, then the panels
                if name in wanted:
                    refresh(change)
            self.view.place_gizmo()
            self._refresh_status()
        self.checks.request(self.session.task, self.session.editor.counter)

    def _on_session(self, kind: str, detail) -> None:
        with self.server.atomic():
            if kind == "task":
                self.preview.on_edit()
                self._refresh(detail)
            elif kind == "selection":
                self.view.colour()
                self.scene_panel.mark()
                self.object_panel.refresh()
                self.goals.suggest()
                self.view.place_gizmo()
            elif kind == "autosave":
                self.files.on_autosave(detail)
            elif kind == "autosave_prompt":
                self.restore_prompt.visible = self.session.pending_autosave is not None
            elif kind == "file":
                self.files.on_file()
            self._refresh_status()

    def _guarded(self, client, action) -> Any:
        """Run an edit under the session lock; a refusal is shown to the tab that asked (a
        notification in the field's words) and returned."""
        try:
            with self.session.lock:
                return action()
        except (EditError, ValueError, OSError) as exc:
            if client is not None:
                client.add_notification("Not changed", refusal(exc, self.session.task), color="red",
                                        auto_close_seconds=6.0)
            return exc

    def _show_checks(self, report) -> None:
        """Called from the check thread with a `checks.CheckReport`."""
        with self.session.lock, self.server.atomic():
            if report.counter != self.session.editor.counter and report.counter >= 0:
                return  # stale: a newer request is on its way
            self.view.problem_ids = self.scene_panel.problem_ids = report.problem_ids
            self.object_panel.show_problems(report)
            self.view.colour()
            self.scene_panel.mark()
            self.checks_panel.show(report, self.server.scene)

    # ------------------------------------------------------------------ status line and title

    def _refresh_status(self) -> None:
        session, editor = self.session, self.session.editor
        name = session.file_name or "untitled"
        on_disk = session.file_name is not None and session.folder.path(session.file_name).exists()
        modified = "**● unsaved changes**" if editor.modified else ("saved" if on_disk else "not saved yet")
        selection = f" · selected **{session.selection}**" if session.selection else ""
        count = len(session.task.objects)
        self.status.content = f"**{name}** · {modified} · {count} object{'s' * (count != 1)}{selection}"
        self.undo_button.disabled = not editor.can_undo
        self.redo_button.disabled = not editor.can_redo
        self.undo_button.label = f"Undo {editor.undo_label()}" if editor.can_undo else "Undo"
        self.redo_button.label = f"Redo {editor.redo_label()}" if editor.can_redo else "Redo"
        label = ("● " if editor.modified else "") + f"Rehab Studio: {name}"
        if label != self._panel_label:  # a new label re-renders the whole panel: only when it changes
            self._panel_label = label
            self.gui.set_panel_label(label)
        title = f"{'● ' if editor.modified else ''}{session.task.name or name} – Rehab Studio"
        if title != self._title:
            self._title = title
            self.title.content = f'<span id="{TITLE_ID}" data-title="{_html_text(title)}" hidden></span>'

    def close(self) -> None:
        self.checks.stop()
        self.preview.stop()


def _html_text(text: str) -> str:
    import html

    return html.escape(text, quote=True)


def _run_javascript(source: str):
    from viser import _messages

    return _messages.RunJavascriptMessage(source=source)
