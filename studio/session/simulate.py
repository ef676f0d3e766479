"""Headless runs of a task on the session runtime, for `rehab-studio simulate` and the editor's
Preview: the same `studio.session.build` a patient runs, with the virtual patient in `practice`
("scripted") or nobody at the handle ("idle": the robot holding its start under admittance).

    for frame in frames(task, seconds=10, mode="scripted", every_s=0.05):
        show(frame.time, frame.scores["paint"].details["coverage"])       # the editor's preview
    summary = simulate(task, seconds=2)                                    # -> SimulationSummary

A tick costs the same at any simulated time: the goal trackers and scenarios keep a fixed-size
state (`tests/session/test_simulate.py`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from .runtime import HAPTIC_RATE_HZ, Session, SessionError, build

MODES = ("scripted", "idle")
MAX_SECONDS = 3600


@dataclass
class Frame:
    """A snapshot: session ticks so far, simulated time, goal scores, the session (its `scenarios`
    hold the live goal state, e.g. a `PaintScenario`'s coverage grid) and the scene's `data` as the
    goals see it (the arm and the mirrored objects)."""

    step: int
    time: float
    scores: dict
    session: Session
    data: object

    @property
    def scenarios(self) -> dict:
        return self.session.scenarios


@dataclass
class SimulationSummary:
    task: str
    mode: str
    steps: int
    simulated_s: float
    wall_s: float
    goals: dict[str, dict]
    nan: bool
    warnings: list[str] = field(default_factory=list)
    home: dict | None = None  # tasks.home.HomeConfiguration.to_json() of the arm's start

    @property
    def speed(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")

    def to_json(self) -> dict:
        return {"task": self.task, "mode": self.mode, "steps": self.steps, "simulated_s": round(self.simulated_s, 6),
                "wall_s": round(self.wall_s, 4), "speed": round(self.speed, 3) if self.wall_s > 0 else None,
                "goals": self.goals, "nan": self.nan, "warnings": self.warnings, "home": self.home}


def session_for(task, mode: str = "scripted", seed: int = 0) -> Session:
    """The session a headless run steps: practice, with the virtual patient ("scripted") or none ("idle")."""
    if mode not in MODES:
        raise SessionError(f"mode: must be one of {', '.join(MODES)}")
    return build(task, robot="sim", mode="practice", human="virtual" if mode == "scripted" else None, seed=seed)


def frames(task, seconds: float, mode: str = "scripted", every_s: float = 0.1, session: Session | None = None
           ) -> Iterator[Frame]:
    """Run `task` (a `tasks.Task`) for `seconds` of simulated time, yielding a `Frame` every
    `every_s` (and at the end); stops early (a final frame) when the loop stops or the state is
    not finite. `session`: one already built by `session_for` (else built here)."""
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and 0 < seconds <= MAX_SECONDS):
        raise SessionError(f"seconds: must be a number between 0 and {MAX_SECONDS}")
    session = session if session is not None else session_for(task, mode)
    done = 0.0
    while done < seconds - 0.5 / HAPTIC_RATE_HZ:
        chunk = min(every_s, seconds - done)
        session.run(chunk, every_s=chunk)
        done += chunk
        yield _frame(session)
        if session.stopped is not None or not finite(session):
            return


def _frame(session: Session) -> Frame:
    return Frame(int(round(session.time * HAPTIC_RATE_HZ)), session.time, session.progress(), session,
                 session.scene_data)


def finite(session: Session) -> bool:
    state = session.loop.state
    return state is None or bool(np.all(np.isfinite(state.q)) and np.all(np.isfinite(session.sample.tool_position)))


def simulate(task, seconds: float, mode: str = "scripted", callback: Callable[[Frame], None] | None = None,
             every_s: float = 0.1) -> SimulationSummary:
    """Run `frames` to the end and summarise: ticks, simulated and wall time, goal progress, NaN
    check, and the safety monitor's trips as warnings."""
    from tasks.goals import goal_type

    session = session_for(task, mode)
    started = time.perf_counter()  # the run, not the build: speed is simulated s per wall s
    last = None
    for last in frames(task, seconds, mode, every_s, session=session):
        if callback is not None:
            callback(last)
    wall = time.perf_counter() - started
    scene = session.scene
    goals = {}
    for goal in scene.spec.goals:
        scored = last.scores[goal.id].to_json()
        goals[goal.id] = {"type": goal.type, **scored, "summary": goal_type(goal.type).describe(goal, scored)}
    warnings = []
    if session.stopped is not None:
        warnings.append(f"stopped: {session.stopped}")
    trip = session.loop.safety.tripped
    if trip:
        warnings.append(f"safety hold: {trip}")
    if scene.home is not None and scene.home.fallback:
        warnings.append(f"home: {scene.home.source} start ({scene.home.reason})")
    return SimulationSummary(scene.spec.metadata.name, mode, last.step, last.time, wall, goals, not finite(session),
                             warnings, scene.home.to_json() if scene.home is not None else None)
