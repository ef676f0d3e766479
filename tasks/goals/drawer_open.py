"""drawer_open: pull a drawer out at least `min_distance_m` (thesis ch. 5/6's spring-loaded drawer).
The tracker follows the drawer's slide joint: the largest opening reached, and the last one."""

from __future__ import annotations

from dataclasses import dataclass

from tasks import scoring
from tasks.goals.registry import register
from tasks.goals.base import FieldHint, GoalSpec, GoalType, SceneNeeds, Tracker
from tasks.schema_blocks import REF, num


@dataclass(frozen=True)
class DrawerOpen(GoalSpec):
    object: str
    min_distance_m: float


class DrawerTracker(Tracker):
    reads_kinematics = False  # the slide's qpos
    def __init__(self, goal: DrawerOpen, scene):
        super().__init__(goal)
        self.qadr = int(scene.goals[goal.id].joint_qpos[0])
        self.goal_m = float(goal.min_distance_m)
        self.reset()

    def reset(self) -> None:
        self.best, self.last, self.samples = 0.0, 0.0, 0

    def update(self, state, t: float) -> None:
        opening = float(state.data.qpos[self.qadr])
        self.last = opening
        self.best = opening if self.samples == 0 or opening > self.best else self.best
        self.samples += 1

    def score(self) -> scoring.GoalScore:
        return scoring.drawer_score(self.best, self.last, self.goal_m)


class DrawerOpenType(GoalType):
    name = "drawer_open"
    title = "Open a drawer"
    spec = DrawerOpen
    properties = {"object": REF, "min_distance_m": num(exclusive_min=0)}
    required = ("object", "min_distance_m")
    needs = SceneNeeds(affordance="joint", attach="connect", joints=True)
    form = {"object": FieldHint("object", "object"), "min_distance_m": FieldHint("opening [m]")}
    defaults = {"min_distance_m": 0.28}
    id_stem = "open"

    def tracker(self, goal, scene):
        return DrawerTracker(goal, scene)

    def describe(self, goal, score):
        return (f"drawer opened up to {100 * score.get('max_opening_m', 0.0):.1f} cm "
                f"of the {100 * goal.min_distance_m:g} cm goal")


register(DrawerOpenType())
