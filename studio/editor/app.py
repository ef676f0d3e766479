"""The editor's page: viser GUI panels and the 3-D scene around one `EditorSession`.

Inputs sit in folders with an Apply button, not in viser forms: the page sends every GUI message
through one sender throttled to 50 ms that keeps only the newest message, and a form's "dirty"
message sent with the first keystroke can replace that keystroke's value update.

All GUI and scene handles are server-wide, so every browser tab shows the same task, selection and
checks; a change made in one tab is broadcast to all. Refused edits are shown next to the control
that caused them (the rule from `tasks`), and as a notification to the tab that made them.
"""

from __future__ import annotations

import base64
import math
import threading
import time
from typing import Any

import assets
import tasks
from tasks.editing import EditError

from studio.editor import snapping
from studio.editor.checks import CheckRunner
from studio.editor.labels import friendly_label
from studio.editor.scene_view import ObjectNode, RobotView, add_room, add_stance
from studio.editor.session import EditorSession

CATEGORY_TITLES = {"FCE": "FCE items", "ADL": "Daily-living items", "tool": "Tools (robot flange)",
                   "furniture": "Furniture"}
THUMBNAIL_PX = 96


def _rule_text(exc: Exception) -> str:
    return " ".join(str(exc).split())


def _param_label(spec: assets.ParamSpec) -> str:
    return friendly_label(spec.name, spec.unit or "")


def _param_hint(spec: assets.ParamSpec) -> str:
    parts = [f"{spec.name}: {spec.description}" if spec.description else spec.name]
    if spec.minimum is not None and spec.maximum is not None:
        parts.append(f"range {spec.minimum:g} to {spec.maximum:g} {spec.unit}".strip())
    parts.append(f"default {spec.default}")
    return "; ".join(parts)


def _step(spec: assets.ParamSpec) -> float:
    if isinstance(spec.default, int):
        return 1
    span = (spec.maximum - spec.minimum) if spec.minimum is not None and spec.maximum is not None else 1.0
    return 10 ** (math.floor(math.log10(span)) - 3) if span > 0 else 0.001


def thumbnail_html(item: assets.Asset) -> str:
    """An <img> of the item's thumbnail (the asset library renders it), or '' if it has none."""
    render = getattr(assets, "thumbnail", None)
    render = getattr(render, "thumbnail", render)  # the function, also when the submodule shadows it
    if not callable(render):
        return ""
    try:
        png = render(item, THUMBNAIL_PX)
    except (ValueError, RuntimeError, OSError):
        return ""
    data = base64.b64encode(png).decode("ascii")
    return (f'<img alt="{item.display_name}" src="data:image/png;base64,{data}" '
            f'width="{THUMBNAIL_PX}" height="{THUMBNAIL_PX}" style="display:block;margin:0 auto"/>')


