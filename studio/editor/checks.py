"""Live checks of the task under edit, run off the GUI thread: validation errors (JSON path and rule),
collisions between objects, the arm and the standing patient (the capsule the scene draws at the
stance), and the arm's reach of every grasp and contact target (IK).
Results are shown in the panel's summary line, the Checks tab, and in the scene (problem objects
tinted red, unreachable targets marked where they are).

Requests are coalesced: while one check runs, edits only replace the pending request, so a burst
of edits costs one check of the latest state.
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

import tasks

_OBJECT_PATH = re.compile(r"^objects\[(\d+)\]")
UNREACHABLE_RGB = (230, 40, 40)


@dataclass
class CheckReport:
    counter: int  # the editor's change counter the report belongs to
    errors: list[tuple[str, str]] = field(default_factory=list)
    collisions: list = field(default_factory=list)  # tasks.collisions.Collision
    reach: list = field(default_factory=list)  # haptics.robot.ReachResult
    target_points: dict[str, np.ndarray] = field(default_factory=dict)  # target name -> world xyz
    problem_ids: set[str] = field(default_factory=set)
    skipped: str = ""  # why collisions/reach were not checked

    @property
    def unreachable(self) -> list:
        return [r for r in self.reach if not r.reachable]

    def object_problems(self, task: tasks.Task, object_id: str) -> list[str]:
        """What this report found about one object, as short lines for its inspector."""
        lines = []
        index = task.object_ids().index(object_id) if object_id in task.object_ids() else -1
        for path, rule in self.errors:
            match = _OBJECT_PATH.match(path)
            if match and int(match.group(1)) == index:
                lines.append(f"`{path}`: {rule}")
        for c in self.collisions:
            if object_id in (c.a, c.b):
                other = c.b if c.a == object_id else c.a
                lines.append(f"overlaps {other} by {c.depth_m * 1000:.0f} mm")
        for r in self.unreachable:
            if r.name.split("/")[0] == object_id:
                lines.append(f"robot cannot reach `{r.name}`: {r.reason}")
        return lines

    def summary_markdown(self) -> str:
        parts = []
        if self.errors:
            parts.append(f"✗ {len(self.errors)} validation error{'s' * (len(self.errors) != 1)}")
        if self.collisions:
            parts.append(f"⚠ {len(self.collisions)} collision{'s' * (len(self.collisions) != 1)}")
        if self.unreachable:
            parts.append(f"⚠ {len(self.unreachable)} target{'s' * (len(self.unreachable) != 1)} out of reach")
        if not parts:
            return "✓ valid · no collisions · all targets reachable" if self.reach or not self.skipped \
                else "✓ valid"
        return " · ".join(parts) + " (see **Checks**)"

    def details_markdown(self) -> str:
        lines = ["**Validation**"]
        lines += [f"- `{path}`: {rule}" for path, rule in self.errors] or ["- the document is valid"]
        lines.append("\n**Collisions**")
        if self.skipped:
            lines.append(f"- not checked: {self.skipped}")
        else:
            lines += [f"- {c.a} overlaps {c.b} by {c.depth_m * 1000:.0f} mm" for c in self.collisions] \
                or ["- none"]
        lines.append("\n**Robot reach** (grasp and contact targets, IK within joint limits)")
        if self.skipped:
            lines.append(f"- not checked: {self.skipped}")
        elif not self.reach:
            lines.append("- no targets")
        else:
            reachable = len(self.reach) - len(self.unreachable)
            lines.append(f"- {reachable} of {len(self.reach)} reachable")
            lines += [f"- ✗ `{r.name}`: {r.reason}" for r in self.unreachable]
        return "\n".join(lines)

    def show_in_scene(self, scene) -> None:
        """Red markers at unreachable targets (replacing the previous ones)."""
        points = [self.target_points[r.name] for r in self.unreachable if r.name in self.target_points]
        if points:
            scene.add_point_cloud("/checks/unreachable", np.asarray(points, np.float32),
                                  colors=UNREACHABLE_RGB, point_size=0.04, point_shape="circle")
        else:
            handle = scene.get_handle_by_name("/checks/unreachable")
            if handle is not None:
                handle.remove()


def run_checks(task: tasks.Task, counter: int = -1) -> CheckReport:
    """All checks of `task` (a snapshot; not modified)."""
    report = CheckReport(counter)
    report.errors = [tuple(e) for e in tasks.validation_errors(task.data)]
    for path, _ in report.errors:
        match = _OBJECT_PATH.match(path)
        if match and int(match.group(1)) < len(task.objects):
            report.problem_ids.add(task.objects[int(match.group(1))]["id"])
    if report.errors:
        report.skipped = "fix the validation errors first"
        return report
    from tasks import compile as task_compile
    from tasks.collisions import collisions

    try:
        report.collisions = collisions(task) + patient_collisions(task)
        report.reach = task_compile.reachability(task)
        report.target_points = {name: np.asarray(frame)[:3, 3] for name, frame in task_compile.contact_targets(task)}
    except (ValueError, RuntimeError) as exc:
        report.skipped = " ".join(str(exc).split())
        return report
    ids = set(task.object_ids())
    for collision in report.collisions:
        report.problem_ids |= {collision.a, collision.b} & ids
    for result in report.unreachable:
        owner = result.name.split("/")[0]
        if owner in ids:
            report.problem_ids.add(owner)
    return report


def patient_collisions(task: tasks.Task, tolerance_m: float = 1e-3) -> list:
    """Objects that overlap the standing patient (by more than `tolerance_m`): the patient as the
    capsule the editor draws at the stance, measured with `mujoco.mj_geomDistance` against every
    colliding geom of the objects' compiled bodies. `tasks.collisions.Collision(object, "patient", depth)`."""
    import mujoco

    from tasks.collisions import Collision

    from studio.editor.scene_view import PATIENT_CENTRE_Z_M, PATIENT_HALF_LENGTH_M, PATIENT_RADIUS_M

    scene = tasks.compile_task(task, robot=False, tool=False)
    stance = scene.spec.patient.stance
    body = scene.mjspec.worldbody.add_body(name="editor/patient", pos=list(stance.pos), quat=list(stance.quat))
    body.add_geom(name="editor/patient", type=mujoco.mjtGeom.mjGEOM_CAPSULE, pos=[0.0, 0.0, PATIENT_CENTRE_Z_M],
                  size=[PATIENT_RADIUS_M, PATIENT_HALF_LENGTH_M, 0.0])
    model = scene.mjspec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    patient = model.geom("editor/patient").id
    object_of = {model.body(name).id: object_id for object_id, name in scene.bodies.items()}
    depths: dict[str, float] = {}
    fromto = np.zeros(6)
    for geom in range(model.ngeom):
        if geom == patient or not (model.geom_contype[geom] | model.geom_conaffinity[geom]):
            continue
        owner = int(model.geom_bodyid[geom])
        while owner not in object_of and owner != 0:
            owner = int(model.body_parentid[owner])
        if owner == 0:
            continue  # the floor and the stance marker
        distance = mujoco.mj_geomDistance(model, data, geom, patient, tolerance_m, fromto)
        if distance < -tolerance_m:
            object_id = object_of[owner]
            depths[object_id] = max(depths.get(object_id, 0.0), -distance)
    return [Collision(object_id, "patient", depth) for object_id, depth in sorted(depths.items())]


class CheckRunner:
    """Runs `run_checks` on a background thread for the latest requested task state and hands the
    report to `on_report`."""

    def __init__(self, on_report: Callable[[CheckReport], None]):
        self._on_report = on_report
        self._pending: tuple[tasks.Task, int] | None = None
        self._cond = threading.Condition()
        self._stopped = False
        self.reports = 0
        self._thread = threading.Thread(target=self._run, name="editor-checks", daemon=True)
        self._thread.start()

    def request(self, task: tasks.Task, counter: int = -1) -> None:
        with self._cond:
            self._pending = (task.copy(), counter)
            self._cond.notify()

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify()
        self._thread.join(timeout=1.0)  # a check in progress finishes on its own (daemon)

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._stopped:
                    self._cond.wait()
                if self._stopped:
                    return
                task, counter = self._pending
                self._pending = None
            report = run_checks(task, counter)
            with self._cond:
                stale = self._pending is not None or self._stopped
            if not stale:
                self._on_report(report)
                self.reports += 1
