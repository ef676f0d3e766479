"""What every goal type declares (`GoalType`), its typed fields (`GoalSpec`), its live tracker
(`Tracker`) and the state a tracker reads each tick (`GoalState`). See `tasks.goals` for the guide."""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

from tasks.model import Section
from tasks.schema_blocks import goal as goal_schema

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np

    from tasks.compile import CompiledScene, GoalTargets
    from tasks.resolved import ResolvedTask
    from tasks.scoring import GoalScore
    from tasks.validation import ObjectInfo

Error = tuple[str, str]


@dataclass(frozen=True)
class GoalSpec(Section):
    """The fields every goal has; a goal type's dataclass adds its own (same names as the document)."""

    id: str
    type: str


@dataclass(frozen=True)
class SceneNeeds:
    """What a goal type needs of the compiled scene.

    affordance: the affordance kind its object must have ("paintable", "joint", "grasp"; None: any);
    attach: how the robot holds the object for the scripted run ("connect": its working point to the
    held site, "weld": the flange to the carried body, None: not held);
    loose: the object gets a free joint (it is carried between levels);
    sites, geoms, joints: affordance kinds whose sites, geoms and joints the compiler resolves for the
    tracker (`GoalTargets`); sensors: sensor names the tracker reads; textures: textures it paints."""

    affordance: str | None = None
    attach: Literal["connect", "weld"] | None = None
    loose: bool = False
    sites: tuple[str, ...] = ()
    geoms: tuple[str, ...] = ()
    joints: bool = False
    sensors: tuple[str, ...] = ()
    textures: tuple[str, ...] = ()


@dataclass(frozen=True)
class FieldHint:
    """How the editor's goal form shows one field: its label (with the unit), and a widget when
    it is not a plain number or text ("object": the scene's objects, "face": the object's paintable
    faces, "level": floor or a support surface)."""

    label: str
    widget: Literal["number", "text", "object", "face", "level"] = "number"


@dataclass
class GoalState:
    """What a tracker reads each tick. The runtime that owns the scene fills it before every
    `Tracker.update`: a runtime stepping MuJoCo after each `mj_step`, a patient session after
    each 1 kHz tick (writing the measured robot state into `data` first). Arrays are allocated once
    and overwritten in place; a tracker keeps no reference to a value across ticks.

    model, data: the task's compiled scene (`CompiledScene.model`) and its current `mujoco.MjData`
      (joint positions `qpos`, body poses `xpos`, contacts `contact`/`ncon`, sensors `sensordata`);
    tool_pos (3,) m, tool_quat (4,) wxyz: the tool's working point in the world frame;
    tool_force (3,) N: the force the tool applies to the task, world frame (F/T sensor after bias and
      gravity compensation, or the simulated contact force);
    toe_heights_m (2,) m: the patient's left and right toe heights over the floor or belt (a gait
      model in simulation, markers in a session; NaN when not measured);
    simulated: True when MuJoCo steps `data` (its contacts and sensors are live);
      False when a runtime only mirrors poses into it and renders contact itself (a patient session):
      contact-driven trackers then read `tool_pos` and `tool_force` instead."""

    model: Any
    data: Any
    tool_pos: "np.ndarray" = field(default_factory=lambda: _array([0.0, 0.0, 0.0]))
    tool_quat: "np.ndarray" = field(default_factory=lambda: _array([1.0, 0.0, 0.0, 0.0]))
    tool_force: "np.ndarray" = field(default_factory=lambda: _array([0.0, 0.0, 0.0]))
    toe_heights_m: "np.ndarray" = field(default_factory=lambda: _array([float("nan")] * 2))
    simulated: bool = True


def _array(values):
    import numpy as np  # here, not at import: `import tasks` stays free of numpy

    return np.array(values, dtype=float)


class Tracker(abc.ABC):
    """Follows one goal live. Everything it needs from the scene (ids, addresses, masks) is resolved
    in `__init__`; `update` reads arrays only (no dict or name look-ups) and keeps a state of fixed
    size, so a tick costs the same at the first second and the thousandth."""

    contact_every_tick: ClassVar[bool] = False  # contact-driven: sample every tick (others may be decimated)
    # whether `update` reads MuJoCo's kinematics of `data` (body or site poses, contacts), not only
    # `qpos` and the state's arrays: a runtime that mirrors qpos may then skip `mj_kinematics` for it
    reads_kinematics: ClassVar[bool] = True
    # where the kinematics it reads are only some bodies' positions (`data.xpos`): their ids
    reads_body_positions: tuple[int, ...] = ()

    def __init__(self, goal: GoalSpec):
        self.goal = goal

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget everything seen (a new run or attempt)."""

    @abc.abstractmethod
    def update(self, state: GoalState, t: float) -> None:
        """Take one sample of the goal's signal at time `t` (s)."""

    @abc.abstractmethod
    def score(self) -> "GoalScore":
        """The goal's progress so far: progress 0..1, done, details with units in their names."""

    def progress(self) -> float:
        return self.score().progress


