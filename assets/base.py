"""What every item of the asset library is: parameters with units and ranges, affordances, and
the geometry and MuJoCo bodies it builds. Items are registered by id in `assets.registry`.

Poses are position (m) + quaternion `wxyz`, in the item's own frame (origin on the floor/support
surface under the item, z up) unless a field says otherwise.

Frame conventions used by every item:
- Placed items: origin on the floor (or the support surface) under the item's centre, z up, and the
  item's front (the side the patient and the robot work at: drawer opening, paintable face, shelf
  openings) faces +x. Width runs along y, depth along x.
- Tools (`is_tool=True`) are built in the robot flange frame: origin at the flange face, +z the
  approach direction out of the flange.
- Affordance frames: grasp z = the approach direction of the hand/tool (into the item); paintable and
  contact z = the outward normal, x along the face's width, y up the face; support z = up.
- `build(spec, body, params, prefix)` names everything `{prefix}...`: geoms and joints by part/joint
  name (e.g. `{prefix}paint_face`, `{prefix}roller`, `{prefix}slide`), child bodies by link name, and
  one site per placed affordance, `{prefix}{kind}/{name}` (`assets.layout.site_name`).
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Any, Literal, Mapping

Category = Literal["FCE", "ADL", "tool", "furniture"]
CATEGORIES: tuple[str, ...] = ("FCE", "ADL", "tool", "furniture")


class ParamError(ValueError):
    """A parameter value broke its rule. `path` is the parameter name (callers prefix the JSON path)."""

    def __init__(self, path: str, rule: str):
        super().__init__(f"{path}: {rule}")
        self.path, self.rule = path, rule


@dataclass(frozen=True)
class ParamSpec:
    """One physical parameter of an item, in SI units, with its default and valid range (inclusive)."""

    name: str
    default: float | int | bool | str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    description: str = ""
    choices: tuple[str, ...] | None = None  # for string parameters

    def check(self, value: Any) -> Any:
        """Return `value` if it obeys this spec, else raise `ParamError` naming the rule."""
        if self.choices is not None:
            if value not in self.choices:
                raise ParamError(self.name, f"must be one of {', '.join(self.choices)}")
            return value
        if isinstance(self.default, bool):
            if not isinstance(value, bool):
                raise ParamError(self.name, "must be true or false")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(self.name, "must be a number")
        if not math.isfinite(value):
            raise ParamError(self.name, "must be a finite number")
        if isinstance(self.default, int) and not isinstance(self.default, bool) and int(value) != value:
            raise ParamError(self.name, "must be a whole number")
        lo, hi = self.minimum, self.maximum
        if lo is not None and hi is not None and not lo <= value <= hi:
            raise ParamError(self.name, f"must be between {_num(lo)} and {_num(hi)}")
        if lo is not None and value < lo:
            raise ParamError(self.name, f"must be >= {_num(lo)}")
        if hi is not None and value > hi:
            raise ParamError(self.name, f"must be <= {_num(hi)}")
        return value

    def to_json_schema(self) -> dict:
        if self.choices is not None:
            return {"enum": list(self.choices), "default": self.default, "description": self.description}
        if isinstance(self.default, bool):
            return {"type": "boolean", "default": self.default, "description": self.description}
        schema: dict[str, Any] = {
            "type": "integer" if isinstance(self.default, int) else "number",
            "default": self.default,
            "description": f"{self.description} [{self.unit}]" if self.unit else self.description,
        }
        if self.minimum is not None:
            schema["minimum"] = self.minimum
        if self.maximum is not None:
            schema["maximum"] = self.maximum
        return schema


def _num(x: float) -> str:
    return f"{x:g}"


AffordanceKind = Literal["grasp", "paintable", "joint", "spring", "contact", "support", "stance", "mount"]


@dataclass(frozen=True)
class Affordance:
    """Something a patient, therapist or robot can do with an item.

    - grasp: a frame the hand or the robot's tool holds (pose = the grasp frame, z along the approach).
    - paintable: a rectangular face (pose = face centre, z = outward normal, `size` = (width, height) m).
    - joint: a movable degree of freedom (`joint` names it; `data` holds type, axis, range, spring...).
    - spring: a spring acting on a joint or between two points (`data` holds stiffness N/m or N m/rad...).
    - contact: a surface the robot renders by touch (pose on the surface, z = normal).
    - support: a horizontal surface items can stand on (pose = centre, `size` = (x, y) extent m).
    - stance: where the patient stands; mount: where a tool attaches to the flange.
    """

    kind: AffordanceKind
    name: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    size: tuple[float, ...] = ()
    joint: str | None = None
    data: Mapping[str, Any] = field(default_factory=dict)


class Asset(abc.ABC):
    """Base of every library item. Subclasses set the class attributes and implement `meshes`,
    `affordances` and `build`; everything takes the resolved parameter dict from `resolve`."""

    id: str = ""
    display_name: str = ""
    category: Category = "furniture"
    description: str = ""
    params: tuple[ParamSpec, ...] = ()
    is_tool: bool = False  # tools are built on the robot's flange, not placed in the room

    def param_specs(self) -> dict[str, ParamSpec]:
        return {p.name: p for p in self.params}

    def resolve(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Defaults with `overrides` applied; every value checked, unknown names refused."""
        specs = self.param_specs()
        values = {name: spec.default for name, spec in specs.items()}
        for name, value in (overrides or {}).items():
            if name not in specs:
                known = ", ".join(sorted(specs)) or "none"
                raise ParamError(name, f"unknown parameter of {self.id} (known: {known})")
            values[name] = specs[name].check(value)
        return values

    def range_at_defaults(self, name: str) -> tuple[float, float, str] | None:
        """(low, high, rule) of numeric parameter `name` that `resolve` accepts with every other
        parameter at its default, when a rule tying parameters together narrows the spec's own
        range (`rule` is that rule's message, e.g. "must be at most depth_m - 0.08 m (0.42 m)");
        None when nothing narrows it. Found by bisection over the spec's range."""
        spec = self.param_specs()[name]
        if spec.choices is not None or isinstance(spec.default, bool) or spec.minimum is None \
                or spec.maximum is None:
            return None
        whole = isinstance(spec.default, int)
        rules = {}

        def accepted(value) -> bool:
            try:
                self.resolve({name: int(round(value)) if whole else value})
            except ParamError as exc:  # a rule of this parameter, or of another one it bounds
                rules.setdefault(value, exc.rule if exc.path == name else f"{exc.path} {exc.rule}")
                return False
            return True

        def edge(good: float, bad: float) -> tuple[float, str]:
            """The last accepted value towards `bad`, and the rule just beyond it."""
            for _ in range(60):
                mid = (good + bad) / 2
                good, bad = (mid, bad) if accepted(mid) else (good, mid)
                if abs(bad - good) <= (0.5 if whole else 1e-9 * max(1.0, abs(good))):
                    break
            return (round(good) if whole else good), rules.get(bad, "")

        low, high = spec.minimum, spec.maximum
        if not accepted(spec.default):
            return None  # the defaults themselves clash: nothing sensible to report
        (narrowed_low, low_rule), (narrowed_high, high_rule) = (
            (end, "") if accepted(end) else edge(spec.default, end) for end in (low, high))
        if (narrowed_low, narrowed_high) == (low, high):
            return None
        return narrowed_low, narrowed_high, "; ".join(r for r in (low_rule, high_rule) if r)

    @abc.abstractmethod
    def meshes(self, params: Mapping[str, Any]) -> dict:
        """Named trimesh parts in the item frame (watertight where they have volume)."""

    @abc.abstractmethod
    def affordances(self, params: Mapping[str, Any]) -> list[Affordance]:
        """What a patient, therapist or robot can do with the item, in the item frame."""

    @abc.abstractmethod
    def build(self, spec, body, params: Mapping[str, Any], prefix: str) -> None:
        """Add this item's geoms, joints, springs, sites and inertias to `body` of `spec`
        (a `mujoco.MjSpec`), every name starting with `prefix`."""
