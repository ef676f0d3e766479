"""Validation of a task document: the JSON Schema (all errors, each as `path: rule`) and the semantic
checks the schema cannot express (assets exist, parameters within their `ParamSpec` ranges, unique
ids, goals referring to existing objects and faces, unit quaternions, finite numbers)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Iterable, Iterator

from tasks.goals import registry as goal_registry
from tasks.schema import current_schema


@dataclass(frozen=True)
class ObjectInfo:
    """An object as validation sees it: its asset and its affordances at its own parameters."""

    asset: Any
    data: dict
    affordances: tuple = ()


Error = tuple[str, str]  # (JSON path such as "objects[2].params.mass_kg", rule)

QUAT_NORM_TOLERANCE = 1e-3


class TaskValidationError(ValueError):
    """A task document broke one or more rules. `errors` lists every (path, rule) found; the message
    is one line: the first error, and how many more there are."""

    def __init__(self, errors: Iterable[Error]):
        self.errors: list[Error] = list(errors) or [("", "invalid task")]
        first = format_error(self.errors[0])
        more = len(self.errors) - 1
        super().__init__(first + (f" (and {more} more error{'s' * (more > 1)})" if more else ""))


def format_error(error: Error) -> str:
    path, rule = error
    return f"{path}: {rule}" if path else rule


def json_path(parts: Iterable[Any]) -> str:
    """`["objects", 2, "params", "mass_kg"]` -> `objects[2].params.mass_kg`."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        elif re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", str(part)):
            out += f".{part}" if out else str(part)
        else:
            out += f"[{_quote(str(part))}]"
    return out


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


# ---------------------------------------------------------------- JSON Schema

def _validator():
    return _validator_for(goal_registry.generation())


@lru_cache(maxsize=1)
def _validator_for(generation: int):
    import jsonschema

    schema = current_schema()
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


_TYPE_WORDS = {"object": "an object", "array": "a list", "string": "a string", "number": "a number",
               "integer": "a whole number", "boolean": "true or false", "null": "null"}


def _type_rule(expected) -> str:
    names = expected if isinstance(expected, list) else [expected]
    return "must be " + " or ".join(_TYPE_WORDS.get(n, n) for n in names)


def _schema_rule(err) -> tuple[list, str]:
    """(path parts, rule) for one jsonschema error, in our own words."""
    path = list(err.absolute_path)
    kind, value = err.validator, err.validator_value
    if kind == "required":
        missing = err.message.split("'")[1] if "'" in err.message else "?"
        return path + [missing], "is required"
    if kind == "additionalProperties":
        extras = sorted(set(err.instance) - set(err.schema.get("properties", {})))
        allowed = ", ".join(err.schema.get("properties", {})) or "none"
        return path + [extras[0] if extras else "?"], f"unknown field (allowed: {allowed})"
    if kind == "type":
        return path, _type_rule(value)
    if kind in ("enum",):
        return path, "must be one of " + ", ".join(map(str, value))
    if kind == "const":
        return path, f"must be {value!r}".replace("'", '"')
    if kind == "minimum":
        return path, f"must be >= {value:g}"
    if kind == "maximum":
        return path, f"must be <= {value:g}"
    if kind == "exclusiveMinimum":
        return path, f"must be > {value:g}"
    if kind == "exclusiveMaximum":
        return path, f"must be < {value:g}"
    if kind in ("minItems", "maxItems"):
        lo, hi = err.schema.get("minItems"), err.schema.get("maxItems")
        if lo == hi:
            return path, f"must have exactly {lo} items"
        return path, f"must have at least {lo} items" if kind == "minItems" else f"must have at most {hi} items"
    if kind == "minLength":
        return path, "must not be empty" if value == 1 else f"must have at least {value} characters"
    if kind == "maxLength":
        return path, f"must have at most {value} characters"
    if kind in ("minProperties", "maxProperties"):
        fields = list(err.schema.get("properties", {}))
        if fields and value == 1:
            return path, f"must give exactly one of {', '.join(fields)}"
        word = "at least" if kind == "minProperties" else "at most"
        return path, f"must have {word} {value} entr{'y' if value == 1 else 'ies'}"
    if kind == "pattern":
        return path, ("must be lowercase letters, digits and _, starting with a letter (at most 64)"
                      if "a-z0-9_" in value and "floor" not in value else f"must match {value}")
    if kind == "propertyNames":
        return path, "has an invalid key " + _quote(str(err.instance))[:80]
    return path, err.message[:200]


