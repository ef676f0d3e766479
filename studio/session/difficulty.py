"""A running session's difficulty level, changed at a tick boundary.

    change = prepare_difficulty(session, "heavy")   # the slow part (compile, build, checks), off the loop
    change.apply()                                  # at a tick boundary: in-place swaps, microseconds
    set_difficulty(session, "heavy")                # both at once, between ticks
    active_level(session.task)                      # the level now

`prepare_difficulty` re-resolves the task at the new level (`TaskEditor.set_active_difficulty`),
compiles it, and checks it as `build` does: the safety limits from the task's loads, lowered by
the patient's (a level whose loads need more than the patient's limits allow is refused, naming
both numbers; nothing goes above the robot's hard limits), and every contact element passive.
It then builds each goal's scenario twice from the session's start, at the old and at the new
level. `apply` gives the live scenarios and goal trackers exactly what differs between those two
fresh builds (a stiffness, a mass, a friction, a face's geometry, a level's height): what depends
on the level. Their state (a drawer's opening, a carried crate's position, the coverage painted,
the repetitions counted, the virtual humans) stays; so does the admittance's.

No jump: each contact element crossfades from its old-level force to its new-level force over
`RAMP_S`. A surface whose geometry changed restarts its proxy on the new surface, so a tool that
the change leaves inside it is pushed out along the ramp, not kicked.
"""
from __future__ import annotations

import copy
import dataclasses

import numpy as np

RAMP_S = 0.2
# attributes that hold an element's or a human's state, never taken from a fresh build even when
# their start value depends on the level (a drawer's rest, a moved pivot)
STATE = frozenset({"s", "v", "position", "velocity", "resting", "pivot", "angle", "rate", "slider", "slider_rate",
                   "engaged", "in_contact", "_proxy", "_normal", "force", "rng"})
_WALKED = ("haptics.", "studio.session.", "tasks.goals", "tasks.scoring")  # our classes: walked into
_MISSING = object()
_DEPTH = 4


def levels_of(document: dict) -> list[str]:
    """The difficulty levels of a task document."""
    return sorted(document.get("difficulty", {}).get("levels", {}))


def require_level(document: dict, level) -> str:
    """`level`, if the task document defines it; else a SessionError naming the levels it has."""
    from .runtime import SessionError

    levels = levels_of(document)
    if not isinstance(level, str) or level not in levels:
        raise SessionError(f"difficulty: the task has no level {level!r} (levels: {', '.join(levels)})")
    return level


def active_level(task) -> str | None:
    return task.data.get("difficulty", {}).get("active")


def task_at_level(task, level):
    """`task` with difficulty `level` active (a SessionError names the levels there are)."""
    from tasks.editing import TaskEditor

    require_level(task.data, level)
    editor = TaskEditor(task.copy())  # the editor edits in place; the session's task stays as it was
    editor.set_active_difficulty(level)
    return editor.task


@dataclasses.dataclass
class DifficultyChange:
    """A checked change of `session` to `level`, ready to `apply` at a tick boundary."""

    session: object
    level: str
    task: object
    scene: object
    limits: object
    old: dict  # goal id -> (scenario, tracker) built fresh at the current level
    new: dict  # goal id -> (scenario, tracker) built fresh at the new level

    def apply(self) -> dict:
        """Swap the level in (at a tick boundary); record it; returns {from, to, max_force_n}."""
        from tasks.goals import GoalState

        s = self.session
        renderer = s.loop.renderer
        before = active_level(s.task)
        fades = []
        for gid, live in s.scenarios.items():
            (old, old_tracker), (new, new_tracker) = self.old[gid], self.new[gid]
            snapshots = [copy.deepcopy(el) for el in live.elements]
            carry(live, old, new)
            if live.tracker is not None and old_tracker is not None:
                carry(live.tracker, old_tracker, new_tracker)
            for was, el in zip(snapshots, live.elements):
                if getattr(was, "surface", None) is not None and was.surface is not el.surface:
                    el.reset()  # the proxy starts on the new surface
                at = _position(renderer.elements, el)
                if at is not None:
                    fade = Crossfade(was, el, int(round(RAMP_S / renderer.dt)))
                    renderer.elements[at] = fade
                    fades.append(fade)
        s.task, s.scene = self.task, self.scene
        s.scene_data = self.scene.make_data()
        s.goal_state = GoalState(self.scene.model, s.scene_data)
        s.loop.safety.limits = self.limits  # same workspace and joints (robot and patient); new force limit
        if fades:
            s.listeners.append(_Settle(renderer, fades))
        change = {"from": before, "to": self.level, "max_force_n": float(self.limits.max_force_n)}
        if s.recorder is not None:
            s.recorder.writer.event(s.time, "difficulty", change)
        return change


def set_difficulty(session, level: str) -> dict:
    """Change `session` to difficulty `level` now, between ticks: refused (SessionError) for a
    level the task doesn't define or the patient's limits don't allow; recorded as a `difficulty`
    event. Returns {from, to, max_force_n}."""
    return prepare_difficulty(session, level).apply()


