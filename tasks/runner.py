"""Headless MuJoCo runs of a compiled task: an idle robot holding its pose, or a scripted virtual
patient (`tasks.patients`) moving the tool through the task, with every goal's live tracker
(`tasks.goals`) fed the scene's state as the run goes.

    for frame in tasks.simulate.frames(scene, seconds=10, mode="scripted", every=25):
        show(frame.time, frame.scores["paint"].details["coverage"])       # the editor's preview
    summary = tasks.simulate.simulate(scene, seconds=2)                    # -> SimulationSummary

A step costs the same at any simulated time: trackers keep a fixed-size state and the frames'
scores are read from it (`tests/tasks/test_runner.py`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from tasks import scoring
from tasks.compile import CompiledScene, compile_task
from tasks.document import Task
from tasks.goals import GoalState, goal_type, make_trackers
from tasks.patients import make_script, measurements

MODES = ("idle", "scripted")
MAX_SECONDS = 3600


@dataclass
class Frame:
    """A snapshot every `every` steps: simulated time, steps, goal scores, and the live trackers
    (e.g. `trackers["paint"].grid.painted` is the coverage grid)."""

    step: int
    time: float
    scores: dict[str, scoring.GoalScore]
    trackers: dict
    data: object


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
    home: dict | None = None  # tasks.home.HomeConfiguration.to_json() of the arm's start (None without a robot)

    @property
    def speed(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else float("inf")

    def to_json(self) -> dict:
        return {"task": self.task, "mode": self.mode, "steps": self.steps, "simulated_s": round(self.simulated_s, 6),
                "wall_s": round(self.wall_s, 4), "speed": round(self.speed, 3) if self.wall_s > 0 else None,
                "goals": self.goals, "nan": self.nan, "warnings": self.warnings, "home": self.home}



def frames(scene: CompiledScene | Task, seconds: float, mode: str = "scripted", every: int = 50,
           sample_every: int = 5) -> Iterator[Frame]:
    """Step the scene for `seconds` of simulated time, yielding a `Frame` every `every` steps (and at
    the end). Goal signals are sampled every `sample_every` steps (paint contacts every step).
    Stops early (final frame) if the state becomes non-finite."""
    import mujoco

    if isinstance(scene, Task):
        scene = compile_task(scene)
    if mode not in MODES:
        raise ValueError(f"mode: must be one of {', '.join(MODES)}")
    if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and 0 < seconds <= MAX_SECONDS):
        raise ValueError(f"seconds: must be a number between 0 and {MAX_SECONDS}")
    model = scene.model
    data = scene.make_data()
    script = make_script(scene, model, data, mode, seconds)
    script.start(model, data)
    mujoco.mj_forward(model, data)
    trackers = make_trackers(scene)
    state = GoalState(model, data)
    measure = measurements(scene)
    every_step = [t for t in trackers.values() if t.contact_every_tick]
    decimated = [t for t in trackers.values() if not t.contact_every_tick]
    tcp = scene.ids.tcp_site
    n_steps = int(round(seconds / model.opt.timestep))
    step = 0
    while step < n_steps:
        script.step(model, data)
        mujoco.mj_step(model, data)
        step += 1
        sampled = step % sample_every == 0
        if every_step or sampled:
            t = float(data.time)
            _read_state(state, data, tcp, mujoco.mju_mat2Quat)
            for m in measure:
                m.fill(state, t)
            for tracker in every_step:
                tracker.update(state, t)
            if sampled:
                for tracker in decimated:
                    tracker.update(state, t)
        if step % every == 0 or step == n_steps:
            finite = bool(np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
            yield Frame(step, float(data.time), {k: tr.score() for k, tr in trackers.items()}, trackers, data)
            if not finite:
                return


def _read_state(state: GoalState, data, tcp_site: int, mat2quat) -> None:
    """The tool's pose into the goal state (in place); the force stays as the runtime measured it."""
    if tcp_site >= 0:
        state.tool_pos[:] = data.site_xpos[tcp_site]
        mat2quat(state.tool_quat, data.site_xmat[tcp_site])


def simulate(scene: CompiledScene | Task, seconds: float, mode: str = "scripted",
             callback: Callable[[Frame], None] | None = None, every: int = 50) -> SimulationSummary:
    """Run `frames` to the end and summarise: steps, simulated and wall time, goal progress, NaN check."""
    if isinstance(scene, Task):
        scene = compile_task(scene)
    started = time.perf_counter()
    last = None
    for last in frames(scene, seconds, mode, every):
        if callback is not None:
            callback(last)
    wall = time.perf_counter() - started
    data = last.data
    finite = bool(np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel)))
    goals = {}
    for goal in scene.spec.goals:
        scored = last.scores[goal.id].to_json()
        goals[goal.id] = {"type": goal.type, **scored, "summary": goal_type(goal.type).describe(goal, scored)}
    warnings = _warnings(scene.model, data)
    if scene.home is not None and scene.home.fallback:
        warnings.append(f"home: {scene.home.source} start ({scene.home.reason})")
    import mujoco

    # MuJoCo resets a diverging state itself (warning BADQACC): that counts as a NaN too
    diverged = data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number > 0
    return SimulationSummary(scene.spec.metadata.name, mode, last.step, last.time, wall, goals, not finite or diverged,
                             warnings, scene.home.to_json() if scene.home is not None else None)


def _warnings(model, data) -> list[str]:
    import mujoco

    out = []
    for name, kind in mujoco.mjtWarning.__members__.items():
        if name == "mjNWARNING":
            continue
        count = data.warning[int(kind)].number
        if count:
            out.append(f"{name[7:].lower()}: {count}")
    return out
