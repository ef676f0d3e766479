"""What the panels' inputs share: numbers typed as text (refused with a message, never blanked or
clamped by the page), angles shown in degrees while the document keeps radians, library
parameters' labels and hints, and refusals worded with the field's label instead of its JSON path.

A viser number input drops what is not a number as it is typed, so "abc" leaves an empty field and
the old value is applied silently; a text input keeps what was typed, and `NumberField.value`
refuses it naming the field ("x [m]: must be a number").
"""

from __future__ import annotations

import math
import re
from typing import Any

import assets
from tasks.editing import EditError

from studio.editor.labels import friendly_label

_OBJECT_PARAM = re.compile(r"^objects\[(\d+)\]\.params\.(\w+)$")
_OBJECT_POSE = re.compile(r"^objects\[(\d+)\]\.pose")
_LEVEL_PARAM = re.compile(r"^difficulty\.levels\.[^.]+\.overrides\.(\w+)\.(\w+)$")
_GOAL_FIELD = re.compile(r"^goals\[(\d+)\]\.(\w+)$")
_SECTION_LABELS = {"metadata.name": "Name", "metadata.purpose": "Purpose", "patient.stance": "stance",
                   "robot.base": "robot base", "file": "File name", "difficulty.levels": "level name",
                   "difficulty.active": "Active level"}


_CHAPTER_NOTES = (  # thesis references: for the notes, not for what a therapist reads
    (re.compile(r"\s*\([^)]*\bch\. ?\d[^)]*\)"), ""),
    (re.compile(r"(?i)\b(?:of )?(?:the )?thesis(?:'s)? ch\. ?\d+(?:\s*(?:/|and)\s*\d+)*:?\s*"), ""),
    (re.compile(r"(?i)\bch\. ?\d+(?:\s*(?:/|and)\s*\d+)*:\s*"), ""),
    (re.compile(r"(?i)\bthe thesis(?:'s)? "), "the "),
)


def plain_words(text: str) -> str:
    """`text` without thesis chapter references ("Thesis ch. 3: a bar ..." -> "A bar ...")."""
    for pattern, replacement in _CHAPTER_NOTES:
        text = pattern.sub(replacement, text)
    text = " ".join(text.split())
    return text[:1].upper() + text[1:]


def rule_text(exc: Exception) -> str:
    return " ".join(str(exc).split())


def format_number(value: float) -> str:
    """A number as a therapist types it: no trailing zeros, no exponent for everyday sizes."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return str(value)
    return f"{value:.10g}"


class FieldError(EditError):
    """What was typed into a field is not a value of its kind; `path` is the field's label."""


class NumberField:
    """A number input shown as text. `value` is the typed number (float; an int for whole-number
    fields) or `FieldError(label, "must be a number")`; setting it shows the number."""

    def __init__(self, gui, label: str, value: float = 0.0, *, integer: bool = False, hint: str | None = None):
        self.label, self.integer = label, integer
        self.handle = gui.add_text(label, format_number(value), hint=hint)

    @property
    def value(self) -> float:
        text = str(self.handle.value).strip().replace(",", ".")
        try:
            number = float(text)
        except ValueError:
            raise FieldError(self.label, f"must be a number (got {self.handle.value!r})") from None
        if not math.isfinite(number):
            raise FieldError(self.label, "must be a finite number")
        if self.integer:
            if not number.is_integer():
                raise FieldError(self.label, "must be a whole number")
            return int(number)
        return number

    @value.setter
    def value(self, number: float) -> None:
        text = format_number(number)
        if self.handle.value != text:
            self.handle.value = text

    @property
    def hint(self) -> str | None:
        return self.handle.hint

    def remove(self) -> None:
        self.handle.remove()


# ---------------------------------------------------------------- library parameters

def is_angle(spec: assets.ParamSpec) -> bool:
    return (spec.unit or "") == "rad"


def param_label(spec: assets.ParamSpec) -> str:
    """"max open [deg]": angles in degrees (the document keeps radians)."""
    return friendly_label(spec.name, "deg" if is_angle(spec) else (spec.unit or ""))


def shown(spec: assets.ParamSpec, value: Any) -> Any:
    """A parameter's stored value as its field shows it (angles in degrees)."""
    if is_angle(spec) and isinstance(value, (int, float)) and not isinstance(value, bool):
        return round(math.degrees(value), 4)
    return value


def stored(spec: assets.ParamSpec, value: Any) -> Any:
    """A field's value as the parameter stores it (radians; whole numbers stay ints)."""
    if spec.choices is not None or isinstance(spec.default, bool):
        return value
    if is_angle(spec):
        return math.radians(value)
    if isinstance(spec.default, int) and float(value).is_integer():
        return int(value)
    return float(value)


def param_hint(spec: assets.ParamSpec) -> str:
    unit = "deg" if is_angle(spec) else (spec.unit or "")
    parts = [spec.description] if spec.description else []
    if spec.minimum is not None and spec.maximum is not None:
        parts.append(f"range {format_number(shown(spec, spec.minimum))} to "
                     f"{format_number(shown(spec, spec.maximum))} {unit}".strip())
    parts.append(f"default {format_number(shown(spec, spec.default))}")
    return "; ".join(parts)


def check_angle_range(spec: assets.ParamSpec, degrees: float) -> None:
    """Refuse an angle outside the parameter's range in the degrees the therapist typed (the
    library's own rule would speak radians)."""
    lo, hi = (shown(spec, v) if v is not None else None for v in (spec.minimum, spec.maximum))
    if (lo is not None and degrees < lo - 1e-9) or (hi is not None and degrees > hi + 1e-9):
        raise FieldError(param_label(spec), f"must be between {lo:g} and {hi:g} deg")


# ---------------------------------------------------------------- refusals in words

def field_label(path: str, task) -> str:
    """The label of the field a JSON path names ("objects[0].params.travel_m" -> "travel [m]");
    a label already ("x [m]") stays as it is."""
    if " " in path:
        return path
    match = _OBJECT_PARAM.match(path) or _LEVEL_PARAM.match(path)
    if match:
        name = match.group(2)
        asset_id = None
        if path.startswith("objects[") and int(match.group(1)) < len(task.objects):
            asset_id = task.objects[int(match.group(1))]["asset"]
        elif match.group(1) in task.object_ids():
            asset_id = task.object(match.group(1))["asset"]
        spec = _spec(asset_id, name)
        return param_label(spec) if spec is not None else friendly_label(name)
    if _OBJECT_POSE.match(path):
        return "position"
    match = _GOAL_FIELD.match(path)
    if match:
        return _goal_label(task, int(match.group(1)), match.group(2))
    if path in _SECTION_LABELS:
        return _SECTION_LABELS[path]
    last = path.rsplit(".", 1)[-1]
    return friendly_label(re.sub(r"\[\d*\]", "", last)) if last else path


def _goal_label(task, index: int, name: str) -> str:
    """The goal form's label of a field (its goal type's hint), else the name in words."""
    from tasks import goals as goal_registry

    kind = task.goals[index].get("type") if index < len(task.goals) else None
    if kind in goal_registry.names():
        return goal_registry.goal_type(kind).field_hint(name).label
    return friendly_label(name)


def _spec(asset_id: str | None, name: str):
    try:
        return assets.get(asset_id).param_specs().get(name) if asset_id else None
    except ValueError:
        return None


def refusal(exc: Exception, task) -> str:
    """A refused edit in the therapist's words: the field's label and the rule."""
    errors = getattr(exc, "errors", None)
    if errors:
        path, rule = errors[0]
        return f"{field_label(str(path), task)}: {' '.join(str(rule).split())}"
    return rule_text(exc)
