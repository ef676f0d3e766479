"""A learnt model in the loop (`assist` mode), joined to the session by signal names.

- impedance (ch. 5): the therapist force f_T(x) of an `lfd.ImpedanceModel` on the model's position
  columns, rendered at the handle as a contact element;
- gmr (ch. 3, 4, 6): the GMR of the outputs on the inputs each tick. A `therapist.position` output
  moves the therapist's end of the task (the bar's far end, through the scenario); velocity outputs
  (ch. 6: the handle's velocity on its position) are a desired velocity the handle is driven at;
  any other position output is a target the handle is pulled to by an impedance spring.

`load_checked_model` refuses a model learnt on another task (its recorded task hash) or on signals
a session does not have, saying what differs.
"""
from __future__ import annotations

import re

import numpy as np

from .record import SIGNALS

_COLUMN = re.compile(r"^(?P<name>[^\[\]]+?)(\[(?P<index>\d+)\])?$")
RECORDED = {name: size for name, size, _ in SIGNALS}
TARGET_STIFFNESS_N_PER_M = 300.0
TARGET_DAMPING_N_S_PER_M = 10.0


def load_checked_model(path, task):
    """The model file at `path`, checked against `task` (raises ValueError naming the problem)."""
    import lfd
    from studio.recording.folder import task_hash

    model = lfd.load_model(path)
    learnt_on = model.training.get("task_hash")
    here = task_hash(task.to_json())
    if learnt_on is not None and learnt_on != here:
        raise ValueError(f"--model: {path} was learnt on another task (task hash {learnt_on[:19]}...; "
                         f"this task is {here[:19]}...); learn it again from sessions of this task")
    from .world import SCENARIOS

    live = [n for g in task.goals for n in getattr(SCENARIOS.get(g["type"]), "live_inputs", ())]
    unknown = [c for c in (*model.mapping.inputs, *model.mapping.outputs) if _signal(c)[0] not in RECORDED
               and not (c in model.mapping.inputs and _signal(c)[0] in live)]
    if unknown:
        raise ValueError(f"--model: {path} uses signals a session does not have: {', '.join(unknown)} "
                         f"(a session has {', '.join([*RECORDED, *live])})")
    return model


def _signal(column: str) -> tuple[str, int | None]:
    m = _COLUMN.match(column)
    if m is None:
        return column, None
    name = m["name"].removesuffix(".dot")
    return name, (None if m["index"] is None else int(m["index"]))


