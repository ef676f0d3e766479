"""bar_hold: hold a bar within `tolerance_rad` of `angle_rad` for `seconds` (thesis ch. 3's
cooperative bar). The tracker follows the bar's hinge through `scoring.LongestHold`."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tasks import scoring
from tasks.goals.registry import register
from tasks.goals.base import FieldHint, GoalSpec, GoalType, SceneNeeds, Tracker
from tasks.schema_blocks import REF, num


@dataclass(frozen=True)
class BarHold(GoalSpec):
    object: str
    angle_rad: float
    tolerance_rad: float
    seconds: float


def hinge_joint(scene, goal) -> int:
    """Id of the goal's hinge joint (the first hinge among its joints)."""
    import mujoco

    model, targets = scene.model, scene.goals[goal.id]
    for joint in targets.joint_ids:
        if model.jnt_type[joint] == mujoco.mjtJoint.mjJNT_HINGE:
            return int(joint)
    raise ValueError(f"goals: none of {targets.joints} is a hinge")


class BarTracker(Tracker):
    reads_kinematics = False  # the hinge's qpos
    def __init__(self, goal: BarHold, scene):
        super().__init__(goal)
        self.qadr = int(scene.model.jnt_qposadr[hinge_joint(scene, goal)])
        self.hold = scoring.LongestHold(goal.angle_rad, goal.tolerance_rad)
        self.seconds = float(goal.seconds)

    def reset(self) -> None:
        self.hold.reset()

    def update(self, state, t: float) -> None:
        self.hold.add(t, float(state.data.qpos[self.qadr]))

    def score(self) -> scoring.GoalScore:
        return scoring.bar_hold_score(self.hold.best, self.seconds)


class BarHoldType(GoalType):
    name = "bar_hold"
    title = "Hold a bar at an angle"
    spec = BarHold
    properties = {"object": REF, "angle_rad": num(-3.1416, 3.1416),
                  "tolerance_rad": num(exclusive_min=0, maximum=1.0), "seconds": num(exclusive_min=0, maximum=600)}
    required = ("object", "angle_rad", "tolerance_rad", "seconds")
    needs = SceneNeeds(affordance="joint", joints=True)
    form = {"object": FieldHint("object", "object"), "angle_rad": FieldHint("angle [rad]"),
            "tolerance_rad": FieldHint("tolerance [rad]"), "seconds": FieldHint("hold for [s]")}
    defaults = {"angle_rad": 0.0, "tolerance_rad": 0.087, "seconds": 3.0}
    id_stem = "level"

    def tracker(self, goal, scene):
        return BarTracker(goal, scene)

    def describe(self, goal, score):
        return (f"bar held within {math.degrees(goal.tolerance_rad):.0f} deg of "
                f"{math.degrees(goal.angle_rad):.0f} deg for {score.get('longest_hold_s', 0.0):.1f} s "
                f"of the {goal.seconds:g} s goal")


register(BarHoldType())
