"""Other two-sample tests researchers expect next to Fasano-Franceschini.

Thin, consistent wrappers over scipy (Kolmogorov-Smirnov, Cramer-von Mises, Student and Welch
t), a multivariate energy-distance test with a seeded permutation p-value, per-index tests on
time-normalised curves (thesis Fig. 4.5), and SPM1D two-sample t / Hotelling T^2 with
random-field-theory inference (the `spm1d` package) or max-statistic permutation inference.
spm1d's own non-parametric Hotelling T^2 fails under numpy 2 (np.percentile's removed
`interpolation` argument), so the permutation loop is ours: the statistic curves use spm1d's
formulas batched over relabellings (`two_sample_curves`; tests check them against spm1d).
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

    flat = np.all(np.concatenate([a - a.mean(axis=0), b - b.mean(axis=0)]) == 0, axis=0)
    if flat.ndim > 1:
        flat = flat.any(axis=-1)
    if flat.any():  # spm1d would list every such node in one enormous message
        raise ValueError(f"curves: zero variance at {int(flat.sum())} of {flat.size} nodes "
                         f"(first at index {int(np.argmax(flat))}); SPM needs curves that vary")
    with np.errstate(all="ignore"):
        if kind == "t":
            return np.asarray(spm1d.stats.ttest2(a, b).z, dtype=float)
        return np.asarray(spm1d.stats.hotellings2(a, b).z, dtype=float)


def two_sample_curves(pooled: np.ndarray, in_a: np.ndarray) -> np.ndarray:
    """SPM{t} (pooled (J, Q)) or SPM{T^2} (pooled (J, Q, I)) for each relabelling.

    in_a: (P, J) booleans, True where curve j belongs to sample A. Returns (P, Q). The same
    formulas as spm1d.stats.ttest2 / hotellings2 (pooled variance / covariance), batched over
    relabellings; the pooled mean is removed first so sums of squares keep their precision.
    """
    x = pooled - pooled.mean(axis=0)
    wa = in_a.astype(float)
    wb = 1.0 - wa
    na, nb = wa.sum(axis=1), wb.sum(axis=1)
    dof = na + nb - 2
    if x.ndim == 2:
        ma, mb = wa @ x / na[:, None], wb @ x / nb[:, None]
        sq = (wa + wb) @ x ** 2 - na[:, None] * ma ** 2 - nb[:, None] * mb ** 2
        with np.errstate(all="ignore"):
            return (ma - mb) / np.sqrt(sq / dof[:, None] * (1 / na + 1 / nb)[:, None])
    ma = np.einsum("pj,jqi->pqi", wa, x) / na[:, None, None]
    mb = np.einsum("pj,jqi->pqi", wb, x) / nb[:, None, None]
    scatter = np.einsum("jqi,jqk->qik", x, x)[None] \
        - na[:, None, None, None] * ma[..., :, None] * ma[..., None, :] \
        - nb[:, None, None, None] * mb[..., :, None] * mb[..., None, :]
    cov = scatter / dof[:, None, None, None]
    d = ma - mb
    with np.errstate(all="ignore"):
        solved = np.linalg.solve(cov, d[..., None])[..., 0]
    return (na * nb / (na + nb))[:, None] * np.einsum("pqi,pqi->pq", d, solved)


def permutation_maxima(a: np.ndarray, b: np.ndarray, permutations: int,
                       seed: int | None) -> np.ndarray:
    """Max over the curve of |t| (or T^2) for `permutations` seeded relabellings of a and b:
    relabelling k puts rng.permutation(J)[:len(a)] in sample A."""
    pooled = np.concatenate([a, b])
    rng = np.random.default_rng(seed)
    in_a = np.zeros((permutations, len(pooled)), dtype=bool)
    for k in range(permutations):
        in_a[k, rng.permutation(len(pooled))[: len(a)]] = True
    per_relabelling = np.prod(pooled.shape[1:]) * (pooled.shape[2] if pooled.ndim == 3 else 1)
    chunk = max(1, int(2_000_000 // per_relabelling))  # bounds the (chunk, Q, I, I) scatter
    maxima = np.empty(permutations)
    for start in range(0, permutations, chunk):
        z = two_sample_curves(pooled, in_a[start:start + chunk])
        maxima[start:start + chunk] = np.nanmax(np.abs(z) if a.ndim == 2 else z, axis=1)
    return maxima


def spm_two_sample(curves_a, curves_b, *, alpha: float = 0.05, permutations: int = 0,
                   seed: int | None = None) -> SPMResult:
    """SPM1D two-sample test of curve sets: t for (J, Q) arrays, Hotelling T^2 for (J, Q, I).

    permutations = 0: spm1d's random-field-theory inference (two-tailed for t).
    permutations > 0: max-statistic permutation inference on |t| or T^2 (seeded, exact
    family-wise control over the curve).
    """
    a, b = np.asarray(curves_a, dtype=float), np.asarray(curves_b, dtype=float)
    if a.ndim not in (2, 3) or a.shape[1:] != b.shape[1:] or min(len(a), len(b)) < 2:
        raise ValueError(f"curves: need (J, Q) or (J, Q, I) arrays with equal Q (and I) and "
                         f"J >= 2, got {a.shape} and {b.shape}")
    if a.shape[1] < 2:
        raise ValueError(f"curves: need at least 2 samples per curve, got {a.shape[1]}")
    if int(permutations) != permutations or permutations < 0:
        raise ValueError(f"permutations: must be a non-negative integer, got {permutations}")
    kind = "t" if a.ndim == 2 else "T2"
    z = _spm_curve(kind, a, b)
    stat = np.abs(z) if kind == "t" else z
    name = "SPM{t}" if kind == "t" else "SPM{T2}"
    if permutations == 0:
        import spm1d

        with np.errstate(all="ignore"):
            if kind == "t":
                ti = spm1d.stats.ttest2(a, b).inference(alpha, two_tailed=True)
            else:
                ti = spm1d.stats.hotellings2(a, b).inference(alpha)
        h = (stat > ti.zstar).astype(int)
        p = min([c.P for c in ti.clusters], default=1.0)
        return SPMResult(name, z, float(ti.zstar), h, float(p), alpha, "random field theory")
    maxima = permutation_maxima(a, b, permutations, seed)
    critical = float(np.quantile(maxima, 1 - alpha))
    observed = float(np.nanmax(stat))
    p = (1 + np.sum(maxima >= observed)) / (1 + permutations)
    return SPMResult(name, z, critical, (stat > critical).astype(int), float(p), alpha,
                     f"max-statistic permutation ({permutations})")
