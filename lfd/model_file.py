"""Model files: versioned JSON holding a learnt mixture, its signal mapping and training metadata.

    {
      "format": "rehab-studio.lfd-model",
      "version": 1,
      "mixture": {"priors": [K], "means": [K][D], "covariances": [K][D][D]},
      "signals": {"inputs":  [{"name": "patient.position", "unit": "m"}, ...],
                  "outputs": [{"name": "therapist.position", "unit": "m"}, ...]},
      "training": {"demonstrations": ["demo1.csv", ...], "n_components": K, "reg": 1e-4,
                   "created": "2026-01-01T12:00:00+00:00", ...}
    }

The data columns are the inputs followed by the outputs, so the mixture has D = n_in + n_out
features. Loading checks every field and raises `LfdInputError` naming the file and the field.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from lfd.demonstrations import SignalMapping
from lfd.errors import LfdInputError
from lfd.gmm import GaussianMixture
from lfd.gmr import GMR

FORMAT = "rehab-studio.lfd-model"
VERSION = 1


@dataclass(frozen=True, eq=False)
class LearntModel:
    """A mixture over named signal columns, plus how it was trained."""

    mixture: GaussianMixture
    mapping: SignalMapping
    training: dict = field(default_factory=dict)

    def __post_init__(self):
        if len(self.mapping.columns) != self.mixture.n_features:
            raise LfdInputError(f"signals: {len(self.mapping.columns)} columns but the mixture has "
                                f"{self.mixture.n_features} features")

    def gmr(self) -> GMR:
        return GMR(self.mixture, self.mapping.input_indices, self.mapping.output_indices)

    def to_dict(self) -> dict:
        def columns(names):
            return [{"name": n, "unit": self.mapping.unit_of(n)} for n in names]

        training = {"created": datetime.now(timezone.utc).isoformat(timespec="seconds"), **self.training}
        return {"format": FORMAT, "version": VERSION, "mixture": self.mixture.to_dict(),
                "signals": {"inputs": columns(self.mapping.inputs), "outputs": columns(self.mapping.outputs)},
                "training": training}


def save_model(path: str | Path, model: LearntModel) -> None:
    """Write a model file (JSON, no NaN/inf)."""
    text = json.dumps(model.to_dict(), indent=2, allow_nan=False)
    Path(path).write_text(text + "\n", encoding="utf-8")


def load_model(path: str | Path) -> LearntModel:
    """Read and validate a model file; malformed files raise LfdInputError naming the field."""
    path = Path(path)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise LfdInputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except UnicodeDecodeError:
        raise LfdInputError(f"{path}: not a UTF-8 text file") from None
    try:
        return model_from_dict(document)
    except LfdInputError as exc:
        raise LfdInputError(f"{path}: {exc}") from None


def model_from_dict(document) -> LearntModel:
    _require(isinstance(document, dict), "(top level)", "must be a JSON object")
    _require(document.get("format") == FORMAT, "format", f"must be {FORMAT!r}")
    version = document.get("version")
    _require(isinstance(version, int) and not isinstance(version, bool), "version", "must be an integer")
    _require(version == VERSION, "version", f"{version} is not supported (this reader knows {VERSION})")
    mixture = _section(document, "mixture")
    priors = _numbers(mixture, "priors", 1)
    means = _numbers(mixture, "means", 2)
    covariances = _numbers(mixture, "covariances", 3)
    mixture = GaussianMixture(priors, means, covariances)  # checks shapes, sums, positive definiteness
    signals = _section(document, "signals")
    roles = {role: _columns(signals, role) for role in ("inputs", "outputs")}
    mapping = SignalMapping(tuple(n for n, _ in roles["inputs"]), tuple(n for n, _ in roles["outputs"]),
                            tuple(u for n, u in roles["inputs"] + roles["outputs"]))
    training = document.get("training", {})
    _require(isinstance(training, dict), "training", "must be an object")
    return LearntModel(mixture, mapping, training)


def _require(condition: bool, field_name: str, rule: str) -> None:
    if not condition:
        raise LfdInputError(f"{field_name}: {rule}")


def _section(document: dict, name: str) -> dict:
    _require(name in document, name, "is missing")
    _require(isinstance(document[name], dict), name, "must be an object")
    return document[name]


def _numbers(section: dict, name: str, ndim: int) -> np.ndarray:
    where = f"mixture.{name}"
    _require(name in section, where, "is missing")
    try:
        array = np.array(section[name], dtype=np.float64)
    except (TypeError, ValueError):
        raise LfdInputError(f"{where}: must be a regular {ndim}-D array of numbers") from None
    _require(array.ndim == ndim, where, f"must be a {ndim}-D array of numbers, got {array.ndim}-D")
    _require(bool(np.all(np.isfinite(array))), where, "must be finite numbers")
    return array


def _columns(signals: dict, role: str) -> list[tuple[str, str]]:
    where = f"signals.{role}"
    _require(isinstance(signals.get(role), list) and len(signals[role]) > 0, where, "must be a non-empty list")
    out = []
    for i, column in enumerate(signals[role]):
        _require(isinstance(column, dict), f"{where}[{i}]", "must be an object with name and unit")
        name, unit = column.get("name"), column.get("unit", "")
        _require(isinstance(name, str) and name.strip() != "", f"{where}[{i}].name", "must be a non-empty string")
        _require(isinstance(unit, str), f"{where}[{i}].unit", "must be a string")
        out.append((name, unit))
    return out

