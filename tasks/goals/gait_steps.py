"""gait_steps: walk `steps` steps whose toe clears the floor by `min_toe_clearance_m` (thesis ch. 4's
treadmill with a hoisted harness). The tracker reads the toe heights the runtime measures
(`GoalState.toe_heights_m`: a gait model in simulation, markers in a session) and counts swings
with `scoring.Swings`: the affected foot's when one side is affected, else both feet's."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tasks import scoring
from tasks.goals.registry import register
from tasks.goals.base import FieldHint, GoalSpec, GoalType, SceneNeeds, Tracker
from tasks.schema_blocks import REF, integer, num


@dataclass(frozen=True)
class GaitSteps(GoalSpec):
    steps: int
    min_toe_clearance_m: float
    object: str | None = None


class GaitTracker(Tracker):
    reads_kinematics = False  # the state's toe heights
    def __init__(self, goal: GaitSteps, scene):
        super().__init__(goal)
        side = scene.spec.patient.affected_side
        self.feet = {"left": (0,), "right": (1,)}.get(side, (0, 1))  # which toes the goal counts
        self.swings = [scoring.Swings() for _ in self.feet]
        self.clearance_m, self.steps = float(goal.min_toe_clearance_m), int(goal.steps)
        self.reset()

    def reset(self) -> None:
        for swing in self.swings:
            swing.reset()
        self.peaks, self.good, self.peak_sum_m = 0, 0, 0.0

    def update(self, state, t: float) -> None:
        heights = state.toe_heights_m
        for foot, swing in zip(self.feet, self.swings):
            height = float(heights[foot])
            if math.isnan(height):
                continue
            peak = swing.add(height)
            if peak is not None:
                self.peaks += 1
                self.peak_sum_m += peak
                self.good += peak >= self.clearance_m

    def score(self) -> scoring.GoalScore:
        return scoring.gait_score(self.peaks, self.good, self.peak_sum_m, self.steps)


class GaitStepsType(GoalType):
    name = "gait_steps"
    title = "Walk steps with toe clearance"
    spec = GaitSteps
    properties = {"object": REF, "steps": integer(1, 100000),
                  "min_toe_clearance_m": num(minimum=0, maximum=0.5)}
    required = ("steps", "min_toe_clearance_m")
    needs = SceneNeeds(attach="connect", joints=True)
    form = {"object": FieldHint("treadmill", "object"), "steps": FieldHint("steps"),
            "min_toe_clearance_m": FieldHint("toe clearance [m]")}
    defaults = {"steps": 20, "min_toe_clearance_m": 0.05}
    id_stem = "steps"

    def tracker(self, goal, scene):
        return GaitTracker(goal, scene)

    def describe(self, goal, score):
        return (f"{score.get('steps_with_clearance', 0)} of {goal.steps} steps cleared the floor by "
                f"{100 * goal.min_toe_clearance_m:g} cm (mean swing peak "
                f"{100 * score.get('mean_peak_clearance_m', 0.0):.1f} cm)")


register(GaitStepsType())
