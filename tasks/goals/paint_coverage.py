"""paint_coverage: paint a share of an object's paintable face with the tool (thesis ch. 7's wall).

The tracker keeps the face's occupancy grid (`tasks.scoring.CoverageGrid`): each tick, MuJoCo's
contact sensor between the tool and the face (added to the scene by `add_sensors`) gives one
sample, the contacts' force-weighted centre and net force; a sample pressing along the face's
normal with at least `min_force_n` paints the cells under the roller's footprint.
"""

from __future__ import annotations

from dataclasses import dataclass

from tasks import scoring
from tasks.goals.registry import register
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


# A MuJoCo contact sensor (MJCF `<contact data="found force pos" reduce="netforce">`): one synthetic
# contact per tick at the force-weighted centroid of every tool-face contact, force in world axes.
CONTACT_DATA = (1 << 0) | (1 << 1) | (1 << 4)  # mjCONDATA_FOUND, _FORCE, _POS: 1 + 3 + 3 numbers
CONTACT_NETFORCE = 3  # the sensor's reduce="netforce"
CONTACT_SIZE = 7


class PaintTracker(Tracker):
    """Paints the face's grid where the tool touches it hard enough. `grid` is the coverage grid,
    `site_id` the face's site (its frame: u along x, v along y, from the centre). Each tick reads
    the scene's tool-face contact sensor (`needs.sensors`): whether they touch, the net contact force
    and where it acts; the force along the face's normal is the press. A runtime that renders the
    contact itself (`GoalState.simulated` False) gives the tool's point and force instead."""

    contact_every_tick = True

    def __init__(self, goal: PaintCoverage, scene):
        super().__init__(goal)
        targets = scene.goals[goal.id]
        self.site_id = int(targets.site_ids[0])
        self.size = face_size(scene.resolved, goal)
        self.footprint = roller_footprint(scene.resolved)
        adrs = targets.sensor_adrs  # none in a scene without the tool
        self.sensor = (int(adrs[0]), int(adrs[0]) + CONTACT_SIZE) if len(adrs) else None
        self.min_force_n, self.min_fraction = float(goal.min_force_n), float(goal.min_fraction)
        # a face welded to the world (a wall, a table's top) keeps its frame: read it once
        self.face_moves = bool(scene.model.body_weldid[scene.model.site_bodyid[self.site_id]] != 0)
        self._face_frame = None
        self.reset()

    def reset(self) -> None:
        self.grid = scoring.CoverageGrid(self.size, self.footprint)

    def update(self, state, t: float) -> None:
        # plain Python floats: cheaper than numpy on a handful of numbers
        data = state.data
        if state.simulated:  # MuJoCo's contact sensor: whether, how hard and where they touch
            if self.sensor is None:
                return
            found, fx, fy, fz, px, py, pz = data.sensordata[self.sensor[0]:self.sensor[1]].tolist()
            if found <= 0:
                return
        else:  # a runtime that renders contact itself: the tool's working point and its force
            (fx, fy, fz), (px, py, pz) = state.tool_force.tolist(), state.tool_pos.tolist()
        frame = self._face_frame
        if frame is None or self.face_moves:
            # origin, then the row-major 3x3 rotation: u, v, normal are the face's axes x, y, z
            frame = self._face_frame = (data.site_xpos[self.site_id].tolist(), data.site_xmat[self.site_id].tolist())
        (sx, sy, sz), r = frame
        press = abs(fx * r[2] + fy * r[5] + fz * r[8])  # along the face's normal
        if press < self.min_force_n or press <= 0:
            return
        dx, dy, dz = px - sx, py - sy, pz - sz
        self.grid.paint(dx * r[0] + dy * r[3] + dz * r[6], dx * r[1] + dy * r[4] + dz * r[7])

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
    needs = SceneNeeds(affordance="paintable", sites=("paintable",), geoms=("paintable",),
                       sensors=("contact between the tool and the face",))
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

    def add_sensors(self, spec, goal, targets):
        """A contact sensor between the tool (everything on the flange) and the face's geom."""
        import mujoco

        from tasks.frames import ROBOT_PREFIX

        if not targets.geoms:
            return
        name = f"goal/{goal.id}/contact"
        spec.add_sensor(name=name, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_XBODY,
                        objname=f"{ROBOT_PREFIX}flange", reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=targets.geoms[0],
                        intprm=[CONTACT_DATA, CONTACT_NETFORCE, 1])
        targets.sensors.append(name)

    def tracker(self, goal, scene):
        return PaintTracker(goal, scene)

    def describe(self, goal, score):
        return (f"painted {100 * score.get('coverage', 0.0):.0f}% of the face "
                f"(goal {100 * goal.min_fraction:.0f}%, with at least {goal.min_force_n:g} N)")

    def new_goal(self, goal, task, object_id):
        obj = task.resolved.objects.get(object_id)
        faces = [a.name for a in obj.of_kind("paintable")] if obj is not None else []
        if not faces:
            raise ValueError(f"{object_id} has no paintable face")
        return {**goal, "face": faces[0]}


register(PaintCoverageType())
