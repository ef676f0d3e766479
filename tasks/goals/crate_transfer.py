"""crate_transfer: carry an object from one support level to another `repetitions` times (a
PILE-like lift). The tracker follows the object's height through `scoring.LevelVisits` and counts
each entry of the `to` level right after the `from` level."""

from __future__ import annotations

from dataclasses import dataclass

from tasks import scoring
from tasks.goals.registry import register
from tasks.goals.base import FieldHint, GoalSpec, GoalType, SceneNeeds, Tracker
from tasks.schema_blocks import LEVEL, REF, integer


@dataclass(frozen=True)
class CrateTransfer(GoalSpec):
    object: str
    from_level: str
    to_level: str
    repetitions: int


class CrateTracker(Tracker):
    def __init__(self, goal: CrateTransfer, scene):
        super().__init__(goal)
        rt = scene.resolved
        self.body = scene.ids.bodies[goal.object]
        self.reads_body_positions = (int(self.body),)  # its height, `update`'s one read of the kinematics
        self.visits = scoring.LevelVisits({"from": rt.level_height(goal.from_level),
                                           "to": rt.level_height(goal.to_level)})
        self.repetitions = int(goal.repetitions)
        self.reset()

    def reset(self) -> None:
        self.visits.reset()
        self.count = 0

    def update(self, state, t: float) -> None:
        before = self.visits.last
        entered = self.visits.add(t, float(state.data.xpos[self.body, 2]))
        if entered == "to" and before == "from":
            self.count += 1

    def score(self) -> scoring.GoalScore:
        return scoring.transfers_score(self.count, self.repetitions)


class CrateTransferType(GoalType):
    name = "crate_transfer"
    title = "Carry an object between levels"
    spec = CrateTransfer
    properties = {"object": REF, "from_level": LEVEL, "to_level": LEVEL,
                  "repetitions": integer(1, 1000)}
    required = ("object", "from_level", "to_level", "repetitions")
    needs = SceneNeeds(affordance="grasp", attach="weld", loose=True, sites=("grasp", "support"))
    form = {"object": FieldHint("object", "object"), "from_level": FieldHint("from", "level"),
            "to_level": FieldHint("to", "level"), "repetitions": FieldHint("repetitions")}
    defaults = {"from_level": "floor", "to_level": "table/top", "repetitions": 4}
    id_stem = "lift"

    def check(self, goal, path, item, objects):
        errors = super().check(goal, path, item, objects)
        if item is None:
            return errors
        for key in ("from_level", "to_level"):
            level = goal.get(key)
            if not isinstance(level, str) or level == "floor":
                continue
            oid, _, support = level.partition("/")
            if oid not in objects:
                errors.append((f"{path}.{key}", f"no object with id {oid!r}"))
                continue
            other = objects.get(oid)
            if other is None:
                continue
            supports = [a.name for a in other.affordances if a.kind == "support"]
            if not supports:
                errors.append((f"{path}.{key}", f"{oid!r} has no support surface"))
            elif support and support not in supports:
                errors.append((f"{path}.{key}", f"{oid!r} has no support {support!r} (supports: {', '.join(supports)})"))
        if goal.get("from_level") == goal.get("to_level") and isinstance(goal.get("to_level"), str):
            errors.append((f"{path}.to_level", "must differ from from_level"))
        return errors

    def tracker(self, goal, scene):
        return CrateTracker(goal, scene)

    def describe(self, goal, score):
        return (f"crate moved from {goal.from_level} to {goal.to_level} "
                f"{score.get('transfers', 0)} of {goal.repetitions} times")

    def new_goal(self, goal, task, object_id):
        rt = task.resolved
        shelves = [oid for oid, obj in rt.objects.items() if oid != object_id and obj.of_kind("support")]
        if goal["to_level"].split("/")[0] not in rt.objects and shelves:
            goal = {**goal, "to_level": shelves[0]}  # onto the first thing with a surface to put it on
        return goal


register(CrateTransferType())
