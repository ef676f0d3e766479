"""The Object tab: the inspector of the selected object, its position (yaw in degrees) and its
library parameters (angles in degrees), showing the values of the active difficulty level and
marking the ones that level overrides. A refusal is shown under the form with the field's label.

The inspector is rebuilt only when another object (or asset) is selected; otherwise only the values
that changed in the document are written back, so a field someone is typing into is left alone.
"""

from __future__ import annotations

import math
from typing import Any

import assets
from studio.editor import snapping
from studio.editor.fields import (FieldError, NumberField, check_angle_range, is_angle, param_hint,
                                  param_label, refusal, shown, stored)
from studio.editor.spec_view import spec_of

EMPTY_TEXT = "Select an object: click it in the scene or in the **Scene** tab's list."


class ObjectPanel:
    def __init__(self, gui, session, guarded):
        self.gui, self.session, self._guarded = gui, session, guarded
        self.folder = gui.add_folder(None)
        self.handles: list = []
        self.inputs: dict[str, Any] = {}
        self.inspected: tuple[str, str] | None = None
        self._shown: dict[str, Any] = {}
        self.problems = None  # markdown: the last check's findings about this object
        self.overrides_note = None
        self.error = None
        self.report = None  # the last checks.CheckReport

    def refresh(self, change=None) -> None:
        object_id = self.session.selection
        present = object_id is not None and object_id in self.session.task.object_ids()
        key = (object_id, self.session.task.object(object_id)["asset"]) if present else None
        if key is not None and key == self.inspected:
            self.refresh_values()
            return
        for handle in self.handles:
            handle.remove()
        self.handles, self.inputs, self.inspected, self._shown = [], {}, key, {}
        self.problems = self.overrides_note = self.error = None
        with self.folder:
            if key is None:
                self.handles.append(self.gui.add_markdown(EMPTY_TEXT))
                return
            item = assets.get(key[1])
            self.handles.append(self.gui.add_markdown(f"**{object_id}**: {item.display_name} ({item.category})"))
            self.problems = self.gui.add_markdown("", visible=False)
            self.handles.append(self.problems)
            self.show_problems()
            self.handles += self._pose_form(object_id)
            self.handles += self._param_form(object_id, item)
        self.refresh_values()

    def show_problems(self, report=None) -> None:
        """The last check's findings about the inspected object, at the top of its inspector."""
        self.report = report if report is not None else self.report
        if self.problems is None or self.report is None:
            return
        lines = self.report.object_problems(self.session.task, self.inspected[0])
        self.problems.content = "\n".join(f"- ⚠ {line}" for line in lines)
        self.problems.visible = bool(lines)

    # -- values ----------------------------------------------------------------------------------

    def _values(self) -> dict[str, Any]:
        object_id, asset_id = self.inspected
        task = self.session.task
        obj = task.object(object_id)
        values = {f"pos{i}": round(float(v), 4) for i, v in enumerate(obj["pose"]["pos"])}
        values["yaw"] = round(math.degrees(snapping.yaw_of(obj["pose"]["quat"])), 2)
        item = assets.get(asset_id)
        specs = item.param_specs()
        resolved = item.resolve(task.object_params(object_id))  # the active level's values on top
        values.update({f"param:{k}": shown(specs[k], v) for k, v in resolved.items() if k in specs})
        return values

    def refresh_values(self, force: bool = False) -> None:
        """Show the document's values in the fields whose value changed in the document since the
        last refresh (or all, with `force`)."""
        if self.inspected is None or self.inspected[0] not in self.session.task.object_ids():
            return
        values = self._values()
        for name, value in values.items():
            handle = self.inputs.get(name)
            if handle is not None and (force or self._shown.get(name) != value):
                handle.value = value
        self._shown = values
        self._show_overrides()

    def _show_overrides(self) -> None:
        if self.overrides_note is None:
            return
        task = self.session.task
        object_id, asset_id = self.inspected
        names = list(task.active_overrides().get(object_id, {}))
        specs = assets.get(asset_id).param_specs()
        if names:
            level = spec_of(task).difficulty.active
            labels = ", ".join(param_label(specs[n]) if n in specs else n for n in names)
            self.overrides_note.content = (f"Difficulty level **{level}** sets: {labels}. "
                                           "The values shown are that level's; applying changes them there.")
        self.overrides_note.visible = bool(names)

    # -- forms -----------------------------------------------------------------------------------

    def _pose_form(self, object_id: str) -> list:
        with self.gui.add_folder("Position") as form:
            for i, axis in enumerate("xyz"):
                self.inputs[f"pos{i}"] = NumberField(self.gui, f"{axis} [m]")
            self.inputs["yaw"] = NumberField(self.gui, "yaw [deg]", hint="turn about the vertical axis")
            apply = self.gui.add_button("Apply position")
        apply.on_click(lambda e: self.apply_position(e.client))
        return [form]

    def apply_position(self, client=None):
        """Move the inspected object to the form's position and yaw; returns the refusal, if any."""
        object_id = self.inspected[0]
        return self._commit(client, lambda: self._move(object_id))

    def apply_params(self, client=None):
        """Store the form's parameters (one undo step); returns the refusal, if any."""
        object_id, asset_id = self.inspected
        return self._commit(client, lambda: self.session.set_params(object_id, self.param_values(assets.get(asset_id))))

    def _move(self, object_id: str) -> None:
        half = math.radians(self.inputs["yaw"].value) / 2
        pos = [self.inputs[f"pos{i}"].value for i in range(3)]
        self.session.move(object_id, pos, (math.cos(half), 0.0, 0.0, math.sin(half)), snap=False)

    def _param_form(self, object_id: str, item: assets.Asset) -> list:
        with self.gui.add_folder("Parameters") as form:
            self.overrides_note = self.gui.add_markdown("", visible=False)
            for spec in item.params:
                label, hint = param_label(spec), param_hint(spec)
                if spec.choices is not None:
                    handle = self.gui.add_dropdown(label, spec.choices, initial_value=spec.default, hint=hint)
                elif isinstance(spec.default, bool):
                    handle = self.gui.add_checkbox(label, bool(spec.default), hint=hint)
                else:
                    # text, not a number widget: the page neither clamps nor blanks; the task's rule refuses
                    handle = NumberField(self.gui, label, shown(spec, spec.default),
                                         integer=isinstance(spec.default, int), hint=hint)
                self.inputs[f"param:{spec.name}"] = handle
            apply = self.gui.add_button("Apply parameters")
            defaults = self.gui.add_button("Reset to defaults", color="gray")
        self.error = self.gui.add_markdown("", visible=False)
        apply.on_click(lambda e: self.apply_params(e.client))
        defaults.on_click(lambda e: self._commit(e.client, lambda: self.session.reset_params(object_id)))
        return [form, self.error]

    def param_values(self, item: assets.Asset) -> dict[str, Any]:
        """The parameters as the form shows them, in the document's units (refused: EditError). A
        field still showing the document's value gives the document's value exactly (an angle shown
        in rounded degrees does not come back as a slightly different radian)."""
        current = item.resolve(self.session.task.object_params(self.inspected[0]))
        values = {}
        for spec in item.params:
            key = f"param:{spec.name}"
            value = self.inputs[key].value
            if spec.name in current and self._shown.get(key) == value:
                values[spec.name] = current[spec.name]
                continue
            if is_angle(spec):
                check_angle_range(spec, value)
            values[spec.name] = stored(spec, value)
        return values

    def _commit(self, client, action) -> Any:
        """Run a form's edit; a refusal is shown under the form (in words) and the fields go back
        to the stored values, except the one that was refused."""
        error = self.error
        result = self._guarded(client, action)
        with self.session.lock:
            if error is None or error is not self.error:
                return result  # the inspector shows another object by now
            if isinstance(result, Exception):
                error.content = f"**Refused:** {refusal(result, self.session.task)}"
                error.visible = True
                if not isinstance(result, FieldError):  # what was typed stays, to be corrected
                    self.refresh_values(force=True)  # back to the stored values
            else:
                error.visible = False
        return result

