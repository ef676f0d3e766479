"""The Scene tab: the list of objects (click to select; the selection orange, objects with problems
red), duplicate and delete, the keyboard shortcuts, and the snapping settings."""

from __future__ import annotations

from typing import Any


class ScenePanel:
    def __init__(self, gui, session, guarded):
        self.gui, self.session, self._guarded = gui, session, guarded
        self.buttons: dict[str, Any] = {}
        self.problem_ids: set[str] = set()
        self.outliner = gui.add_folder("Objects")
        with gui.add_folder(None):
            dup = gui.add_button("Duplicate", icon="copy", hint="Ctrl+D")
            delete = gui.add_button("Delete", icon="trash", color="red", hint="Delete key")
        gui.add_markdown("Keys (with the 3-D view focused): **Ctrl+Z** undo, **Ctrl+Shift+Z** or **Ctrl+Y** "
                         "redo, **Ctrl+D** duplicate, **Delete** delete, **Esc** deselect, **Ctrl+S** save, "
                         "**Ctrl+K** all commands.")
        dup.on_click(lambda e: self._guarded(e.client, session.duplicate_selected))
        delete.on_click(lambda e: self._guarded(e.client, session.delete_selected))
        self._build_snapping()

    def _build_snapping(self) -> None:
        snap, session = self.session.snap, self.session
        with self.gui.add_folder("Snapping"):
            grid = self.gui.add_number("Grid [m]", snap.grid_m, min=0.0, max=1.0, step=0.01,
                                       hint="0 turns grid snapping off")
            angle = self.gui.add_number("Angle step [deg]", snap.angle_deg, min=0.0, max=90.0, step=1.0)
            surfaces = self.gui.add_checkbox("Onto table/floor/shelf", snap.to_surfaces)
        grid.on_update(lambda e: session.set_snap(grid_m=float(grid.value)))
        angle.on_update(lambda e: session.set_snap(angle_deg=float(angle.value)))
        surfaces.on_update(lambda e: session.set_snap(to_surfaces=bool(surfaces.value)))

    def refresh(self, change=None) -> None:
        """One button per object, in document order (kept when they stay, so a click is not lost)."""
        ids = self.session.task.object_ids()
        for object_id in list(self.buttons):
            if object_id not in ids:
                self.buttons.pop(object_id).remove()
        with self.outliner:
            for order, object_id in enumerate(ids):
                button = self.buttons.get(object_id)
                if button is None:
                    button = self.gui.add_button(object_id, order=order)
                    button.on_click(lambda e, oid=object_id: self._guarded(e.client, lambda: self.session.select(oid)))
                    self.buttons[object_id] = button
                elif button.order != order:  # each assignment is a message to every tab
                    button.order = order
        self.mark()

    def mark(self) -> None:
        for object_id, button in self.buttons.items():
            selected = object_id == self.session.selection
            colour = "orange" if selected else ("red" if object_id in self.problem_ids else "gray")
            if button.color != colour:
                button.color = colour
