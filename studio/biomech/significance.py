"""The thesis's significance look-up for the 3-D Fasano-Franceschini test (kstest3dSL).

Appendix E transcribes Fasano and Franceschini's Monte Carlo tables: the critical Zn at
significance levels 30..99 % for effective sample sizes n = 10..500 and correlations
cc = 0..0.9. kstest3dSL interpolates the table at (n, cc) with a tensor-product cubic spline
(MATLAB/Octave ``interp3(..., 'spline')``: not-a-knot, extrapolating) and then inverts
Zn -> level with ``interp1(Znq, SL, Zn, 'spline', 'extrap')`` (x sorted first when it is not
monotonic, as interp1 does). The tables are reproduced as printed, including the thesis's
odd entries (0.642 at n = 10, 40 %, cc = 0.8; the repeated 1.32 at n = 200, cc = 0.8).

The result is a significance level in percent as the thesis uses it (the thesis calls a
cluster similar when it is below 95 %, i.e. p > 0.05). It is flagged when n lies outside the
tables' 10..500 or the level falls outside 0..100 %: extrapolated values are not trustworthy;
use a permutation p-value instead.

`table_verdict` is what people read: inside the tables the interpolated level and the thesis's
rule (similar below 95 %); outside them (Zn below the 30 % or above the 99 % critical value, n
outside 10..500, cc outside 0..0.9, no inverse) it says so in words and decides by comparing Zn
with the tabulated critical value, never by the sign of an extrapolated spline (which can read
-1.6e6 % for a clear difference).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

SIGNIFICANCE_LEVELS = np.array([30, 40, 50, 60, 70, 80, 90, 95, 99], dtype=float)
N_VALUES = np.array([10, 20, 50, 100, 200, 500], dtype=float)
CORRELATIONS = np.array([0, 0.5, 0.6, 0.7, 0.8, 0.9])

# ZN_TABLE[n index, level index, correlation index], as printed in Appendix E.
ZN_TABLE = np.stack([
    np.array([[0.992, 1.05, 1.10, 1.16, 1.22, 1.3, 1.42, 1.53, 1.75],
              [1.02, 1.07, 1.13, 1.19, 1.26, 1.34, 1.47, 1.57, 1.8],
              [1.06, 1.12, 1.18, 1.24, 1.31, 1.39, 1.52, 1.63, 1.84],
              [1.12, 1.17, 1.23, 1.29, 1.36, 1.44, 1.56, 1.68, 1.88],
              [1.15, 1.21, 1.27, 1.33, 1.41, 1.48, 1.6, 1.71, 1.88],
              [1.22, 1.28, 1.33, 1.39, 1.46, 1.54, 1.66, 1.76, 1.95]]),
    np.array([[0.96, 1.01, 1.07, 1.12, 1.19, 1.27, 1.39, 1.51, 1.74],
              [0.98, 1.03, 1.09, 1.15, 1.22, 1.30, 1.43, 1.55, 1.78],
              [1.02, 1.08, 1.14, 1.2, 1.27, 1.37, 1.5, 1.61, 1.86],
              [1.07, 1.12, 1.18, 1.24, 1.32, 1.41, 1.54, 1.67, 1.9],
              [1.11, 1.17, 1.22, 1.29, 1.36, 1.45, 1.58, 1.7, 1.93],
              [1.17, 1.24, 1.29, 1.36, 1.42, 1.5, 1.62, 1.72, 1.94]]),
    np.array([[0.94, 0.99, 1.05, 1.11, 1.17, 1.26, 1.38, 1.49, 1.72],
              [0.96, 1.01, 1.07, 1.13, 1.2, 1.29, 1.42, 1.53, 1.78],
              [1, 1.06, 1.12, 1.18, 1.25, 1.34, 1.47, 1.58, 1.83],
              [1.04, 1.1, 1.16, 1.22, 1.3, 1.38, 1.52, 1.63, 1.86],
              [1.09, 1.15, 1.2, 1.26, 1.33, 1.42, 1.56, 1.66, 1.91],
              [1.15, 1.20, 1.26, 1.32, 1.39, 1.47, 1.61, 1.72, 1.91]]),
    np.array([[0.914, 0.97, 1.02, 1.09, 1.15, 1.24, 1.36, 1.48, 1.72],
              [0.927, 0.985, 1.04, 1.1, 1.17, 1.26, 1.39, 1.51, 1.76],
              [0.97, 1.02, 1.08, 1.14, 1.22, 1.31, 1.44, 1.55, 1.8],
              [1.01, 1.06, 1.12, 1.19, 1.25, 1.34, 1.48, 1.59, 1.83],
              [1.05, 1.1, 1.16, 1.22, 1.29, 1.37, 1.52, 1.62, 1.86],
              [1.11, 1.16, 1.21, 1.27, 1.33, 1.42, 1.54, 1.64, 1.9]]),
    np.array([[0.89, 0.642, 1, 1.06, 1.12, 1.21, 1.33, 1.45, 1.66],
              [0.893, 0.946, 1, 1.06, 1.13, 1.22, 1.36, 1.48, 1.74],
              [0.929, 0.982, 1.04, 1.1, 1.17, 1.26, 1.4, 1.52, 1.79],
              [0.96, 1.01, 1.07, 1.13, 1.2, 1.29, 1.43, 1.56, 1.83],
              [0.99, 1.05, 1.16, 1.23, 1.32, 1.32, 1.46, 1.59, 1.83],
              [1.06, 1.11, 1.16, 1.22, 1.29, 1.37, 1.48, 1.6, 1.85]]),
    np.array([[0.846, 0.895, 0.953, 1.01, 1.08, 1.16, 1.3, 1.41, 1.63],
              [0.844, 0.896, 0.947, 1.01, 1.08, 1.17, 1.31, 1.44, 1.7],
              [0.867, 0.917, 0.968, 1.03, 1.1, 1.19, 1.33, 1.47, 1.75],
              [0.89, 0.943, 0.997, 1.06, 1.13, 1.22, 1.37, 1.51, 1.77],
              [0.926, 0.974, 1.03, 1.09, 1.15, 1.24, 1.4, 1.52, 1.83],
              [0.958, 1.01, 1.07, 1.13, 1.19, 1.28, 1.41, 1.53, 1.84]]),
], axis=2)


class ThesisTableWarning(UserWarning):
    """The table look-up extrapolated: n outside 10..500 or a level outside 0..100 %."""


@dataclass(frozen=True)
class TableSignificance:
    percent: float
    flagged: bool
    reasons: tuple[str, ...]


def critical_zn(n: float, cc: float) -> np.ndarray:
    """Critical Zn at each of SIGNIFICANCE_LEVELS for effective size n and correlation cc."""
    # Octave's __splinen__ order: the correlation axis first, then n.
    along_cc = CubicSpline(CORRELATIONS, ZN_TABLE, axis=2, bc_type="not-a-knot")(cc)  # (n, levels)
    return CubicSpline(N_VALUES, along_cc, axis=0, bc_type="not-a-knot")(n)


def table_critical_zn(n: float, cc: float, level_percent: float = 95.0) -> float:
    """Critical Zn at `level_percent` (30..99) interpolated along the levels by spline."""
    if not SIGNIFICANCE_LEVELS[0] <= level_percent <= SIGNIFICANCE_LEVELS[-1]:
        raise ValueError(f"level_percent: must be within 30..99, got {level_percent}")
    znq = critical_zn(float(n), float(cc))
    return float(CubicSpline(SIGNIFICANCE_LEVELS, znq, bc_type="not-a-knot")(level_percent))


@dataclass(frozen=True)
class TableVerdict:
    """The thesis table's answer for people: `level` in words, `similar` by the thesis's rule.

    percent: the interpolated level, only when the look-up stays inside the tables (else None).
    critical_zn: the tabulated critical Zn at 100 (1 - alpha) % for this n and cc.
    notes: why the look-up left the tables (empty inside them).
    """

    similar: bool
    level: str
    percent: float | None
    critical_zn: float | None
    alpha: float
    notes: tuple[str, ...]

    @property
    def extrapolated(self) -> bool:
        return bool(self.notes)

    def reason(self) -> str:
        """e.g. "significance 62.3 % is below 95 %" (thesis Appendix E rule)."""
        limit = f"{100 * (1 - self.alpha):g} %"
        side = "below" if self.similar else "at or above"
        if self.critical_zn is None:
            return self.level
        if self.percent is not None:
            return f"significance {self.level} is {side} {limit}"
        return f"significance {self.level}; Zn is {side} the {limit} critical value {self.critical_zn:.3g}"

    def sentence(self) -> str:
        return f"{'similar' if self.similar else 'different'}: {self.reason()}"

    def to_dict(self, prefix: str = "table_") -> dict:
        return {f"{prefix}significance_percent": self.percent, f"{prefix}level": self.level,
                f"{prefix}similar": self.similar, f"{prefix}critical_zn": self.critical_zn,
                f"{prefix}flagged": self.extrapolated, f"{prefix}notes": list(self.notes),
                f"{prefix}verdict": self.sentence()}


def table_verdict(n: float, zn: float, cc: float, alpha: float = 0.05) -> TableVerdict:
    """The thesis's verdict on (n, Zn, cc), with the level in words and extrapolation spelled out.

    Outside the tables' n (10..500) or cc (0..0.9) the critical values are read at the nearest
    tabulated n and cc (the critical values level off with n; a cubic extrapolation in n does not)."""
    if not 0 < alpha < 1:
        raise ValueError(f"alpha: must be between 0 and 1, got {alpha}")
    look = thesis_table_lookup(n, zn, cc)
    if not (math.isfinite(cc) and math.isfinite(zn) and math.isfinite(n)):
        return TableVerdict(False, "n/a (the correlation or Zn is undefined)", None, None, alpha,
                            look.reasons)
    limit = 100 * (1 - alpha)
    n_at = float(np.clip(n, N_VALUES[0], N_VALUES[-1]))
    cc_at = float(np.clip(cc, CORRELATIONS[0], CORRELATIONS[-1]))
    notes = []
    if n_at != n:
        notes.append(f"n = {n:.4g} outside the tables' 10..500: critical values read at n = {n_at:g}")
    if cc_at != cc:
        notes.append(f"cc = {cc:.3g} outside the tables' 0..0.9: critical values read at cc = {cc_at:g}")
    critical = table_critical_zn(n_at, cc_at, min(max(limit, 30.0), 99.0))
    znq = critical_zn(n_at, cc_at)
    inverse = look if not notes else thesis_table_lookup(n_at, zn, cc_at)
    if zn < znq.min():
        notes.append(f"Zn {zn:.3g} is below the tables' 30 % critical value {znq.min():.3g}")
        level = "below 30 % (beyond the tables)"
    elif zn > znq.max():
        notes.append(f"Zn {zn:.3g} is above the tables' 99 % critical value {znq.max():.3g}")
        level = "above 99 % (beyond the tables)"
    elif math.isnan(inverse.percent):
        notes.append("repeated critical values at this n and cc: the level has no inverse")
        level = "not tabulated (repeated critical values)"
    elif not SIGNIFICANCE_LEVELS[0] <= inverse.percent <= SIGNIFICANCE_LEVELS[-1]:
        # the spline overshoots between two critical values: say which ones Zn passed
        passed = SIGNIFICANCE_LEVELS[znq <= zn].max()
        notes.append(f"the interpolated level {inverse.percent:.1f} % overshoots the tabulated 30..99 %")
        level = f"at least {passed:g} % (Zn {zn:.3g} is above that level's critical value)"
    elif notes:
        level = f"about {inverse.percent:.1f} % (read at the nearest tabulated n and cc)"
    else:
        return TableVerdict(look.percent < limit, f"{look.percent:.1f} %", float(look.percent),
                            critical, alpha, ())
    return TableVerdict(bool(zn < critical), level, None, critical, alpha, tuple(notes))


def table_says_similar(n: float, zn: float, cc: float, alpha: float = 0.05) -> bool:
    """The thesis's verdict (level below 100 (1 - alpha) %), robust to extrapolation.

    Within the tables this is kstest3dSL(n, zn, cc) < 95 (for alpha = 0.05). When the look-up
    leaves the tables (the spline inverse extrapolates, and for large Zn can even turn negative)
    the verdict compares zn with the tabulated critical value instead (`table_verdict`).
    """
    return table_verdict(n, zn, cc, alpha).similar


def _interp1_spline(x: np.ndarray, y: np.ndarray, xi: float) -> float:
    """interp1(x, y, xi, 'spline', 'extrap'): sort x unless monotonic, not-a-knot spline."""
    diffs = np.diff(x)
    if np.all(diffs < 0):
        x, y = x[::-1], y[::-1]
    elif not np.all(diffs > 0):
        order = np.argsort(x, kind="stable")
        x, y = x[order], y[order]
    if np.any(np.diff(x) == 0):
        return math.nan  # repeated critical values: the inverse is undefined
    return float(CubicSpline(x, y, bc_type="not-a-knot", extrapolate=True)(xi))


def thesis_table_lookup(n: float, zn: float, cc: float) -> TableSignificance:
    """kstest3dSL(n, zn, cc) with the reasons it should not be trusted, if any."""
    for name, value in (("n", n), ("zn", zn), ("cc", cc)):
        if not isinstance(value, (int, float, np.floating, np.integer)):
            raise ValueError(f"{name}: must be a number, got {type(value).__name__}")
    reasons = []
    if not math.isfinite(cc) or not math.isfinite(zn) or not math.isfinite(n):
        return TableSignificance(math.nan, True, ("non-finite input",))
    if not 10 <= n <= 500:
        reasons.append(f"n = {n:g} outside the tables' 10..500")
    percent = _interp1_spline(critical_zn(float(n), float(cc)), SIGNIFICANCE_LEVELS, float(zn))
    if math.isnan(percent):
        reasons.append("repeated critical values at this (n, cc): no inverse (Octave errors)")
    elif not 0 <= percent <= 100:
        reasons.append(f"level {percent:g} % outside 0..100 %")
    return TableSignificance(percent, bool(reasons), tuple(reasons))


def thesis_table_significance(n: float, zn: float, cc: float) -> float:
    """Significance level in percent from the thesis's tables (kstest3dSL).

    Warns with `ThesisTableWarning` when the value is extrapolated (see the module notes).
    """
    result = thesis_table_lookup(n, zn, cc)
    if result.flagged:
        warnings.warn("thesis_table_significance: " + "; ".join(result.reasons),
                      ThesisTableWarning, stacklevel=2)
    return result.percent