def schema_errors(data: Any) -> list[Error]:
    errors = []
    for err in _validator().iter_errors(data):
        # an if/then branch reports its own errors; the combinator error itself adds nothing
        if err.validator in ("allOf", "if", "then"):
            continue
        parts, rule = _schema_rule(err)
        errors.append((parts, rule))
    errors.sort(key=lambda e: [(0, p, "") if isinstance(p, int) else (1, 0, str(p)) for p in e[0]])
    return _dedupe((json_path(p), r) for p, r in errors)


def _dedupe(errors: Iterable[Error]) -> list[Error]:
    seen, out = set(), []
    for e in errors:
        if e not in seen:
            seen.add(e)
            out.append(e)
    return out


# ---------------------------------------------------------------- semantic checks

def non_finite_numbers(data: Any, path: tuple = ()) -> Iterator[Error]:
    """Every NaN or infinity in the document (JSON allows none; Python's parser lets them in)."""
    if isinstance(data, float) and not math.isfinite(data):
        yield json_path(path), "must be a finite number"
    elif isinstance(data, dict):
        for k, v in data.items():
            yield from non_finite_numbers(v, path + (k,))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            yield from non_finite_numbers(v, path + (i,))


def quaternion_error(quat: Any) -> str | None:
    """The rule a quaternion of 4 numbers breaks, or None if it is a unit quaternion (or not 4 numbers:
    the schema reports that)."""
    if not isinstance(quat, (list, tuple)) or len(quat) != 4 or not all(_is_number(q) for q in quat):
        return None  # the shape is the schema's to report
    if not all(math.isfinite(q) for q in quat):
        return "must be finite numbers"
    norm = math.sqrt(sum(q * q for q in quat))
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        return f"must have unit norm (norm is {norm:.4g})"
    return None


def _dict(x: Any) -> dict:
    return x if isinstance(x, dict) else {}


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _poses(data: dict) -> Iterator[tuple[str, Any]]:
    robot, patient, ar = _dict(data.get("robot")), _dict(data.get("patient")), _dict(data.get("ar"))
    yield "robot.base", robot.get("base")
    home = _dict(robot.get("home"))
    if "tool_pose" in home:
        yield "robot.home.tool_pose", home["tool_pose"]
    yield "patient.stance", patient.get("stance")
    for i, obj in enumerate(data.get("objects") or []):
        if isinstance(obj, dict):
            yield f"objects[{i}].pose", obj.get("pose")
    for section, key in (("screen", "pose"), ("projector", "pose"), ("viewer", "tracker_pose")):
        part = ar.get(section)
        if isinstance(part, dict) and key in part:
            yield f"ar.{section}.{key}", part[key]


def param_errors(asset, params: Any, path: str) -> list[Error]:
    """Each override checked on its own against the asset's ParamSpec (so every bad one is reported)."""
    from assets import ParamError

    if not isinstance(params, dict):
        return []
    errors = []
    for name, value in params.items():
        try:
            asset.resolve({name: value})
        except ParamError as exc:
            errors.append((f"{path}.{exc.path}", exc.rule))
    if not errors:  # each value is fine alone; rules that tie parameters together
        try:
            asset.resolve(params)
        except ParamError as exc:
            errors.append((f"{path}.{exc.path}", exc.rule))
    return errors


def lookup_asset(asset_id: Any):
    """The library item for `asset_id`, or None when there is none."""
    import assets

    if not isinstance(asset_id, str):
        return None
    try:
        return assets.get(asset_id)
    except ValueError:
        return None


