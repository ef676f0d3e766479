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

import importlib
import pkgutil

from tasks.goals.base import FieldHint, GoalSpec, GoalState, GoalType, ObjectInfo, SceneNeeds, Tracker

__all__ = ["FieldHint", "GoalSpec", "GoalState", "GoalType", "ObjectInfo", "SceneNeeds", "Tracker", "all_types",
           "generation", "goal_type", "make_trackers", "names", "register", "unregister"]

_TYPES: dict[str, GoalType] = {}
_generation = 0
_discovered = False
_BUILT_IN = ("paint_coverage", "drawer_open", "crate_transfer", "bar_hold", "gait_steps")  # the document's order


class UnknownGoalTypeError(ValueError):
    pass


def register(kind: GoalType) -> GoalType:
    """Add a goal type (its `name` must be new)."""
    global _generation
    _discover()  # the built-in types first (a no-op while they register themselves)
    if not getattr(kind, "name", "") or kind.name in _TYPES:
        raise ValueError(f"goal type {getattr(kind, 'name', '')!r} is empty or registered twice")
    _TYPES[kind.name] = kind
    _generation += 1
    return kind


def unregister(name: str) -> None:
    global _generation
    _discover()
    _TYPES.pop(name, None)
    _generation += 1


def generation() -> int:
    """Changes whenever a type is registered or removed (caches of the schema key on it)."""
    _discover()
    return _generation


def goal_type(name: str) -> GoalType:
    _discover()
    try:
        return _TYPES[name]
    except KeyError:
        raise UnknownGoalTypeError(f"unknown goal type {name!r} (known: {', '.join(_TYPES)})") from None


def names() -> tuple[str, ...]:
    _discover()
    return tuple(_TYPES)


def all_types() -> list[GoalType]:
    _discover()
    return list(_TYPES.values())


def make_trackers(scene) -> dict[str, Tracker]:
    """goal id -> a fresh tracker for every goal of a compiled scene."""
    return {goal.id: goal_type(goal.type).tracker(goal, scene) for goal in scene.spec.goals}


def _discover() -> None:
    """On first use, import every module of this package (built-in ones first, in the document's
    order): each registers its type. Deferred so that `import tasks` stays cheap for the CLI."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    found = [m.name for m in pkgutil.iter_modules(__path__) if m.name != "base" and not m.name.startswith("_")]
    for name in sorted(found, key=lambda n: (_BUILT_IN.index(n) if n in _BUILT_IN else len(_BUILT_IN), n)):
        importlib.import_module(f"{__name__}.{name}")
