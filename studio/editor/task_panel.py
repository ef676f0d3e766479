"""The Task tab: name and purpose, where the patient stands and the robot is mounted, the goals
(`GoalPanel`) and the difficulty levels."""

from __future__ import annotations

import math

from tasks.editing import EditError

from studio.editor import snapping
from studio.editor.fields import NumberField
from studio.editor.goal_panel import GoalPanel
from studio.editor.spec_view import spec_of


def yaw_quat(degrees: float) -> tuple[float, float, float, float]:
    half = math.radians(float(degrees)) / 2
    return (math.cos(half), 0.0, 0.0, math.sin(half))


class TaskPanel:
    def __init__(self, gui, session, guarded):
        self.gui, self.session, self._guarded = gui, session, guarded
        meta = spec_of(session.task).metadata
        with gui.add_folder("Task"):
            self.task_name = gui.add_text("Name", meta.name)
            self.task_purpose = gui.add_dropdown("Purpose", ("FCE", "ADL", "gait"), initial_value=meta.purpose)
            apply = gui.add_button("Apply")
        apply.on_click(lambda e: self._guarded(e.client, self.apply_metadata))
        self._build_people()
        self.goals = GoalPanel(gui, session, guarded)
        self._build_difficulty()

    def apply_metadata(self) -> None:
        with self.session.lock:
            self.session.editor.set_metadata(name=self.task_name.value, purpose=self.task_purpose.value)

    # -- patient and robot -----------------------------------------------------------------------

    def _build_people(self) -> None:
        """Where the patient stands (and which side is affected) and where the robot is mounted."""
        gui = self.gui
        with gui.add_folder("Patient and robot", expand_by_default=False):
            p = self.people = {
                "stance x": NumberField(gui, "stance x [m]"),
                "stance y": NumberField(gui, "stance y [m]"),
                "stance yaw": NumberField(gui, "stance yaw [deg]"),
                "side": gui.add_dropdown("Affected side", ("none", "left", "right")),
                "hand": gui.add_dropdown("Handedness", ("right", "left")),
            }
            patient = gui.add_button("Apply patient")
            p.update({"base x": NumberField(gui, "base x [m]"),
                      "base y": NumberField(gui, "base y [m]"),
                      "base z": NumberField(gui, "base z [m]", hint="mounting height; above 1 cm a pedestal carries it"),
                      "base yaw": NumberField(gui, "base yaw [deg]")})
            robot = gui.add_button("Apply robot base")
        patient.on_click(lambda e: self._guarded(e.client, self.apply_patient))
        robot.on_click(lambda e: self._guarded(e.client, self.apply_robot_base))

    def apply_patient(self) -> None:
        p = self.people
        with self.session.lock:
            self.session.editor.set_patient(
                stance=((p["stance x"].value, p["stance y"].value, 0.0), yaw_quat(p["stance yaw"].value)),
                affected_side=p["side"].value, handedness=p["hand"].value)

    def apply_robot_base(self) -> None:
        p = self.people
        with self.session.lock:
            self.session.editor.set_robot_base((p["base x"].value, p["base y"].value, p["base z"].value),
                                               yaw_quat(p["base yaw"].value))

    def refresh_people(self, change=None) -> None:
        spec = spec_of(self.session.task)
        patient, base = spec.patient, spec.robot.base
        stance = patient.stance
        values = {"stance x": round(stance.pos[0], 4), "stance y": round(stance.pos[1], 4),
                  "stance yaw": round(math.degrees(snapping.yaw_of(stance.quat)), 2),
                  "side": patient.affected_side, "hand": patient.handedness,
                  "base x": round(base.pos[0], 4), "base y": round(base.pos[1], 4),
                  "base z": round(base.pos[2], 4), "base yaw": round(math.degrees(snapping.yaw_of(base.quat)), 2)}
        for name, value in values.items():
            handle = self.people[name]
            if isinstance(handle, NumberField) or handle.value != value:
                handle.value = value  # a NumberField writes only a changed text

    # -- difficulty ------------------------------------------------------------------------------

    def _build_difficulty(self) -> None:
        gui = self.gui
        with gui.add_folder("Difficulty"):
            self.level_choice = gui.add_dropdown("Active level", ("default",))
            self.level_choice.on_update(self._on_level_choice)
            self.level_name = gui.add_text("New level", "harder")
            add_level = gui.add_button("Add level")
            store = gui.add_button("Keep object's values in level",
                                   hint="store the selected object's parameters in the active level")
            self.level_info = gui.add_markdown("")
        add_level.on_click(lambda e: self._guarded(e.client, self.add_level))
        store.on_click(lambda e: self._guarded(e.client, self.store_level_overrides))

    def add_level(self) -> None:
        with self.session.lock:
            self.session.editor.set_difficulty(self.level_name.value.strip(), {}, activate=True)

    def _on_level_choice(self, event) -> None:
        if event.client is None:
            return  # the server set it (showing the document's level), not a therapist
        level = self.level_choice.value

        def activate() -> None:
            with self.session.lock:
                if level != spec_of(self.session.task).difficulty.active:
                    self.session.editor.set_active_difficulty(level)

        self._guarded(event.client, activate)

    def store_level_overrides(self) -> None:
        with self.session.lock:
            object_id = self.session.selection
            if object_id is None:
                raise EditError("difficulty", "select an object first")
            difficulty = spec_of(self.session.task).difficulty
            overrides = {oid: dict(params) for oid, params in difficulty.levels[difficulty.active].overrides.items()}
            overrides[object_id] = dict(spec_of(self.session.task).spec.object(object_id).params)
            self.session.editor.set_difficulty(difficulty.active, overrides)

    def refresh(self, change=None) -> None:
        """Levels, the active one, and the name and purpose, as the document has them."""
        spec = spec_of(self.session.task)
        difficulty = spec.difficulty
        levels = tuple(difficulty.levels)
        if tuple(self.level_choice.options) != levels:
            self.level_choice.options = levels
        if self.level_choice.value != difficulty.active:
            self.level_choice.value = difficulty.active
        lines = []
        for name, level in difficulty.levels.items():
            overrides = "; ".join(f"{oid}: " + ", ".join(f"{k}={v}" for k, v in params.items())
                                  for oid, params in level.overrides.items()) or "no overrides"
            lines.append(f"- **{name}**{' (active)' if name == difficulty.active else ''}: {overrides}")
        self.level_info.content = "\n".join(lines)
        if self.task_name.value != spec.metadata.name:
            self.task_name.value = spec.metadata.name
        if self.task_purpose.value != spec.metadata.purpose:
            self.task_purpose.value = spec.metadata.purpose
