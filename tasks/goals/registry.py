"""The goal-type registry: every goal type by name, found on first use (see `tasks.goals`).

The task document, schema, validation, compiler and scoring look goal types up here. It imports no
goal module statically (they are discovered by name and register themselves), so the low modules of
`tasks` can use it while the goal types build on them.
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

_TYPES: dict = {}  # name -> tasks.goals.base.GoalType

_generation = 0
_discovered = False
_BUILT_IN = ("paint_coverage", "drawer_open", "crate_transfer", "bar_hold", "gait_steps")  # the document's order


class UnknownGoalTypeError(ValueError):
    pass


def register(kind):
    """Add a goal type (a `tasks.goals.base.GoalType`; its `name` must be new)."""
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


def goal_type(name: str):
    _discover()
    try:
        return _TYPES[name]
    except KeyError:
        raise UnknownGoalTypeError(f"unknown goal type {name!r} (known: {', '.join(_TYPES)})") from None


def names() -> tuple[str, ...]:
    _discover()
    return tuple(_TYPES)


def all_types() -> list:
    _discover()
    return list(_TYPES.values())


def make_trackers(scene) -> dict:
    """goal id -> a fresh tracker for every goal of a compiled scene."""
    return {goal.id: goal_type(goal.type).tracker(goal, scene) for goal in scene.spec.goals}


def _discover() -> None:
    """On first use, import every module of this package (built-in ones first, in the document's
    order): each registers its type. Deferred so that `import tasks` stays cheap for the CLI."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    found = [m.name for m in pkgutil.iter_modules([str(Path(__file__).parent)])
             if m.name not in ("base", "registry") and not m.name.startswith("_")]
    for name in sorted(found, key=lambda n: (_BUILT_IN.index(n) if n in _BUILT_IN else len(_BUILT_IN), n)):
        importlib.import_module(f"tasks.goals.{name}")