def _known_assets() -> str:
    import assets

    return ", ".join(a.id for a in assets.all_assets()) or "none registered"


def semantic_errors(data: dict, structure_ok: bool = True) -> list[Error]:
    """The rules beyond the schema. With `structure_ok=False` (the schema found errors) a section
    whose shape is broken is skipped: the schema has already named what is wrong there."""
    errors: list[Error] = list(non_finite_numbers(data))
    objects: dict = {}

    def guarded(check) -> None:
        try:
            check()
        except (TypeError, KeyError, AttributeError, IndexError):
            if structure_ok:
                raise

    def poses():
        for path, pose in _poses(data):
            if isinstance(pose, dict) and "quat" in pose:
                rule = quaternion_error(pose["quat"])
                if rule:
                    errors.append((f"{path}.quat", rule))

    guarded(poses)
    guarded(lambda: errors.extend(_tool_errors(data.get("robot"))))
    guarded(lambda: errors.extend(home_errors(data.get("robot"))))
    guarded(lambda: objects.update(_object_table(data.get("objects"), errors)))
    guarded(lambda: errors.extend(_goal_errors(data.get("goals"), objects)))
    guarded(lambda: errors.extend(_difficulty_errors(data.get("difficulty"), objects)))
    return errors


def _tool_errors(robot: Any) -> list[Error]:
    tool = robot.get("tool") if isinstance(robot, dict) else None
    if not isinstance(tool, dict) or not isinstance(tool.get("asset"), str):
        return []
    asset = lookup_asset(tool["asset"])
    if asset is None:
        return [("robot.tool.asset", f"unknown asset {tool['asset']!r} (known: {_known_assets()})")]
    if not asset.is_tool:
        return [("robot.tool.asset", f"{asset.id!r} is not a tool")]
    return param_errors(asset, tool.get("params"), "robot.tool.params")


def home_errors(robot: Any) -> list[Error]:
    """Joint angles of `robot.home.joints_rad` outside the arm's joint limits."""
    from haptics.robot.description import SIA5

    home = robot.get("home") if isinstance(robot, dict) else None
    joints = home.get("joints_rad") if isinstance(home, dict) else None
    if not isinstance(joints, list) or len(joints) != SIA5.nq:
        return []  # the schema reports the shape
    errors = []
    for i, (value, name, lo, hi) in enumerate(zip(joints, SIA5.joint_names, SIA5.lower, SIA5.upper)):
        if _is_number(value) and math.isfinite(value) and not lo - 1e-9 <= value <= hi + 1e-9:
            errors.append((f"robot.home.joints_rad[{i}]", f"must be between {lo:.4f} and {hi:.4f} "
                                                           f"(joint {name}'s limits in rad)"))
    return errors


def _object_table(objects: Any, errors: list[Error]) -> dict[str, tuple[Any, dict]]:
    """id -> (asset, object dict) for the well-formed objects; errors appended for the rest."""
    table: dict[str, tuple[Any, dict]] = {}
    for i, obj in enumerate(objects if isinstance(objects, list) else []):
        if not isinstance(obj, dict):
            continue
        oid = obj.get("id")
        if isinstance(oid, str) and oid in table:
            errors.append((f"objects[{i}].id", f"duplicate id {oid!r}"))
            continue
        asset = lookup_asset(obj.get("asset"))
        if isinstance(obj.get("asset"), str) and asset is None:
            errors.append((f"objects[{i}].asset", f"unknown asset {obj['asset']!r} (known: {_known_assets()})"))
        elif asset is not None and asset.is_tool:
            errors.append((f"objects[{i}].asset", f"{asset.id!r} is a tool; set it as robot.tool"))
        elif asset is not None:
            errors += param_errors(asset, obj.get("params"), f"objects[{i}].params")
        if isinstance(oid, str):
            table[oid] = (asset, obj)
    return table


