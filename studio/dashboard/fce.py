"""Functional Capacity Evaluation (FCE) scoring for the lifting templates.

- `pile_progression`: a PILE-style progressive isoinertial lift (Mayer et al. 1988, Spine 13:993):
  a crate lifted from the floor to 0.75 m (the lumbar lift; the original is floor to 30 in), in stages
  of 4 lifts in 20 s with the load raised each stage (10 lb = 4.54 kg for men, 5 lb = 2.27 kg for
  women). The test ends at the first endpoint: psychophysical (the patient stops or fails a lift),
  aerobic (heart rate reaches 85 % of the age-predicted maximum, 220 - age), or safety (the load
  reaches 55 % of body mass). The heaviest safe lift is the last stage completed before it.
- `effort_consistency`: coefficient of variation of repeated trials (sample standard deviation over
  the mean), flagged above 15 %, the common FCE sincerity-of-effort rule.
- `physical_demand_level`: the Dictionary of Occupational Titles strength level for the heaviest safe
  occasional lift (sedentary <= 10 lb, light <= 20 lb, medium <= 50 lb, heavy <= 100 lb, very heavy
  above). The DOT states pounds; they are converted to kg here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LB_KG = 0.45359237
PILE_LIFT_RANGE_M = (0.0, 0.75)
PILE_LIFTS_PER_STAGE = 4
PILE_STAGE_S = 20.0
PILE_INCREMENT_KG = {"male": 10 * LB_KG, "female": 5 * LB_KG}
AEROBIC_FRACTION = 0.85
SAFETY_FRACTION_OF_BODY_MASS = 0.55
CONSISTENCY_LIMIT_PERCENT = 15.0
# DOT strength levels: (name, heaviest occasional lift of the level in kg)
DEMAND_LEVELS = (("sedentary", 10 * LB_KG), ("light", 20 * LB_KG), ("medium", 50 * LB_KG),
                 ("heavy", 100 * LB_KG), ("very heavy", float("inf")))


@dataclass(frozen=True)
class LiftStage:
    """One PILE stage as it was performed: the crate's load, how many of its lifts reached the top
    shelf, the peak heart rate during it (None if not measured) and whether the patient chose to stop."""

    load_kg: float
    lifts_completed: int
    peak_heart_rate_bpm: float | None = None
    stopped_by_patient: bool = False


@dataclass(frozen=True)
class PileResult:
    heaviest_safe_lift_kg: float  # 0 when not even the first stage was completed
    endpoint: str | None  # "psychophysical", "aerobic", "safety", or None if the protocol ran out
    endpoint_stage: int | None  # index of the stage that ended the test
    completed_stages: int
    demand_level: str

    def to_json(self) -> dict:
        return {"heaviest_safe_lift_kg": self.heaviest_safe_lift_kg, "endpoint": self.endpoint,
                "endpoint_stage": self.endpoint_stage, "completed_stages": self.completed_stages,
                "demand_level": self.demand_level, "lift_range_m": list(PILE_LIFT_RANGE_M)}


def pile_loads(sex: str, stages: int, start_kg: float | None = None) -> list[float]:
    """The protocol's load per stage (kg): start at one increment (or `start_kg`), one increment a stage."""
    if sex not in PILE_INCREMENT_KG:
        raise ValueError(f"sex: must be one of {sorted(PILE_INCREMENT_KG)}, got {sex!r}")
    step = PILE_INCREMENT_KG[sex]
    first = step if start_kg is None else float(start_kg)
    return [first + i * step for i in range(stages)]


def pile_progression(stages: list[LiftStage], body_mass_kg: float, age_years: float,
                     lifts_per_stage: int = PILE_LIFTS_PER_STAGE) -> PileResult:
    """Score a PILE-style progression: the first endpoint reached, and the heaviest safe lift.
    `lifts_per_stage`: the lifts a stage asks for (PILE's 4, or what the task prescribes)."""
    if not (isinstance(lifts_per_stage, int) and lifts_per_stage >= 1):
        raise ValueError(f"lifts_per_stage: must be an integer >= 1, got {lifts_per_stage!r}")
    if not (np.isfinite(body_mass_kg) and body_mass_kg > 0):
        raise ValueError(f"body_mass_kg: must be > 0, got {body_mass_kg}")
    if not (np.isfinite(age_years) and 0 < age_years < 120):
        raise ValueError(f"age_years: must be between 0 and 120, got {age_years}")
    heart_rate_limit = AEROBIC_FRACTION * (220.0 - age_years)
    safety_limit_kg = SAFETY_FRACTION_OF_BODY_MASS * body_mass_kg
    heaviest = 0.0
    for i, stage in enumerate(stages):
        endpoint = _endpoint(stage, heart_rate_limit, safety_limit_kg, lifts_per_stage)
        if endpoint is not None:
            return PileResult(heaviest, endpoint, i, i, physical_demand_level(heaviest))
        heaviest = max(heaviest, stage.load_kg)
    return PileResult(heaviest, None, None, len(stages), physical_demand_level(heaviest))


def _endpoint(stage: LiftStage, heart_rate_limit: float, safety_limit_kg: float, lifts_per_stage: int) -> str | None:
    # The safety endpoint is checked first: a load past it is never offered, whatever was lifted.
    if stage.load_kg >= safety_limit_kg:
        return "safety"
    if stage.stopped_by_patient or stage.lifts_completed < lifts_per_stage:
        return "psychophysical"
    if stage.peak_heart_rate_bpm is not None and stage.peak_heart_rate_bpm >= heart_rate_limit:
        return "aerobic"
    return None


@dataclass(frozen=True)
class Consistency:
    cv_percent: float
    flagged: bool  # above CONSISTENCY_LIMIT_PERCENT: inconsistent effort


def effort_consistency(trials) -> Consistency:
    """Coefficient of variation (%) of repeated trials (e.g. peak forces in N), flagged above 15 %."""
    x = np.asarray(trials, dtype=float).ravel()
    if len(x) < 2 or not np.all(np.isfinite(x)):
        raise ValueError("trials: need at least 2 finite repeated measurements")
    if x.mean() <= 0:
        raise ValueError("trials: the mean must be > 0 for a coefficient of variation")
    cv = 100.0 * x.std(ddof=1) / x.mean()
    return Consistency(float(cv), bool(cv > CONSISTENCY_LIMIT_PERCENT))


def physical_demand_level(heaviest_occasional_lift_kg: float) -> str:
    """DOT strength level for the heaviest safe occasional lift (kg)."""
    if not (np.isfinite(heaviest_occasional_lift_kg) and heaviest_occasional_lift_kg >= 0):
        raise ValueError(f"heaviest lift: must be a finite mass >= 0 kg, got {heaviest_occasional_lift_kg}")
    for name, limit_kg in DEMAND_LEVELS:
        if heaviest_occasional_lift_kg <= limit_kg + 1e-9:
            return name
    raise AssertionError("unreachable: the last level has no upper limit")