class _Values:
    """Reads a model's columns from the session's tick sample: positions and velocities of the
    patient's hand (the handle), the tool, the therapist's end."""

    def __init__(self, columns, scenario):
        self.columns = [_signal(c) for c in columns]
        live = getattr(scenario, "live_inputs", ())  # signals of the scenario's own virtual human
        for (name, index), column in zip(self.columns, columns):
            if name in live:
                continue
            if name not in ("patient.position", "patient.velocity", "robot.tool_position", "robot.tool_velocity",
                            "therapist.position"):
                raise ValueError(f"--model: input {column!r}: a session cannot feed it to the model live")
            if index is None and RECORDED[name] != 1:
                raise ValueError(f"--model: input {column!r}: name one component ({name}[i])")
        self.scenario = scenario
        self.out = np.zeros(len(self.columns))

    def read(self, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        for i, (name, index) in enumerate(self.columns):
            if name.startswith("gait."):
                self.out[i] = self.scenario.live_input(name)
            elif name.endswith("velocity"):
                self.out[i] = v[index]
            elif name == "therapist.position":
                self.out[i] = self.scenario.therapist_position()[index]
            else:
                self.out[i] = x[index]
        return self.out


class ImpedanceAssist:
    """The learnt therapist force at the handle (a contact element: `render(tool) -> (3,)`)."""

    name = "learnt impedance"
    damping = 0.0

    def __init__(self, model, scenario):
        self.behaviour = model.behaviour
        self.inputs = _Values(model.mapping.inputs, scenario)
        self.axes = [_signal(c)[1] for c in model.mapping.outputs]
        self.stiffness = float(np.abs(self.behaviour.stiffness).max())
        self.force = np.zeros(3)

    def reset(self) -> None:
        self.force = np.zeros(3)

    def render(self, tool) -> np.ndarray:
        f = self.behaviour.force(self.inputs.read(tool.position, tool.velocity))
        force = np.zeros(3)
        for axis, value in zip(self.axes, f):
            force[axis] += value
        self.force = force
        return force


class TargetAssist:
    """A GMR target for the handle, tracked by an impedance spring-damper (a contact element)."""

    name = "learnt target"

    def __init__(self, model, scenario, stiffness=TARGET_STIFFNESS_N_PER_M, damping=TARGET_DAMPING_N_S_PER_M):
        self.gmr = model.gmr()
        self.inputs = _Values(model.mapping.inputs, scenario)
        self.axes = [_signal(c)[1] for c in model.mapping.outputs]
        self.stiffness, self.damping = float(stiffness), float(damping)
        self._mean, self._cov = np.zeros(len(self.axes)), np.zeros((len(self.axes), len(self.axes)))
        self.force = np.zeros(3)

    def reset(self) -> None:
        self.force = np.zeros(3)

    def render(self, tool) -> np.ndarray:
        self.gmr.predict_into(self.inputs.read(tool.position, tool.velocity), self._mean, self._cov)
        force = np.zeros(3)
        for axis, target in zip(self.axes, self._mean):
            force[axis] += self.stiffness * (target - tool.position[axis]) - self.damping * tool.velocity[axis]
        self.force = force
        return force


class VelocityAssist:
    """A GMR desired velocity for the handle (ch. 6 imitation): the force that moves the admittance
    at it (its damping times the desired velocity, `feedforward_n_s_per_m`) plus a damper on the
    velocity error (half the admittance's damping by default, inside Colgate's passivity bound).
    `variance` is the GMR output variance of the last tick (Table 6.1)."""

    name = "learnt velocity"
    stiffness = 0.0

    def __init__(self, model, scenario, feedforward_n_s_per_m: float, gain_n_s_per_m: float | None = None):
        self.gmr = model.gmr()
        self.inputs = _Values(model.mapping.inputs, scenario)
        self.axes = [_signal(c)[1] for c in model.mapping.outputs]
        self.feedforward = float(feedforward_n_s_per_m)
        self.gain = 0.5 * self.feedforward if gain_n_s_per_m is None else float(gain_n_s_per_m)
        self.damping = self.gain
        n = len(self.axes)
        self._mean, self._cov = np.zeros(n), np.zeros((n, n))
        self.variance = np.zeros(n)
        self.force = np.zeros(3)

    def reset(self) -> None:
        self.force = np.zeros(3)

    def render(self, tool) -> np.ndarray:
        self.gmr.predict_into(self.inputs.read(tool.position, tool.velocity), self._mean, self._cov)
        self.variance = np.diagonal(self._cov).copy()
        force = np.zeros(3)
        for axis, wanted in zip(self.axes, self._mean):
            force[axis] += self.feedforward * wanted + self.gain * (wanted - tool.velocity[axis])
        self.force = force
        return force


ASSISTANCE_RANGE = (0.0, 1.0)  # the learnt behaviour's share: 0 = none, 1 = as learnt


class ScaledAssist:
    """A learnt model's contact element with its force scaled by the assistance level."""

    def __init__(self, element, level: float = 1.0):
        self.element, self.level = element, level
        self.force = np.zeros(3)

    _OWN = frozenset({"element", "level", "force"})

    def __getattr__(self, name):  # the rest (stiffness, damping, variance, ...) is the element's
        return getattr(self.__dict__["element"], name)

    def __setattr__(self, name, value):
        if name in self._OWN:
            object.__setattr__(self, name, value)
        else:
            setattr(self.element, name, value)

    def reset(self) -> None:
        self.element.reset()
        self.force = np.zeros(3)

    def render(self, tool) -> np.ndarray:
        self.force = self.level * np.asarray(self.element.render(tool), float)
        return self.force


class ScaledPivot:
    """A learnt far-end height (the bar's pivot) blended by the assistance level between where
    the far end started (0) and the learnt height (1)."""

    def __init__(self, pivot, scenario, level: float = 1.0):
        self.pivot, self.scenario, self.level = pivot, scenario, level

    def __call__(self, x, v) -> None:
        self.pivot(x, v)
        sc = self.scenario
        if sc.pivot_target is not None:
            sc.pivot_target = sc.pivot_z0 + self.level * (sc.pivot_target - sc.pivot_z0)


def check_level(value) -> float:
    """An assistance level, range-checked (ValueError naming the field and the rule)."""
    low, high = ASSISTANCE_RANGE
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
        raise ValueError(f"assistance: must be a number between {low:g} and {high:g} (the learnt behaviour's share)")
    return float(value)


class Assist:
    """What `build` puts in the loop: `element` (a contact element scaled by `level`, or None) and
    `before_tick` (a learnt pivot height, blended by `level`). `level` is the assistance: the share
    of the learnt behaviour rendered, in ASSISTANCE_RANGE (1: as learnt)."""

    def __init__(self, element=None, pivot=None, scenario=None, level: float = 1.0):
        level = check_level(level)
        self.element = None if element is None else ScaledAssist(element, level)
        self._pivot = None if pivot is None else ScaledPivot(pivot, scenario, level)
        self._level = level

    @property
    def level(self) -> float:
        return self._level

    @level.setter
    def level(self, value: float) -> None:
        self._level = check_level(value)
        for scaled in (self.element, self._pivot):
            if scaled is not None:
                scaled.level = self._level

    def before_tick(self, t, x, v) -> None:
        if self._pivot is not None:
            self._pivot(x, v)


def make_assist(model, task, scenario, dt: float) -> Assist:
    outputs = [_signal(c) for c in model.mapping.outputs]
    if model.kind == "impedance":
        return Assist(ImpedanceAssist(model, scenario))
    if model.kind != "gmr":
        raise ValueError(f"--model: a {model.kind} model cannot assist a session yet (use gmr or impedance)")
    if all(name == "therapist.position" for name, _ in outputs) and scenario.assist_kind == "pivot":
        gmr, inputs = model.gmr(), _Values(model.mapping.inputs, scenario)
        axis = outputs[0][1]
        mean, cov = np.zeros(len(outputs)), np.zeros((len(outputs), len(outputs)))

        def pivot(x, v):
            gmr.predict_into(inputs.read(x, v), mean, cov)
            scenario.pivot_target = float(mean[0]) if axis in (None, 2) else scenario.pivot_target
        return Assist(None, pivot, scenario)
    if all(name.endswith("velocity") and index is not None for name, index in outputs):
        damping = task.spec.robot.admittance.damping_n_s_per_m
        return Assist(VelocityAssist(model, scenario, float(np.min(damping))))
    return Assist(TargetAssist(model, scenario))