def _affordances(asset, obj: dict) -> tuple:
    """The affordances of an object at its own (valid) parameters, or () when they are invalid."""
    try:
        return tuple(asset.affordances(asset.resolve(obj.get("params") or {})))
    except ValueError:
        return ()


def _goal_errors(goals: Any, objects: dict) -> list[Error]:
    errors, seen = [], set()
    infos: dict[str, ObjectInfo] = {}

    def info(oid: str) -> ObjectInfo | None:
        if oid not in infos and oid in objects and objects[oid][0] is not None:
            asset, obj = objects[oid]
            infos[oid] = ObjectInfo(asset, obj, _affordances(asset, obj))
        return infos.get(oid)

    table = _InfoTable(objects, info)
    for i, goal in enumerate(goals if isinstance(goals, list) else []):
        if not isinstance(goal, dict):
            continue
        path = f"goals[{i}]"
        gid = goal.get("id")
        if isinstance(gid, str):
            if gid in seen:
                errors.append((f"{path}.id", f"duplicate goal id {gid!r}"))
            seen.add(gid)
        if goal.get("type") not in goal_registry.names():
            continue  # the schema names the bad type
        ref = goal.get("object")
        if isinstance(ref, str) and ref not in objects:
            errors.append((f"{path}.object", f"no object with id {ref!r}"))
            continue
        item = info(ref) if isinstance(ref, str) else None
        errors += goal_registry.goal_type(goal["type"]).check(goal, path, item, table)
    return errors


class _InfoTable(dict):
    """object id -> ObjectInfo, built on first look-up (a goal type's `check` reads other objects)."""

    def __init__(self, objects: dict, info):
        super().__init__()
        self._objects, self._info = objects, info

    def __contains__(self, oid) -> bool:
        return oid in self._objects

    def get(self, oid, default=None):
        found = self._info(oid) if oid in self._objects else None
        return default if found is None else found

    def __getitem__(self, oid):
        found = self.get(oid)
        if found is None:
            raise KeyError(oid)
        return found


def _difficulty_errors(difficulty: Any, objects: dict) -> list[Error]:
    if not isinstance(difficulty, dict):
        return []
    errors = []
    levels = difficulty.get("levels")
    levels = levels if isinstance(levels, dict) else {}
    active = difficulty.get("active")
    if isinstance(active, str) and levels and active not in levels:
        errors.append(("difficulty.active", f"no level {active!r} (levels: {', '.join(levels)})"))
    for name, level in levels.items():
        overrides = level.get("overrides") if isinstance(level, dict) else None
        for oid, params in (overrides or {}).items() if isinstance(overrides, dict) else ():
            path = json_path(["difficulty", "levels", name, "overrides", oid])
            if oid not in objects:
                errors.append((path, f"no object with id {oid!r}"))
            elif objects[oid][0] is not None:
                level_errors = param_errors(objects[oid][0], params, path)
                if not level_errors and isinstance(params, dict):  # the level on top of the object's own
                    own = objects[oid][1].get("params")
                    combined = {**(own if isinstance(own, dict) else {}), **params}
                    level_errors = [e for e in param_errors(objects[oid][0], combined, path)
                                    if not param_errors(objects[oid][0], own, "")]
                errors += level_errors
    return errors


def validation_errors(data: Any) -> list[Error]:
    """Every rule `data` breaks, as (path, rule); [] when it is a valid task document."""
    if not isinstance(data, dict):
        return [("", f"a task document must be a JSON object, not {_TYPE_WORDS.get(_json_type(data), 'that')}")]
    errors = schema_errors(data)
    errors += [e for e in semantic_errors(data, structure_ok=not errors) if e not in errors]
    return errors


def _json_type(x: Any) -> str:
    return {dict: "object", list: "array", str: "string", bool: "boolean", type(None): "null",
            int: "integer", float: "number"}.get(type(x), "?")


def validate(data: Any) -> Any:
    """Return `data` if it is a valid task document, else raise `TaskValidationError` with every error."""
    errors = validation_errors(data)
    if errors:
        raise TaskValidationError(errors)
    return data
