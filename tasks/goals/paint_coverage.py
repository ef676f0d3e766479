"""paint_coverage: paint a share of an object's paintable face with the tool (thesis ch. 7's wall).

The tracker keeps the face's occupancy grid (`tasks.scoring.CoverageGrid`): each tick, the contacts
between the tool's geoms and the face's geom are summed into one sample (force-weighted centre,
total normal force); a sample pressing with at least `min_force_n` paints the cells under the
roller's footprint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tasks import scoring
from tasks.goals import register
from tasks.goals.base import FieldHint, GoalSpec, GoalType, SceneNeeds, Tracker
from tasks.schema_blocks import REF, num, text

ROLLER_BAND_M = 0.02  # height of the band a roller paints at one instant (its contact patch)
DEFAULT_ROLLER_WIDTH_M = 0.05


@dataclass(frozen=True)
class PaintCoverage(GoalSpec):
    object: str
    face: str
    min_fraction: float
    min_force_n: float


class PaintTracker(Tracker):
    """Paints the face's grid where the tool touches it hard enough. `grid` is the coverage grid,
    `site_id` the face's site (its frame: u along x, v along y, from the centre)."""

    contact_every_tick = True

    def __init__(self, goal: PaintCoverage, scene):
        super().__init__(goal)
        import mujoco

        self._contact_force = mujoco.mj_contactForce
        model = scene.model
        targets = scene.goals[goal.id]
        self.site_id = targets.site_ids[0]
        self.size = face_size(scene.resolved, goal)
        self.footprint = roller_footprint(scene.resolved)
        self.face = np.zeros(model.ngeom, bool)
        self.face[targets.geom_ids] = True
        self.tool = np.zeros(model.ngeom, bool)
        self.tool[scene.ids.tool_geoms] = True
        self.min_force_n, self.min_fraction = float(goal.min_force_n), float(goal.min_fraction)
        self._wrench = np.zeros(6)
        self.reset()

    def reset(self) -> None:
        self.grid = scoring.CoverageGrid(self.size, self.footprint)

    def update(self, state, t: float) -> None:
        data = state.data
        ncon = data.ncon
        if not ncon:
            return
        geom = data.contact.geom[:ncon]
        a, b = geom[:, 0], geom[:, 1]
        hits = np.flatnonzero((self.tool[a] & self.face[b]) | (self.tool[b] & self.face[a]))
        if not len(hits):
            return
        total, weighted = 0.0, np.zeros(3)
        positions = data.contact.pos
        for i in hits:
            self._contact_force(state.model, data, int(i), self._wrench)
            force = abs(self._wrench[0])  # the contact frame's first axis is the normal
            total += force
            weighted += force * positions[i]
        if total < self.min_force_n:
            return
        centre = weighted / total if total > 0 else positions[hits].mean(axis=0)
        local = (centre - data.site_xpos[self.site_id]) @ data.site_xmat[self.site_id].reshape(3, 3)
        self.grid.paint(float(local[0]), float(local[1]))

    def score(self) -> scoring.GoalScore:
        return scoring.coverage_score(self.grid, self.min_fraction)


def face_size(rt, goal: PaintCoverage) -> tuple[float, float]:
    """(width, height) m of the goal's paintable face."""
    for aff in rt.objects[goal.object].of_kind("paintable"):
        if aff.name == goal.face:
            return aff.size[0], aff.size[1]
    raise ValueError(f"goals: no paintable face {goal.face!r}")


def roller_footprint(rt) -> tuple[float, float]:
    """What the tool paints at one instant: its contact's width by `ROLLER_BAND_M`."""
    for aff in rt.tool.affordances:
        if aff.kind == "contact" and aff.size:
            return aff.size[0], ROLLER_BAND_M
    return DEFAULT_ROLLER_WIDTH_M, ROLLER_BAND_M


class PaintCoverageType(GoalType):
    name = "paint_coverage"
    title = "Paint a face"
    spec = PaintCoverage
    properties = {
        "object": REF, "face": text(64, minLength=1),
        "min_fraction": num(0, 1, description="fraction of the face to paint"),
        "min_force_n": num(minimum=0, description="normal force a touch needs to count [N]"),
    }
    required = ("object", "face", "min_fraction", "min_force_n")
    needs = SceneNeeds(affordance="paintable", sites=("paintable",), geoms=("paintable",))
    form = {"object": FieldHint("object", "object"), "face": FieldHint("face", "face"),
            "min_fraction": FieldHint("share to paint [0..1]"), "min_force_n": FieldHint("least press [N]")}
    defaults = {"min_fraction": 0.9, "min_force_n": 2.0}
    id_stem = "paint"

    def check(self, goal, path, item, objects):
        if item is None or not isinstance(goal.get("face"), str):
            return []
        faces = [a.name for a in item.affordances if a.kind == "paintable"]
        if goal["face"] not in faces:
            return [(f"{path}.face", f"{goal['object']!r} has no paintable face {goal['face']!r} "
                                     f"(faces: {', '.join(faces) or 'none'})")]
        return []

    def _wants(self, goal, aff) -> bool:
        return aff.name == goal.face

    def tracker(self, goal, scene):
        return PaintTracker(goal, scene)

    def describe(self, goal, score):
        return (f"painted {100 * score.get('coverage', 0.0):.0f}% of the face "
                f"(goal {100 * goal.min_fraction:.0f}%, with at least {goal.min_force_n:g} N)")

    def new_goal(self, goal, task, object_id):
        faces = [a.name for a in task.resolved.objects[object_id].of_kind("paintable")] if object_id else []
        if not faces:
            raise ValueError(f"{object_id} has no paintable face")
        return {**goal, "face": faces[0]}


register(PaintCoverageType())
