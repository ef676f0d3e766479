"""Building blocks of the task's JSON Schema, shared by `tasks.schema` and the goal types'
fragments (`tasks.goals`): objects that forbid unknown fields, numbers with bounds, fixed-length
vectors, bounded text, poses, parameter maps and references."""

from __future__ import annotations

from typing import Any

ID_PATTERN = "^[a-z][a-z0-9_]{0,63}$"


def obj(properties: dict[str, Any], required: list[str] | tuple[str, ...] = (), **extra) -> dict:
    schema = {"type": "object", "properties": properties, "additionalProperties": False}
    if required:
        schema["required"] = list(required)
    schema.update(extra)
    return schema


def num(minimum: float | None = None, maximum: float | None = None, exclusive_min: float | None = None,
        description: str = "") -> dict:
    schema: dict[str, Any] = {"type": "number"}
    if minimum is not None:
        schema["minimum"] = minimum
    if maximum is not None:
        schema["maximum"] = maximum
    if exclusive_min is not None:
        schema["exclusiveMinimum"] = exclusive_min
    if description:
        schema["description"] = description
    return schema


def integer(minimum: int, maximum: int, description: str = "") -> dict:
    schema: dict[str, Any] = {"type": "integer", "minimum": minimum, "maximum": maximum}
    if description:
        schema["description"] = description
    return schema


def vec(n: int, item: dict | None = None, description: str = "") -> dict:
    schema = {"type": "array", "items": item or {"type": "number"}, "minItems": n, "maxItems": n}
    if description:
        schema["description"] = description
    return schema


def text(max_length: int = 200, **extra) -> dict:
    return {"type": "string", "maxLength": max_length, **extra}


POSE = obj({"pos": vec(3, description="position [m]"),
            "quat": vec(4, description="orientation, unit quaternion wxyz")}, ["pos", "quat"])
PARAMS = {"type": "object", "propertyNames": {"pattern": "^[a-z][a-z0-9_]{0,63}$"},
          "additionalProperties": {"type": ["number", "boolean", "string"]},
          "description": "parameter overrides by name; ranges come from the asset's ParamSpec"}
REF = {"type": "string", "pattern": ID_PATTERN}
LEVEL = {"type": "string", "pattern": "^(floor|[a-z][a-z0-9_]{0,63}(/[A-Za-z0-9_]{1,64})?)$",
         "description": "'floor', an object id (its first support surface) or 'object_id/support_name'"}


def goal(kind: str, properties: dict, required: list[str] | tuple[str, ...]) -> dict:
    """The schema of one goal type: `id`, `type` (the constant `kind`) and its own fields."""
    return obj({"id": REF, "type": {"const": kind}, **properties}, ["id", "type", *required])