class GoalType(abc.ABC):
    """One kind of goal. A module in `tasks/goals/` subclasses it and calls `register(Kind())`.

    name: the document's `type`; title: in words, for the editor; spec: the frozen dataclass of its
    fields; properties/required: the JSON Schema of its own fields (the one statement of their
    rules); needs: what the compiled scene must hold for it; form: editor hints per field;
    defaults: a new goal's starting values; id_stem: how a new goal's id begins."""

    name: ClassVar[str]
    title: ClassVar[str]
    spec: ClassVar[type[GoalSpec]]
    properties: ClassVar[dict[str, dict]]
    required: ClassVar[tuple[str, ...]]
    needs: ClassVar[SceneNeeds] = SceneNeeds()
    form: ClassVar[dict[str, FieldHint]] = {}
    defaults: ClassVar[dict[str, Any]] = {}
    id_stem: ClassVar[str] = "goal"  # a new goal's id starts with it

    def schema(self) -> dict:
        """The JSON Schema of one goal of this type (`id`, `type` and its own fields)."""
        return goal_schema(self.name, self.properties, self.required)

    # -- validation, beyond the schema (the scene's items are known here)
    def check(self, goal: dict, path: str, item: "ObjectInfo | None", objects: dict[str, "ObjectInfo"]) -> list[Error]:
        """Errors of `goal` (the document's dict, schema-valid) that need the asset library; `item`
        is its object (None when it has none or its asset is unknown). Default: the object must
        have an affordance of kind `needs.affordance`."""
        kind = self.needs.affordance
        if item is None or kind is None or not item.affordances:
            return []
        if not any(a.kind == kind for a in item.affordances):
            return [(f"{path}.object", f"{goal['object']!r} ({item.asset.id}) has no {kind} for {self.name}")]
        return []

    # -- compiling
    def targets(self, goal: GoalSpec, rt: "ResolvedTask", targets: "GoalTargets") -> None:
        """Fill `targets` (the MuJoCo names the tracker reads) for `goal`: by default the sites of its
        object's affordances of the kinds in `needs.sites`, the geoms of those in `needs.geoms`, and
        with `needs.joints` its joints."""
        from assets.layout import site_name

        oid = getattr(goal, "object", None)
        if oid is None:
            return
        prefix = f"{oid}/"
        for aff in rt.objects[oid].affordances:
            if aff.kind in self.needs.sites and self._wants(goal, aff):
                targets.sites.append(site_name(prefix, aff))
            if aff.kind in self.needs.geoms and self._wants(goal, aff) and aff.data.get("geom"):
                targets.geoms.append(prefix + aff.data["geom"])
            if self.needs.joints and aff.kind == "joint" and aff.joint:
                targets.joints.append(prefix + aff.joint)

    def add_sensors(self, spec, goal: GoalSpec, targets: "GoalTargets") -> None:
        """Add the MuJoCo sensors its tracker reads to the scene's `spec` (a `mujoco.MjSpec`, with the
        robot and its tool), naming them in `targets.sensors` (default: none)."""

    def _wants(self, goal: GoalSpec, aff) -> bool:
        """Whether an affordance of a wanted kind is this goal's (default: all of them)."""
        return True

    # -- running and reporting
    @abc.abstractmethod
    def tracker(self, goal: GoalSpec, scene: "CompiledScene") -> Tracker:
        """A live tracker of `goal` on the compiled `scene` (ids resolved here, once)."""

    @abc.abstractmethod
    def describe(self, goal: GoalSpec, score: dict) -> str:
        """One line a therapist reads, from a `GoalScore.to_json()`."""

    # -- the editor
    def new_goal(self, goal: dict, task, object_id: str | None) -> dict:
        """Fit a new goal (the defaults with `id`, `type` and `object` set) to the task, e.g. pick
        the object's first paintable face. Raises ValueError when it cannot fit."""
        return goal

    def field_hint(self, name: str) -> FieldHint:
        return self.form.get(name) or FieldHint(name.replace("_", " "), "object" if name == "object" else "number")


def spec_fields(cls: type[GoalSpec]) -> list[str]:
    """The field names of a goal dataclass beyond `id` and `type`."""
    return [f.name for f in dataclasses.fields(cls) if f.name not in ("id", "type")]
