"""Model files: versioned JSON holding a learnt behaviour, its signal mapping and training metadata.

    {
      "format": "rehab-studio.lfd-model",
      "version": 2,
      "kind": "gmr",                      # or "impedance" or "seds"
      "mixture": {"priors": [K], "means": [K][D], "covariances": [K][D][D]},
      "signals": {"inputs":  [{"name": "patient.position", "unit": "m"}, ...],
                  "outputs": [{"name": "therapist.position", "unit": "m"}, ...]},
      "impedance": {"goal": [D], "stiffness": [K][D],            # kind "impedance" only
                    "assisted_stiffness": [K][D], "unassisted_stiffness": [K][D]},
      "seds": {"A": [K][D][D], "target": [D]},                   # kind "seds" only
      "training": {"demonstrations": ["demo1.csv", ...], "n_components": K, "reg": 1e-4,
                   "created": "2026-01-01T12:00:00+00:00", ...}
    }

- gmr: the mixture is over the inputs followed by the outputs (D = n_in + n_out); GMR of the
  outputs on the inputs reproduces the behaviour (ch. 3, 4, 6).
- impedance: the mixture is over the positions (the inputs, D = n_in); the outputs are the force
  columns (n_out = n_in); stiffness is the therapist's K_T in N/m per component and axis (ch. 5).
- seds: the mixture is over the positions (the inputs); the outputs are the velocity columns;
  every A_k + A_k^T is negative definite (thesis 8.2.4).

Version 1 files (no "kind", always GMR) are still read. Loading checks every field and raises
`LfdInputError` naming the file and the field.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Union

import numpy as np

from lfd.demonstrations import SignalMapping
from lfd.errors import LfdInputError
from lfd.gmm import GaussianMixture
from lfd.gmr import GMR
from lfd.impedance import ImpedanceModel
from lfd.seds import SEDS

FORMAT = "rehab-studio.lfd-model"
VERSION = 2
READABLE_VERSIONS = (1, 2)
KINDS = ("gmr", "impedance", "seds")
Behaviour = Union[GaussianMixture, ImpedanceModel, SEDS]


@dataclass(frozen=True, eq=False)
class LearntModel:
    """A learnt behaviour over named signal columns, plus how it was trained.

    behaviour is a `GaussianMixture` over inputs + outputs (for GMR), an `ImpedanceModel` (inputs
    are positions, outputs forces) or a `SEDS` (inputs positions, outputs velocities).
    """

    behaviour: Behaviour
    mapping: SignalMapping
    training: dict = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.behaviour, (GaussianMixture, ImpedanceModel, SEDS)):
            raise LfdInputError("behaviour: must be an lfd.GaussianMixture, ImpedanceModel or SEDS")
        if not isinstance(self.mapping, SignalMapping):
            raise LfdInputError("signals: must be an lfd.SignalMapping")
        n_in, n_out = len(self.mapping.inputs), len(self.mapping.outputs)
        if self.kind == "gmr" and n_in + n_out != self.mixture.n_features:
            raise LfdInputError(f"signals: {n_in + n_out} columns but the mixture has "
                                f"{self.mixture.n_features} features")
        if self.kind != "gmr" and not n_in == n_out == self.mixture.n_features:
            raise LfdInputError(f"signals: the {self.kind} model's mixture has {self.mixture.n_features} features, "
                                f"so it needs that many inputs and outputs, got {n_in} inputs and {n_out} outputs")

    @property
    def kind(self) -> str:
        if isinstance(self.behaviour, ImpedanceModel):
            return "impedance"
        return "seds" if isinstance(self.behaviour, SEDS) else "gmr"

    @property
    def mixture(self) -> GaussianMixture:
        """The Gaussian mixture: the GMR joint model, or the position model of impedance/SEDS."""
        return self.behaviour if self.kind == "gmr" else self.behaviour.mixture

    def gmr(self) -> GMR:
        if self.kind != "gmr":
            raise LfdInputError(f"kind: a {self.kind} model has no GMR; use its behaviour")
        return GMR(self.mixture, self.mapping.input_indices, self.mapping.output_indices)

    def to_dict(self) -> dict:
        def columns(names):
            return [{"name": n, "unit": self.mapping.unit_of(n)} for n in names]

        training = {"created": datetime.now(timezone.utc).isoformat(timespec="seconds"), **self.training}
        document = {"format": FORMAT, "version": VERSION, "kind": self.kind, "mixture": self.mixture.to_dict(),
                    "signals": {"inputs": columns(self.mapping.inputs), "outputs": columns(self.mapping.outputs)}}
        if self.kind != "gmr":
            document[self.kind] = self.behaviour.to_dict()
        document["training"] = training
        return document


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
    """Validate a parsed model document and build the model; errors name the field."""
    _require(isinstance(document, dict), "(top level)", "must be a JSON object")
    _require(document.get("format") == FORMAT, "format", f"must be {FORMAT!r}")
    version = document.get("version")
    _require(isinstance(version, int) and not isinstance(version, bool), "version", "must be an integer")
    _require(version in READABLE_VERSIONS, "version",
             f"{version} is not supported (this reader knows {', '.join(map(str, READABLE_VERSIONS))})")
    kind = document.get("kind", "gmr") if version >= 2 else "gmr"
    _require(version < 2 or "kind" in document, "kind", f"is missing (one of {', '.join(KINDS)})")
    _require(kind in KINDS, "kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    mixture = _section(document, "mixture")
    priors = _numbers(mixture, "priors", 1)
    means = _numbers(mixture, "means", 2)
    covariances = _numbers(mixture, "covariances", 3)
    mixture = GaussianMixture(priors, means, covariances)  # checks shapes, sums, positive definiteness
    for name in ("means", "covariances"):
        _check_magnitude(getattr(mixture, name), f"mixture.{name}")
    behaviour = mixture
    if kind != "gmr":
        section = _section(document, kind)
        build = ImpedanceModel.from_dict if kind == "impedance" else SEDS.from_dict
        try:
            behaviour = build(mixture, section)
        except LfdInputError as exc:
            raise LfdInputError(f"{kind}.{exc}") from None
        for name, values in behaviour.to_dict().items():
            _check_magnitude(np.asarray(values), f"{kind}.{name}")
    signals = _section(document, "signals")
    roles = {role: _columns(signals, role) for role in ("inputs", "outputs")}
    mapping = SignalMapping(tuple(n for n, _ in roles["inputs"]), tuple(n for n, _ in roles["outputs"]),
                            tuple(u for n, u in roles["inputs"] + roles["outputs"]))
    training = document.get("training", {})
    _require(isinstance(training, dict), "training", "must be an object")
    return LearntModel(behaviour, mapping, training)


# A model's numbers must stay far from float overflow so that GMR and forces stay finite.
_MAX_MAGNITUDE = 1e100


def _check_magnitude(array: np.ndarray, where: str) -> None:
    _require(bool(np.all(np.abs(array) < _MAX_MAGNITUDE)), where, f"must be below {_MAX_MAGNITUDE:g} in magnitude")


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

