"""Other two-sample tests researchers expect next to Fasano-Franceschini.

Thin, consistent wrappers over scipy (Kolmogorov-Smirnov, Cramer-von Mises, Student and Welch
t), a multivariate energy-distance test with a seeded permutation p-value, per-index tests on
time-normalised curves (thesis Fig. 4.5), and SPM1D two-sample t / Hotelling T^2 with
max-statistic permutation inference (the `spm1d` package computes the statistic curves).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.spatial.distance import cdist

from studio.biomech.ff import as_sample


@dataclass(frozen=True)
class TestResult:
    name: str
    statistic: float
    p_value: float

    def to_dict(self) -> dict:
        return {"name": self.name, "statistic": float(self.statistic), "p_value": float(self.p_value)}


def _vector(values, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float).ravel()
    if arr.size < 2 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: needs at least 2 finite values")
    return arr


def ks_2samp(a, b) -> TestResult:
    r = stats.ks_2samp(_vector(a, "a"), _vector(b, "b"))
    return TestResult("Kolmogorov-Smirnov", r.statistic, r.pvalue)


def cramer_von_mises(a, b) -> TestResult:
    r = stats.cramervonmises_2samp(_vector(a, "a"), _vector(b, "b"))
    return TestResult("Cramer-von Mises", r.statistic, r.pvalue)


def student_t(a, b) -> TestResult:
    r = stats.ttest_ind(_vector(a, "a"), _vector(b, "b"), equal_var=True)
    return TestResult("Student t", r.statistic, r.pvalue)


def welch_t(a, b) -> TestResult:
    r = stats.ttest_ind(_vector(a, "a"), _vector(b, "b"), equal_var=False)
    return TestResult("Welch t", r.statistic, r.pvalue)


def energy_statistic(distances: np.ndarray, in_a: np.ndarray) -> float:
    """E = 2 E|X-Y| - E|X-X'| - E|Y-Y'| from the pooled distance matrix (V-statistic means)."""
    da = distances[np.ix_(in_a, in_a)].mean()
    db = distances[np.ix_(~in_a, ~in_a)].mean()
    dab = distances[np.ix_(in_a, ~in_a)].mean()
    return float(2 * dab - da - db)


def energy_test(a, b, *, permutations: int = 999, seed: int | None = None) -> TestResult:
    """Energy-distance two-sample test (Szekely-Rizzo) for (n, d) samples.

    The statistic is the squared energy distance; in 1-D it equals
    scipy.stats.energy_distance(a, b) ** 2. p = (1 + #{E_perm >= E}) / (1 + B).
    """
    a, b = as_sample(a, "a"), as_sample(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError("b: must have as many columns as a")
    pooled = np.vstack([a, b])
    distances = cdist(pooled, pooled)
    in_a = np.zeros(len(pooled), dtype=bool)
    in_a[: len(a)] = True
    observed = energy_statistic(distances, in_a)
    rng = np.random.default_rng(seed)
    hits = 0
    for _ in range(permutations):
        perm = rng.permutation(in_a)
        hits += energy_statistic(distances, perm) >= observed - 1e-12 * abs(observed)
    return TestResult("energy distance", observed, (1 + hits) / (1 + permutations))


# ---------------------------------------------------------------- curves

@dataclass(frozen=True)
class PerIndexTest:
    """Per-index two-sample test over curves (n_curves, n_samples): h = 1 where p < alpha."""

    statistic: np.ndarray
    p_value: np.ndarray
    h: np.ndarray
    alpha: float

    def similar_fraction(self) -> float:
        return float(np.mean(self.h == 0))


def _curves(values, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < 2:
        raise ValueError(f"{name}: needs an (n_curves >= 2, n_samples) array, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: curves must be finite")
    return arr


def per_index_ks(curves_a, curves_b, alpha: float = 0.05) -> PerIndexTest:
    """scipy's two-sample KS at each normalised index, as the thesis's kstest2 loop."""
    a, b = _curves(curves_a, "curves_a"), _curves(curves_b, "curves_b")
    if a.shape[1] != b.shape[1]:
        raise ValueError("curves_b: must have as many samples per curve as curves_a")
    r = stats.ks_2samp(a, b, axis=0)
    p = np.asarray(r.pvalue)
    return PerIndexTest(np.asarray(r.statistic), p, (p < alpha).astype(int), alpha)


@dataclass(frozen=True)
class SPMResult:
    """SPM{t} or SPM{T^2} curve with its critical threshold; h = 1 where it is exceeded."""

    name: str
    z: np.ndarray
    critical: float
    h: np.ndarray
    p_value: float
    alpha: float
    inference: str


def _spm_curve(kind: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    import spm1d

    with np.errstate(all="ignore"):
        if kind == "t":
            return np.asarray(spm1d.stats.ttest2(a, b).z, dtype=float)
        return np.asarray(spm1d.stats.hotellings2(a, b).z, dtype=float)


def spm_two_sample(curves_a, curves_b, *, alpha: float = 0.05, permutations: int = 0,
                   seed: int | None = None) -> SPMResult:
    """SPM1D two-sample test of curve sets: t for (J, Q) arrays, Hotelling T^2 for (J, Q, I).

    permutations = 0: spm1d's random-field-theory inference (t only, two-tailed).
    permutations > 0: max-statistic permutation inference on |t| or T^2 (seeded, exact
    family-wise control over the curve).
    """
    a, b = np.asarray(curves_a, dtype=float), np.asarray(curves_b, dtype=float)
    if a.ndim not in (2, 3) or a.shape[1:] != b.shape[1:] or min(len(a), len(b)) < 2:
        raise ValueError(f"curves: need (J, Q) or (J, Q, I) arrays with equal Q (and I) and "
                         f"J >= 2, got {a.shape} and {b.shape}")
    kind = "t" if a.ndim == 2 else "T2"
    z = _spm_curve(kind, a, b)
    stat = np.abs(z) if kind == "t" else z
    if permutations == 0:
        if kind != "t":
            raise ValueError("permutations: Hotelling T^2 needs permutation inference (> 0)")
        import spm1d

        ti = spm1d.stats.ttest2(a, b).inference(alpha, two_tailed=True)
        h = (stat > ti.zstar).astype(int)
        p = min([c.P for c in ti.clusters], default=1.0)
        return SPMResult("SPM{t}", z, float(ti.zstar), h, float(p), alpha, "random field theory")
    pooled = np.concatenate([a, b])
    rng = np.random.default_rng(seed)
    maxima = np.empty(permutations)
    for k in range(permutations):
        perm = rng.permutation(len(pooled))
        zp = _spm_curve(kind, pooled[perm[: len(a)]], pooled[perm[len(a):]])
        maxima[k] = np.nanmax(np.abs(zp) if kind == "t" else zp)
    critical = float(np.quantile(maxima, 1 - alpha))
    observed = float(np.nanmax(stat))
    p = (1 + np.sum(maxima >= observed)) / (1 + permutations)
    name = "SPM{t}" if kind == "t" else "SPM{T2}"
    return SPMResult(name, z, critical, (stat > critical).astype(int), float(p), alpha,
                     f"max-statistic permutation ({permutations})")
