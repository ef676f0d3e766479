"""Goal types: one module per type in this folder, found at import (like `assets.items`).

A goal type is one file here plus its tests. The module defines a frozen dataclass of its fields
(a `GoalSpec`), a `Tracker`, and a `GoalType` subclass that it registers:

    @dataclass(frozen=True)
    class DrawerOpen(GoalSpec):                 # the document's fields, same names
        object: str
        min_distance_m: float

    class DrawerOpenType(GoalType):
        name, title, spec = "drawer_open", "Open a drawer", DrawerOpen
        properties = {"object": REF, "min_distance_m": num(exclusive_min=0)}   # JSON Schema fragment
        required = ("object", "min_distance_m")
        needs = SceneNeeds(affordance="joint", attach="connect", joints=True)  # what the scene holds
        form = {"min_distance_m": FieldHint("opening [m]")}                    # editor hints
        defaults = {"min_distance_m": 0.28}
        def tracker(self, goal, scene): return DrawerTracker(goal, scene)
        def describe(self, goal, score): return f"drawer opened up to ..."

    register(DrawerOpenType())

Everything else takes goal types from here: the schema (`tasks.schema`), validation
(`GoalType.check`), the compiler (`GoalType.targets`, `needs.attach`, `needs.loose`), the session runtime and
scoring (`GoalType.tracker`, `describe`) and the editor's goal form (`form`, `defaults`, `new_goal`).

The live tracker contract, for a 1 kHz runtime (a patient session, `studio.session`):

    state = GoalState(scene.model, data)        # allocate once; arrays overwritten in place
                                                # (simulated=False when `data` is only mirrored and
                                                #  contact is rendered elsewhere: see GoalState)
    trackers = make_trackers(scene)             # goal id -> Tracker, ids resolved once
    every tick:  (write the robot/scene state into `data`, fill state.tool_pos/tool_quat/tool_force,
                  state.toe_heights_m if measured), then  tracker.update(state, t)
    any time:    tracker.progress() -> 0..1;  tracker.score() -> GoalScore(progress, done, details)
    new attempt: tracker.reset()

`update` reads arrays only and keeps a fixed-size state (benchmarks/goals.py: p99 <= 20 us per tick).

Registering at run time (`register`, `unregister`) is allowed (a test's toy goal): the schema and
the validator follow the registry's `generation`.
"""

from __future__ import annotations

from tasks.goals.base import FieldHint, GoalSpec, GoalState, GoalType, SceneNeeds, Tracker
from tasks.goals.registry import (UnknownGoalTypeError, all_types, generation, goal_type, make_trackers, names,
                                  register, unregister)

__all__ = ["FieldHint", "GoalSpec", "GoalState", "GoalType", "SceneNeeds", "Tracker", "UnknownGoalTypeError",
           "all_types", "generation", "goal_type", "make_trackers", "names", "register", "unregister"]
