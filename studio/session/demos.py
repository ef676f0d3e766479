"""Session folders as LfD demonstrations: `rehab-studio learn` reads a recorded session directly,
by signal name (`patient.position`, `robot.tool_velocity`, `hand.force`, `therapist.position`, ...),
and a model records the task it was learnt on (the task's content hash) and its signals, so that
`run --mode assist` can refuse a model learnt on another task. `RECIPES` says what to learn for
each goal type (the CLI's `learn --recipe` and the dashboard's learn button share it)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


def is_session(path) -> bool:
    from studio.recording.folder import METADATA

    p = Path(path)
    return p.is_dir() and (p / METADATA).is_file()


def read_session_demonstration(folder, label: str = ""):
    """An `lfd.Demonstration` of every finite signal of a session folder (NaN signals, e.g. the
    virtual humans' forces on a real robot, are left out), and the session's task hash."""
    import lfd
    from studio.recording import open_session

    session = open_session(folder)
    signals, units = {}, session.units
    for name, (t, values) in session.signals.items():
        if len(t) >= 4 and np.all(np.isfinite(values)):
            signals[name] = values
            time = t
    if not signals:
        raise ValueError(f"{folder}: the session holds no complete signal to learn from")
    demo = lfd.Demonstration.from_arrays(time, signals, units, label=label, source=str(folder))
    return demo, session.metadata.get("task_hash")


def read_demonstrations(paths) -> tuple[list, str | None]:
    """Demonstrations from files (CSV/NPZ) or session folders; the task hash they share (None
    when none is a session). Sessions of different tasks are refused, naming both."""
    import lfd

    demos, hashes = [], {}
    for path in paths:
        if is_session(path):
            demo, digest = read_session_demonstration(path)
            hashes[str(path)] = digest
            demos.append(demo)
        else:
            demos.append(lfd.read_demonstration(path))
    distinct = sorted(set(hashes.values()))
    if len(distinct) > 1:
        first = next(p for p, h in hashes.items() if h == distinct[0])
        other = next(p for p, h in hashes.items() if h == distinct[1])
        raise ValueError(f"DEMO: {first} and {other} were recorded on different tasks "
                         f"({distinct[0][:19]}... vs {distinct[1][:19]}...)")
    return demos, (distinct[0] if distinct else None)


# ------------------------------------------------------------------------------- recipes

@dataclass(frozen=True)
class Recipe:
    """How to learn a therapist's behaviour for one goal type from session recordings.

    kind: "impedance" (ch. 5: the therapist's stiffness from the performance differential between
    assisted and unassisted sessions, `lfd.consecutive` + `lfd.ImpedanceModel`; `inputs` is the
    position, `outputs` the sensed force) or "gmr" (GMR of `outputs` on `inputs`, from the assisted
    sessions alone). A column's `[axis]`, `[plane0]`, `[plane1]` stand for the components along
    which the tool moved most in the demonstrations (the drawer's pull, the painted face's plane),
    so one recipe serves a task however it is placed."""

    kind: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    components: int
    source: str


RECIPES = {
    "drawer_open": Recipe("impedance", ("robot.tool_position[axis]",), ("hand.force[axis]",), 3,
                          "ch. 5: the therapist's pull as a stiffness on the drawer's opening"),
    "bar_hold": Recipe("gmr", ("patient.position[2]", "patient.velocity[2]"), ("therapist.position[2]",), 6,
                       "ch. 3: the therapist's end height on the patient's end height and speed"),
    "gait_steps": Recipe("gmr", ("patient.position[2]", "patient.velocity[2]"), ("therapist.position[2]",), 6,
                         "ch. 4: the harness height the therapist gave, on the pelvis's height and speed"),
    "paint_coverage": Recipe("gmr", ("robot.tool_position[plane0]", "robot.tool_position[plane1]"),
                             ("robot.tool_velocity[plane0]", "robot.tool_velocity[plane1]"), 8,
                             "ch. 6 imitation: the roller's velocity over the face, on its place on the face"),
    "crate_transfer": Recipe("gmr", ("robot.tool_position[0]", "robot.tool_position[1]", "robot.tool_position[2]"),
                             ("robot.tool_velocity[0]", "robot.tool_velocity[1]", "robot.tool_velocity[2]"), 8,
                             "ch. 6 imitation: the crate's carrying velocity on its position"),
}
RECIPE_SAMPLES, RECIPE_REG, RECIPE_SEED = 100, 1e-4, 0


def task_document(folder) -> dict:
    """The task a session folder was recorded on (its metadata JSON)."""
    import json

    from studio.recording.folder import METADATA

    return json.loads((Path(folder) / METADATA).read_text(encoding="utf-8")).get("task", {})


def recipe_for(document: dict) -> tuple[str, Recipe]:
    """(goal type, recipe) for a task document: its first goal that has one."""
    kinds = [g.get("type") for g in document.get("goals", [])]
    for kind in kinds:
        if kind in RECIPES:
            return kind, RECIPES[kind]
    raise ValueError(f"learn: no recipe for the goals {', '.join(map(str, kinds)) or '(none)'} "
                     f"(recipes: {', '.join(RECIPES)})")


def resolve_columns(columns, demos) -> list[str]:
    """`columns` with `[axis]`/`[plane0]`/`[plane1]` replaced by the components of the tool's
    position with the largest range over `demos` (the first, and the two first)."""
    ranges = np.zeros(3)
    for demo in demos:
        values = demo["robot.tool_position"].values
        ranges = np.maximum(ranges, values.max(axis=0) - values.min(axis=0))
    order = [int(i) for i in np.argsort(-ranges)]
    names = {"axis": order[0], "plane0": min(order[:2]), "plane1": max(order[:2])}
    out = []
    for column in columns:
        name, bracket, rest = column.partition("[")
        key = rest.rstrip("]")
        out.append(f"{name}[{names[key]}]" if bracket and key in names else column)
    return out


def learn_recipe(recipe: Recipe, assisted, unassisted=(), samples: int = RECIPE_SAMPLES, reg: float = RECIPE_REG,
                 seed: int = RECIPE_SEED):
    """The `lfd.LearntModel` of `recipe` from session folders: `assisted` (the good
    demonstrations) and, for an impedance recipe, `unassisted` (the patient alone). Its training
    records the recipe, the columns, the demonstrations and the task hash they share."""
    import lfd

    demos, digest = read_demonstrations(list(assisted))
    alone = []
    if recipe.kind == "impedance":
        if not unassisted:
            raise ValueError(f"unassisted: the recipe ({recipe.source}) learns from the difference to sessions "
                             f"of the patient alone; record at least one unassisted session")
        alone, other = read_demonstrations(list(unassisted))
        if None not in (digest, other) and other != digest:
            raise ValueError("DEMO: the assisted and unassisted sessions were recorded on different tasks")
    inputs, outputs = resolve_columns(recipe.inputs, demos + alone), resolve_columns(recipe.outputs, demos + alone)
    if recipe.kind == "impedance":
        diff = lfd.consecutive(demos, alone, position=inputs[0], force=outputs[0], n_samples=samples)
        X, mapping = diff.positions, diff.mapping
    else:
        X, mapping = lfd.simultaneous(demos, inputs, outputs, n_samples=samples)
    fitted = lfd.GMMEstimator(min(recipe.components, X.shape[0]), reg=reg, seed=seed).fit(X)
    behaviour = fitted.model_
    if recipe.kind == "impedance":
        behaviour = lfd.ImpedanceModel.fit(fitted.model_, diff.goal, assisted=diff.assisted, unassisted=diff.unassisted)
    training = {"mode": "consecutive" if recipe.kind == "impedance" else "simultaneous", "recipe": recipe.source,
                "inputs": inputs, "outputs": outputs, "n_components": fitted.model_.n_components,
                "n_samples_per_demonstration": samples, "reg": reg, "seed": seed,
                "demonstrations": {"assisted": [str(p) for p in assisted], "unassisted": [str(p) for p in unassisted]},
                "log_likelihood": fitted.report_.log_likelihood, "converged": fitted.report_.converged}
    if digest is not None:
        training["task_hash"] = digest
    return lfd.LearntModel(behaviour, mapping, training)