class EditorApp:
    """Builds the page on `server` (a `viser.ViserServer`) for `session`."""

    def __init__(self, server, session: EditorSession):
        self.server, self.session = server, session
        self.gui, self.scene = server.gui, server.scene
        self.nodes: dict[str, ObjectNode] = {}
        self.problem_ids: set[str] = set()
        self.dragging = False
        self._inspector_handles: list = []
        self._inspector_inputs: dict[str, Any] = {}
        self._inspected: tuple[str, str] | None = None
        self._inspector_shown: dict[str, Any] = {}
        self._panel_label = ""
        self._last_report = None
        self._object_problems = None
        self._outliner_buttons: dict[str, Any] = {}
        self.preview = None
        self.checks = CheckRunner(self._show_checks)
        self._build_scene()
        self._build_gui()
        self._sync_all()
        session.listen(self._on_session)

    # ================================================================ scene

    def _build_scene(self) -> None:
        # Shadows cost several render passes; software WebGL (no GPU) becomes sluggish with them.
        self.scene.configure_default_lights(enabled=True, cast_shadow=False)
        add_room(self.scene)
        self.server.initial_camera.position = (-1.4, -2.4, 2.0)
        self.server.initial_camera.look_at = (0.5, 0.0, 0.6)
        self.robot = RobotView(self.scene)
        self.stance = add_stance(self.scene, self.session.task.data["patient"]["stance"])
        self.gizmo = self.scene.add_transform_controls("/gizmo", scale=0.45, visible=False, depth_test=False)
        self.gizmo.on_update(self._on_gizmo)

    def _on_click(self, object_id: str, event) -> None:
        with self.session.lock:
            if object_id in self.session.task.object_ids():
                self.session.select(object_id)

    def _on_gizmo(self, event) -> None:
        object_id = self.session.selection
        if object_id is None or object_id not in self.nodes:
            return
        pose = {"pos": list(self.gizmo.position), "quat": list(self.gizmo.wxyz)}
        if event.phase == "start":
            self.dragging = True
        elif event.phase == "update":
            self.nodes[object_id].set_pose(pose)  # live feedback only; the document moves on release
        else:
            self.dragging = False
            self._guarded(event.client, lambda: self.session.move(object_id, pose["pos"], pose["quat"], snap=True))
            self._place_gizmo()

    def _place_gizmo(self) -> None:
        object_id = self.session.selection
        if object_id is None or object_id not in self.session.task.object_ids():
            self.gizmo.visible = False
            return
        if not self.dragging:
            pose = self.session.task.object(object_id)["pose"]
            self.gizmo.position = tuple(pose["pos"])
            self.gizmo.wxyz = tuple(pose["quat"])
        self.gizmo.visible = True

    def _sync_objects(self, object_ids=None) -> None:
        """Bring the object nodes in line with the document (all of them, or `object_ids`)."""
        task = self.session.task
        present = {obj["id"]: obj for obj in task.objects}
        wanted = set(present) | set(self.nodes) if object_ids is None else set(object_ids)
        for object_id in sorted(wanted):
            obj = present.get(object_id)
            node = self.nodes.get(object_id)
            if obj is None:
                if node is not None:
                    node.remove()
                    del self.nodes[object_id]
                continue
            params = task.object_params(object_id)
            key = (obj["asset"], _json_key(params))
            if node is not None and node.key != key:
                if node.same_geometry(key):
                    node.key = key
                else:
                    node.remove()
                    node = None
            if node is None:
                self.nodes[object_id] = ObjectNode(self.scene, object_id, obj["asset"], params, obj["pose"],
                                                   self._on_click)
            else:
                node.set_pose(obj["pose"])
        self._colour_objects()

    def _colour_objects(self) -> None:
        for object_id, node in self.nodes.items():
            if object_id == self.session.selection:
                node.set_state("selected")
            elif object_id in self.problem_ids:
                node.set_state("problem")
            else:
                node.set_state("normal")

    def _sync_all(self) -> None:
        with self.server.atomic():
            self._sync_objects()
            self.robot.show(self.session.task.data["robot"])
            self._sync_stance()
            self._rebuild_outliner()
            self._rebuild_inspector()
            self._rebuild_goals()
            self._refresh_difficulty()
            self._refresh_status()
            self._place_gizmo()
        self.checks.request(self.session.task, self.session.editor.counter)

    def _sync_stance(self) -> None:
        pose = self.session.task.data["patient"]["stance"]
        self.stance.position, self.stance.wxyz = tuple(pose["pos"]), tuple(pose["quat"])
        self._refresh_people()

    # ================================================================ reacting to changes

    def _on_session(self, kind: str, detail) -> None:
        with self.server.atomic():
            if kind == "task":
                if self.preview is not None:
                    self.preview.on_edit()
                self._on_task_change(detail)
            elif kind == "selection":
                self._colour_objects()
                self._mark_outliner()
                self._rebuild_inspector()
                self._place_gizmo()
            elif kind == "autosave":
                self.autosave_info.content = (f"Autosaved {time.strftime('%H:%M:%S')} to "
                                              f"`{detail.relative_to(self.session.folder.root)}`")
            elif kind == "autosave_prompt":
                self.restore_prompt.visible = self.session.pending_autosave is not None
            elif kind == "file":
                self.file_name.value = (self.session.file_name or "")[:-5] if self.session.file_name else ""
                self._refresh_files()
            self._refresh_status()

    def _on_task_change(self, change) -> None:
        sections = change.sections
        if "*" in sections:
            self._sync_objects()
            self.robot.show(self.session.task.data["robot"])
            self._sync_stance()
            self._rebuild_outliner()
            self._rebuild_inspector()
            self._rebuild_goals()
            self._refresh_difficulty()
        else:
            if "objects" in sections or "difficulty" in sections:
                self._sync_objects(change.object_ids or None)
                if change.kind != "do" or "add" in change.label or "remove" in change.label \
                        or "rename" in change.label:
                    self._rebuild_outliner()
                if self.session.selection in change.object_ids:
                    self._rebuild_inspector()
            if "robot" in sections:
                self.robot.show(self.session.task.data["robot"])
                self._refresh_people()
            if "patient" in sections:
                self._sync_stance()
            if "goals" in sections or "objects" in sections:
                self._rebuild_goals()
            if "difficulty" in sections:
                self._refresh_difficulty()
        self._place_gizmo()
        self.checks.request(self.session.task, self.session.editor.counter)

    def _guarded(self, client, action) -> Any:
        """Run an edit; a refusal is shown to the tab that asked (notification) and returned."""
        try:
            return action()
        except (EditError, ValueError, OSError) as exc:
            message = _rule_text(exc)
            if client is not None:
                client.add_notification("Not changed", message, color="red", auto_close_seconds=6.0)
            return exc

    # ================================================================ GUI

    def _build_gui(self) -> None:
        self.gui.configure_theme(control_width="large", show_share_button=False)
        self.gui.set_panel_label("Rehab Studio editor")
        self.status = self.gui.add_markdown("")
        self._build_restore_prompt()
        self.check_summary = self.gui.add_markdown("")
        with self.gui.add_folder(None):
            self.undo_button = self.gui.add_button("Undo", icon="arrow-back-up", hint="Ctrl+Z")
            self.redo_button = self.gui.add_button("Redo", icon="arrow-forward-up", hint="Ctrl+Shift+Z")
        self.undo_button.on_click(lambda e: self._guarded(e.client, self.session.undo))
        self.redo_button.on_click(lambda e: self._guarded(e.client, self.session.redo))
        tabs = self.gui.add_tab_group()
        with tabs.add_tab("Library", icon="box"):
            self._build_templates()
            self._build_palette()
        with tabs.add_tab("Scene", icon="list"):
            self._build_outliner()
            self._build_snapping()
        with tabs.add_tab("Object", icon="adjustments"):
            self.inspector = self.gui.add_folder(None)
        with tabs.add_tab("Task", icon="target"):
            self._build_task_panels()
        with tabs.add_tab("Checks", icon="alert-triangle"):
            self.check_details = self.gui.add_markdown("Checking...")
        with tabs.add_tab("Preview", icon="player-play"):
            self._build_preview()
        with tabs.add_tab("Files", icon="file"):
            self._build_files()
        self._build_shortcuts()

    def _build_restore_prompt(self) -> None:
        """Shown at the top when the editor starts and an autosave is newer than the saved file."""
        pending = self.session.pending_autosave
        with self.gui.add_folder("Unsaved work found", visible=pending is not None) as self.restore_prompt:
            when = time.strftime("%Y-%m-%d %H:%M", time.localtime(pending.stat().st_mtime)) if pending else ""
            self.restore_text = self.gui.add_markdown(
                f"An autosave from **{when}** is newer than the saved file "
                f"(`{self.session.file_name or 'untitled'}`). Restore it, or keep the saved file?")
            restore = self.gui.add_button("Restore autosave", icon="history", color="orange")
            discard = self.gui.add_button("Keep saved file", color="gray", hint="the autosave is deleted")
        restore.on_click(lambda e: self._guarded(e.client, self.session.restore_autosave))
        discard.on_click(lambda e: self._guarded(e.client, self.session.discard_autosave))

    # ---------------------------------------------------------------- library

    def _build_templates(self) -> None:
        with self.gui.add_folder("Start from a template"):
            names = list(tasks.templates.names())
            first = "painting_wall" if "painting_wall" in names else names[0]
            self.template_choice = self.gui.add_dropdown("Template", names, initial_value=first)
            button = self.gui.add_button("Use template", hint="Replaces the scene (undo brings it back)")
        button.on_click(lambda e: self._guarded(
            e.client, lambda: self.session.apply_template(self.template_choice.value)))

    def _build_palette(self) -> None:
        by_category: dict[str, list[assets.Asset]] = {}
        for item in assets.all_assets():
            by_category.setdefault(item.category, []).append(item)
        for category in assets.CATEGORIES:
            items = by_category.get(category, [])
            if not items:
                continue
            with self.gui.add_folder(CATEGORY_TITLES.get(category, category)):
                for item in items:
                    html = thumbnail_html(item)
                    if html:
                        self.gui.add_html(html)
                    button = self.gui.add_button(f"Add {item.display_name}", hint=item.description or None)
                    button.on_click(lambda e, asset_id=item.id: self._guarded(
                        e.client, lambda: self.session.add_from_palette(asset_id)))

    # ---------------------------------------------------------------- outliner and snapping

    def _build_outliner(self) -> None:
        self.outliner = self.gui.add_folder("Objects")
        with self.gui.add_folder(None):
            dup = self.gui.add_button("Duplicate", icon="copy", hint="Ctrl+D")
            delete = self.gui.add_button("Delete", icon="trash", color="red", hint="Delete key")
        self.gui.add_markdown("Keys (with the 3-D view focused): **Ctrl+Z** undo, **Ctrl+Shift+Z** or **Ctrl+Y** "
                              "redo, **Ctrl+D** duplicate, **Delete** delete, **Esc** deselect, **Ctrl+S** save, "
                              "**Ctrl+K** all commands.")
        dup.on_click(lambda e: self._guarded(e.client, self.session.duplicate_selected))
        delete.on_click(lambda e: self._guarded(e.client, self.session.delete_selected))

    def _rebuild_outliner(self) -> None:
        ids = self.session.task.object_ids()
        for object_id in list(self._outliner_buttons):
            if object_id not in ids:
                self._outliner_buttons.pop(object_id).remove()
        with self.outliner:
            for order, object_id in enumerate(ids):
                button = self._outliner_buttons.get(object_id)
                if button is None:
                    button = self.gui.add_button(object_id, order=order)
                    button.on_click(lambda e, oid=object_id: self._guarded(e.client, lambda: self.session.select(oid)))
                    self._outliner_buttons[object_id] = button
                else:
                    button.order = order
        self._mark_outliner()

    def _mark_outliner(self) -> None:
        for object_id, button in self._outliner_buttons.items():
            selected = object_id == self.session.selection
            problem = object_id in self.problem_ids
            colour = "orange" if selected else ("red" if problem else "gray")
            if button.color != colour:
                button.color = colour

    def _build_snapping(self) -> None:
        snap = self.session.snap
        with self.gui.add_folder("Snapping"):
            grid = self.gui.add_number("Grid [m]", snap.grid_m, min=0.0, max=1.0, step=0.01,
                                       hint="0 turns grid snapping off")
            angle = self.gui.add_number("Angle step [deg]", snap.angle_deg, min=0.0, max=90.0, step=1.0)
            surfaces = self.gui.add_checkbox("Onto table/floor/shelf", snap.to_surfaces)
        grid.on_update(lambda e: self.session.set_snap(grid_m=float(grid.value)))
        angle.on_update(lambda e: self.session.set_snap(angle_deg=float(angle.value)))
        surfaces.on_update(lambda e: self.session.set_snap(to_surfaces=bool(surfaces.value)))

    # ---------------------------------------------------------------- inspector

    def _rebuild_inspector(self) -> None:
        """Show the selected object's pose and parameters: rebuilt when another object (or asset) is
        selected, otherwise only the values are updated in place (keeps the fields a tab is using)."""
        object_id = self.session.selection
        present = object_id is not None and object_id in self.session.task.object_ids()
        key = (object_id, self.session.task.object(object_id)["asset"]) if present else None
        if key is not None and key == self._inspected:
            self._refresh_inspector_values()
            return
        for handle in self._inspector_handles:
            handle.remove()
        self._inspector_handles, self._inspector_inputs, self._inspected = [], {}, key
        self._inspector_shown: dict[str, Any] = {}
        with self.inspector:
            if key is None:
                self._inspector_handles.append(self.gui.add_markdown(
                    "Select an object: click it in the scene or in the **Scene** tab's list."))
                return
            item = assets.get(key[1])
            self._inspector_handles.append(self.gui.add_markdown(
                f"**{object_id}**: {item.display_name} ({item.category})"))
            self._object_problems = self.gui.add_markdown("", visible=False)
            self._inspector_handles.append(self._object_problems)
            self._show_object_problems()
            self._inspector_handles += self._pose_form(object_id)
            self._inspector_handles += self._param_form(object_id, item)
        self._refresh_inspector_values()

    def _show_object_problems(self) -> None:
        """The last check's findings about the inspected object, at the top of its inspector."""
        handle = self._object_problems
        if handle is None or handle not in self._inspector_handles or self._last_report is None:
            return
        lines = self._last_report.object_problems(self.session.task, self._inspected[0])
        handle.content = "\n".join(f"- ⚠ {line}" for line in lines)
        handle.visible = bool(lines)

    def _inspector_values(self) -> dict[str, Any]:
        object_id, asset_id = self._inspected
        obj = self.session.task.object(object_id)
        values = {f"pos{i}": round(float(v), 4) for i, v in enumerate(obj["pose"]["pos"])}
        values["yaw"] = round(math.degrees(snapping.yaw_of(obj["pose"]["quat"])), 2)
        values.update({f"param:{k}": v for k, v in assets.get(asset_id).resolve(obj["params"]).items()})
        return values

    def _refresh_inspector_values(self, force: bool = False) -> None:
        """Show the document's values in the fields whose value changed in the document since the
        last refresh (or all, with `force`): a field someone is typing into is left alone unless
        its own value changed."""
        values = self._inspector_values()
        for name, value in values.items():
            handle = self._inspector_inputs.get(name)
            if handle is not None and (force or self._inspector_shown.get(name) != value):
                handle.value = value
        self._inspector_shown = values

    def _pose_form(self, object_id: str) -> list:
        inputs = self._inspector_inputs
        with self.gui.add_folder("Position") as form:
            for i, axis in enumerate("xyz"):
                inputs[f"pos{i}"] = self.gui.add_number(f"{axis} [m]", 0.0, step=0.001)
            inputs["yaw"] = self.gui.add_number("yaw [deg]", 0.0, step=0.1)
            apply = self.gui.add_button("Apply position")

        def commit(client) -> None:
            half = math.radians(float(inputs["yaw"].value)) / 2
            quat = (math.cos(half), 0.0, 0.0, math.sin(half))
            pos = [float(inputs[f"pos{i}"].value) for i in range(3)]
            self._guarded(client, lambda: self.session.move(object_id, pos, quat, snap=False))

        apply.on_click(lambda e: commit(e.client))
        return [form]

    def _param_form(self, object_id: str, item: assets.Asset) -> list:
        inputs = {}
        with self.gui.add_folder("Parameters") as form:
            for spec in item.params:
                label, hint = _param_label(spec), _param_hint(spec)
                if spec.choices is not None:
                    handle = self.gui.add_dropdown(label, spec.choices, initial_value=spec.default, hint=hint)
                elif isinstance(spec.default, bool):
                    handle = self.gui.add_checkbox(label, bool(spec.default), hint=hint)
                else:
                    # No min/max on the widget: the browser would clamp silently; the task's rule refuses.
                    handle = self.gui.add_number(label, spec.default, step=_step(spec), hint=hint)
                inputs[spec.name] = self._inspector_inputs[f"param:{spec.name}"] = handle
            apply = self.gui.add_button("Apply parameters")
            defaults = self.gui.add_button("Reset to defaults", color="gray")
        error = self.gui.add_markdown("", visible=False)

        def commit(client) -> None:
            specs = item.param_specs()
            wanted = {name: _typed(specs[name], handle.value) for name, handle in inputs.items()}
            result = self._guarded(client, lambda: self.session.set_params(object_id, wanted))
            with self.session.lock:
                if error not in self._inspector_handles:
                    return  # the inspector shows another object by now
                if isinstance(result, Exception):
                    error.content = f"**Refused:** `{_rule_text(result)}`"
                    error.visible = True
                    self._refresh_inspector_values(force=True)  # back to the stored values
                else:
                    error.visible = False

        apply.on_click(lambda e: commit(e.client))
        defaults.on_click(lambda e: self._guarded(e.client, lambda: self.session.reset_params(object_id)))
        return [form, error]

    # ---------------------------------------------------------------- goals, difficulty, metadata

    def _build_task_panels(self) -> None:
        meta = self.session.task.data["metadata"]
        with self.gui.add_folder("Task"):
            self.task_name = self.gui.add_text("Name", meta["name"])
            self.task_purpose = self.gui.add_dropdown("Purpose", ("FCE", "ADL", "gait"), initial_value=meta["purpose"])
            apply = self.gui.add_button("Apply")
        apply.on_click(lambda e: self._guarded(e.client, lambda: self.session.editor.set_metadata(
            name=self.task_name.value, purpose=self.task_purpose.value)))
        self._build_people_panel()
        from studio.editor.goal_panel import GoalPanel

        self.goals = GoalPanel(self.gui, self.session, self._guarded)
        with self.gui.add_folder("Difficulty"):
            self.level_choice = self.gui.add_dropdown("Active level", ("default",))
            self.level_choice.on_update(self._on_level_choice)
            self.level_name = self.gui.add_text("New level", "harder")
            add_level = self.gui.add_button("Add level")
            store = self.gui.add_button("Store selected object's parameters in active level")
            self.level_info = self.gui.add_markdown("")
        add_level.on_click(lambda e: self._guarded(e.client, lambda: self.session.editor.set_difficulty(
            self.level_name.value.strip(), {}, activate=True)))
        store.on_click(lambda e: self._guarded(e.client, self._store_level_overrides))

    def _build_people_panel(self) -> None:
        """Where the patient stands (and which side is affected) and where the robot is mounted."""
        with self.gui.add_folder("Patient and robot", expand_by_default=False):
            p = self._people = {
                "stance x": self.gui.add_number("stance x [m]", 0.0, step=0.01),
                "stance y": self.gui.add_number("stance y [m]", 0.0, step=0.01),
                "stance yaw": self.gui.add_number("stance yaw [deg]", 0.0, step=1.0),
                "side": self.gui.add_dropdown("Affected side", ("none", "left", "right")),
                "hand": self.gui.add_dropdown("Handedness", ("right", "left")),
            }
            patient = self.gui.add_button("Apply patient")
            p.update({"base x": self.gui.add_number("base x [m]", 0.0, step=0.01),
                      "base y": self.gui.add_number("base y [m]", 0.0, step=0.01),
                      "base z": self.gui.add_number("base z [m]", 0.0, step=0.01,
                                                    hint="mounting height; above 1 cm a pedestal carries it"),
                      "base yaw": self.gui.add_number("base yaw [deg]", 0.0, step=1.0)})
            robot = self.gui.add_button("Apply robot base")

        def yaw_quat(deg):
            half = math.radians(float(deg)) / 2
            return (math.cos(half), 0.0, 0.0, math.sin(half))

        patient.on_click(lambda e: self._guarded(e.client, lambda: self.session.editor.set_patient(
            stance=((float(p["stance x"].value), float(p["stance y"].value), 0.0), yaw_quat(p["stance yaw"].value)),
            affected_side=p["side"].value, handedness=p["hand"].value)))
        robot.on_click(lambda e: self._guarded(e.client, lambda: self.session.editor.set_robot_base(
            (float(p["base x"].value), float(p["base y"].value), float(p["base z"].value)),
            yaw_quat(p["base yaw"].value))))

    def _refresh_people(self) -> None:
        data = self.session.task.data
        stance, base = data["patient"]["stance"], data["robot"]["base"]
        values = {"stance x": round(stance["pos"][0], 4), "stance y": round(stance["pos"][1], 4),
                  "stance yaw": round(math.degrees(snapping.yaw_of(stance["quat"])), 2),
                  "side": data["patient"]["affected_side"], "hand": data["patient"]["handedness"],
                  "base x": round(base["pos"][0], 4), "base y": round(base["pos"][1], 4),
                  "base z": round(base["pos"][2], 4), "base yaw": round(math.degrees(snapping.yaw_of(base["quat"])), 2)}
        for name, value in values.items():
            if self._people[name].value != value:
                self._people[name].value = value

    def _on_level_choice(self, event) -> None:
        if event.client is None:
            return  # the server set it (showing the document's level), not a therapist
        level = self.level_choice.value
        if level != self.session.task.data["difficulty"]["active"]:
            self._guarded(event.client, lambda: self.session.editor.set_active_difficulty(level))

    def _store_level_overrides(self) -> None:
        object_id = self.session.selection
        if object_id is None:
            raise EditError("difficulty", "select an object first")
        difficulty = self.session.task.data["difficulty"]
        overrides = dict(difficulty["levels"][difficulty["active"]]["overrides"])
        overrides[object_id] = dict(self.session.task.object(object_id)["params"])
        self.session.editor.set_difficulty(difficulty["active"], overrides)

    def _refresh_difficulty(self) -> None:
        difficulty = self.session.task.data["difficulty"]
        levels = tuple(difficulty["levels"])
        if tuple(self.level_choice.options) != levels:
            self.level_choice.options = levels
        if self.level_choice.value != difficulty["active"]:
            self.level_choice.value = difficulty["active"]
        lines = []
        for name, level in difficulty["levels"].items():
            overrides = "; ".join(f"{oid}: " + ", ".join(f"{k}={v}" for k, v in params.items())
                                  for oid, params in level["overrides"].items()) or "no overrides"
            lines.append(f"- **{name}**{' (active)' if name == difficulty['active'] else ''}: {overrides}")
        self.level_info.content = "\n".join(lines)
        meta = self.session.task.data["metadata"]
        if self.task_name.value != meta["name"]:
            self.task_name.value = meta["name"]
        if self.task_purpose.value != meta["purpose"]:
            self.task_purpose.value = meta["purpose"]

    def _rebuild_goals(self) -> None:
        self.goals.refresh()

    # ---------------------------------------------------------------- checks

    def _show_checks(self, report) -> None:
        """Called from the check thread with a `checks.CheckReport`."""
        with self.session.lock, self.server.atomic():
            if report.counter != self.session.editor.counter and report.counter >= 0:
                return  # stale: a newer request is on its way
            self.problem_ids = report.problem_ids
            self._last_report = report
            self._show_object_problems()
            self._colour_objects()
            self._mark_outliner()
            self.check_summary.content = report.summary_markdown()
            self.check_details.content = report.details_markdown()
            report.show_in_scene(self.scene)

    # ---------------------------------------------------------------- preview

    def _build_preview(self) -> None:
        from studio.editor.preview import PreviewPanel

        self.preview = PreviewPanel(self.server, self.session, self.nodes_visible)

    def nodes_visible(self, visible: bool) -> None:
        for node in self.nodes.values():
            node.frame.visible = visible
        if self.robot.view is not None:
            self.robot.view.set_visible(visible)
        self.gizmo.visible = visible and self.session.selection is not None

    # ---------------------------------------------------------------- files

    def _build_files(self) -> None:
        with self.gui.add_folder("Save"):
            current = (self.session.file_name or "")[:-5] if self.session.file_name else ""
            self.file_name = self.gui.add_text("File name", current, hint="saved as NAME.json in the task folder")
            save = self.gui.add_button("Save", icon="device-floppy", hint="Ctrl+S")
            download = self.gui.add_button("Download", icon="download")
        save.on_click(lambda e: self._save(e.client))
        download.on_click(lambda e: self._download(e.client))
        with self.gui.add_folder("Open"):
            self.open_choice = self.gui.add_dropdown("Task file", ("",))
            open_button = self.gui.add_button("Open")
            upload = self.gui.add_upload_button("Upload a task file", mime_type="application/json")
            new = self.gui.add_button("New empty task", color="gray")
        open_button.on_click(lambda e: self._guarded(e.client, lambda: self.session.load(self.open_choice.value)))
        upload.on_upload(lambda e: self._guarded(e.client, lambda: self.session.upload(
            upload.value.name, upload.value.content)))
        new.on_click(lambda e: self._guarded(e.client, self.session.new_empty))
        self.folder_info = self.gui.add_markdown(f"Task folder: `{self.session.folder.root}`")
        self.autosave_info = self.gui.add_markdown("")
        self._refresh_files()

    def _refresh_files(self) -> None:
        names = tuple(n[:-5] for n in self.session.folder.names()) or ("",)
        if tuple(self.open_choice.options) != names:
            self.open_choice.options = names

    def _save(self, client) -> None:
        name = self.file_name.value.strip()
        result = self._guarded(client, lambda: self.session.save(name))
        if not isinstance(result, Exception) and client is not None:
            client.add_notification("Saved", str(result), color="green", auto_close_seconds=3.0)

    def _download(self, client) -> None:
        name, content = self.session.download()
        if client is not None:
            client.send_file_download(name, content)

    # ---------------------------------------------------------------- status and shortcuts

    def _refresh_status(self) -> None:
        editor = self.session.editor
        name = self.session.file_name or "untitled"
        on_disk = self.session.file_name is not None and self.session.folder.path(self.session.file_name).exists()
        modified = "**● unsaved changes**" if editor.modified else ("saved" if on_disk else "not saved yet")
        selection = f" · selected **{self.session.selection}**" if self.session.selection else ""
        self.status.content = (f"**{name}** · {modified} · {len(self.session.task.objects)} objects{selection}")
        self.undo_button.disabled = not editor.can_undo
        self.redo_button.disabled = not editor.can_redo
        self.undo_button.label = f"Undo {editor.undo_label()}" if editor.can_undo else "Undo"
        self.redo_button.label = f"Redo {editor.redo_label()}" if editor.can_redo else "Redo"
        label = ("● " if editor.modified else "") + f"Rehab Studio: {name}"
        if label != self._panel_label:  # a new label re-renders the whole panel: only when it changes
            self._panel_label = label
            self.gui.set_panel_label(label)

    def _build_shortcuts(self) -> None:
        bindings = [
            ("Undo", "Z", "cmd/ctrl", self.session.undo),
            ("Redo", "Z", "cmd/ctrl+shift", self.session.redo),
            ("Redo (Y)", "Y", "cmd/ctrl", self.session.redo),
            ("Duplicate selected", "D", "cmd/ctrl", self.session.duplicate_selected),
            ("Delete selected", "delete", None, self.session.delete_selected),
            ("Deselect", "escape", None, lambda: self.session.select(None)),
        ]
        for label, key, modifier, action in bindings:
            command = self.gui.add_command(label, hotkey=key, modifier=modifier)
            command.on_trigger(lambda e, act=action: self._guarded(e.client, act))
        save = self.gui.add_command("Save", hotkey="S", modifier="cmd/ctrl")
        save.on_trigger(lambda e: self._save(e.client))

    def close(self) -> None:
        self.checks.stop()
        if self.preview is not None:
            self.preview.stop()


def _typed(spec: assets.ParamSpec, value):
    """A widget value as the parameter's type (whole numbers stay ints)."""
    if spec.choices is not None or isinstance(spec.default, bool):
        return value
    if isinstance(spec.default, int) and float(value).is_integer():
        return int(value)
    return float(value)


def _json_key(params: dict) -> str:
    import json

    return json.dumps(params, sort_keys=True)