def prepare_difficulty(session, level: str) -> DifficultyChange:
    """Check and build a change of `session` to `level` (SessionError: an unknown level, a level
    the patient's limits do not allow, a contact that would not be passive)."""
    from haptics.passivity import PassivityError, require_passive
    from tasks.compile import compile_task

    from .runtime import SessionError, safety_limits

    task = task_at_level(session.task, level)
    scene = compile_task(task)
    limits = safety_limits(task, scene, session.patient_limits)
    renderer = session.loop.renderer
    old, new = _fresh(session, session.scene, session.task), _fresh(session, scene, task)
    for gid, (scenario, _) in new.items():
        for el in scenario.elements:
            try:
                require_passive(el.stiffness, el.damping, renderer.dt, renderer.device_damping,
                                where=f"difficulty {level}: goals[{gid}] {el.name}")
            except PassivityError as exc:
                raise SessionError(str(exc)) from None
    return DifficultyChange(session, level, task, scene, limits, old, new)


def _fresh(session, scene, task) -> dict:
    """goal id -> (scenario, tracker) built from the session's start on `scene`."""
    from tasks.goals import make_trackers

    from .runtime import _scenario

    place = dataclasses.replace(session.primary.place, scene=scene, data=scene.make_data())
    trackers = make_trackers(scene)
    tool = session.loop.renderer.tool
    out = {}
    for goal in task.goals:
        scenario = _scenario(goal, place, scene, tool)
        out[goal["id"]] = (scenario, trackers.get(goal["id"]))
    return out


def carry(live, old, new, depth: int = 0) -> None:
    """Give `live` whatever differs between `old` and `new` (the same thing built fresh at two
    levels): the level's parameters. What the two share, and every `STATE` attribute, stays live's."""
    for name, value in vars(new).items():
        if name in STATE:
            continue
        was = vars(old).get(name, _MISSING)
        if _same(was, value):
            continue
        current = getattr(live, name, _MISSING)
        if depth < _DEPTH and _walkable(current, was, value):
            carry(current, was, value, depth + 1)
        elif (depth < _DEPTH and isinstance(value, list) and isinstance(was, list) and isinstance(current, list)
              and len(value) == len(was) == len(current) and all(_walkable(*t) for t in zip(current, was, value))):
            for item in zip(current, was, value):
                carry(*item, depth + 1)
        else:
            setattr(live, name, value)


def _walkable(*objects) -> bool:
    kind = type(objects[0])
    return (all(type(o) is kind for o in objects) and hasattr(objects[0], "__dict__")
            and kind.__module__.startswith(_WALKED)
            and not (dataclasses.is_dataclass(kind) and kind.__dataclass_params__.frozen))


def _same(a, b) -> bool:
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape and \
            bool(np.array_equal(a, b))
    if _walkable(a, b) or (isinstance(a, list) and isinstance(b, list)):
        return False  # walked into (or compared item by item)
    try:
        return bool(a == b)
    except (ValueError, TypeError):  # holds arrays: taken whole
        return False


def _position(elements: list, el) -> int | None:
    """Where `el` is rendered: itself, or inside an earlier change's crossfade still running."""
    for i, item in enumerate(elements):
        if item is el or (isinstance(item, Crossfade) and item.new is el):
            return i
    return None


class Crossfade:
    """A contact element moving from its old level (`old`, a copy) to its new (`new`, the live
    element): the force is (1 - a) f_old + a f_new with a rising 0 -> 1 over `ticks` renders."""

    def __init__(self, old, new, ticks: int):
        self.old, self.new, self.ticks, self.i = old, new, max(1, int(ticks)), 0
        self.force = np.zeros(3)

    name = property(lambda self: self.new.name)
    stiffness = property(lambda self: max(self.old.stiffness, self.new.stiffness))
    damping = property(lambda self: max(self.old.damping, self.new.damping))
    done = property(lambda self: self.i >= self.ticks)

    def __getattr__(self, name):  # in_contact, proxy, ...: the live element's
        return getattr(self.__dict__["new"], name)

    def reset(self) -> None:
        self.new.reset()
        self.i = self.ticks

    def render(self, tool) -> np.ndarray:
        self.i += 1
        f_new = np.asarray(self.new.render(tool), float)
        if self.i >= self.ticks:
            self.force = f_new
            return f_new
        a = self.i / self.ticks
        self.force = (1.0 - a) * np.asarray(self.old.render(tool), float) + a * f_new
        return self.force


class _Settle:
    """A session listener that puts the live elements back once their crossfades are done."""

    def __init__(self, renderer, fades):
        self.renderer, self.fades = renderer, fades

    def __call__(self, session) -> None:
        if not all(f.done for f in self.fades):
            return
        elements = self.renderer.elements
        for fade in self.fades:
            for i, item in enumerate(elements):
                if item is fade:
                    elements[i] = fade.new
        session.listeners = [listener for listener in session.listeners if listener is not self]
