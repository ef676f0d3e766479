"""Gaussian mixture models: the immutable mixture, EM fitting (thesis ch. 3-5, eq. 3.1-3.3) and
choosing K by BIC/AIC.

EM follows the thesis's toolbox (appendix D.1): k-means initialisation, a regularisation term added
to every covariance's diagonal (default 1e-4, in the squared units of the data: the thesis's mm^2,
but m^2 here, i.e. a 1 cm floor on position SDs; see `fit_gmm`), and stopping when
the average log-likelihood gains less than `tol` (default 1e-4) after at least `min_iter` (5) and
at most `max_iter` (100) iterations. The E-step works in the log domain.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from lfd import _kernels
from lfd.errors import ConvergenceWarning, LfdInputError


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=np.float64, copy=True)
    array.flags.writeable = False
    return array


def as_data_matrix(X, field_name: str = "X", n_features: int | None = None) -> np.ndarray:
    """Validate a (N, D) finite float matrix, samples as rows."""
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise LfdInputError(f"{field_name}: must be a 2-D array (samples, features), got shape {X.shape}")
    if n_features is not None and X.shape[1] != n_features:
        raise LfdInputError(f"{field_name}: must have {n_features} columns, got {X.shape[1]}")
    if not np.all(np.isfinite(X)):
        raise LfdInputError(f"{field_name}: must be finite (found NaN or inf)")
    return np.ascontiguousarray(X)


def inverse_cholesky(covariances: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For (K, D, D) SPD matrices: L^-1 (lower triangular, Sigma^-1 = L^-T L^-1) and log det Sigma."""
    chol = np.linalg.cholesky(covariances)
    eye = np.broadcast_to(np.eye(covariances.shape[-1]), covariances.shape)
    chol_inv = np.linalg.solve(chol, eye)
    chol_inv = np.tril(chol_inv)  # exact zeros above the diagonal, which the kernels skip
    logdet = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)
    return np.ascontiguousarray(chol_inv), logdet


@dataclass(frozen=True, eq=False)
class GaussianMixture:
    """An immutable Gaussian mixture: priors (K,), means (K, D), covariances (K, D, D).

    Priors must be positive and sum to 1 and every covariance must be symmetric positive definite.
    """

    priors: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    _chol_inv: np.ndarray = field(init=False, repr=False)
    _log_norm: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        priors = np.asarray(self.priors, dtype=np.float64)
        means = np.asarray(self.means, dtype=np.float64)
        covariances = np.asarray(self.covariances, dtype=np.float64)
        _check_mixture(priors, means, covariances, "mixture")
        chol_inv, logdet = inverse_cholesky(covariances)
        d = means.shape[1]
        object.__setattr__(self, "priors", _read_only(priors))
        object.__setattr__(self, "means", _read_only(means))
        object.__setattr__(self, "covariances", _read_only(covariances))
        object.__setattr__(self, "_chol_inv", chol_inv)
        object.__setattr__(self, "_log_norm", np.log(priors) - 0.5 * (d * math.log(2 * math.pi) + logdet))

    @property
    def n_components(self) -> int:
        return self.priors.shape[0]

    @property
    def n_features(self) -> int:
        return self.means.shape[1]

    @property
    def n_parameters(self) -> int:
        """Free parameters: K-1 priors, K*D means, K*D(D+1)/2 covariance entries."""
        k, d = self.n_components, self.n_features
        return (k - 1) + k * d + k * d * (d + 1) // 2

    def _posterior(self, X) -> tuple[np.ndarray, np.ndarray]:
        X = as_data_matrix(X, n_features=self.n_features)
        resp = np.empty((X.shape[0], self.n_components))
        log_density = _kernels.responsibilities_batch(X, self.means, self._chol_inv, self._log_norm, resp)
        return resp, log_density

    def score_samples(self, X) -> np.ndarray:
        """Log density log p(x) of each row of X (N, D) -> (N,)."""
        return self._posterior(X)[1]

    def log_likelihood(self, X) -> float:
        """Average log-likelihood per sample of X (N, D)."""
        return float(np.mean(self.score_samples(X)))

    def responsibilities(self, X) -> np.ndarray:
        """Activation weights w_i(x) of every component for each row (thesis eq. 5.3) -> (N, K)."""
        return self._posterior(X)[0]

    def bic(self, X) -> float:
        X = as_data_matrix(X, n_features=self.n_features)
        return -2.0 * self.log_likelihood(X) * X.shape[0] + self.n_parameters * math.log(X.shape[0])

    def aic(self, X) -> float:
        X = as_data_matrix(X, n_features=self.n_features)
        return -2.0 * self.log_likelihood(X) * X.shape[0] + 2.0 * self.n_parameters

    def marginal(self, indices: Sequence[int]) -> "GaussianMixture":
        """The mixture over a subset of the features."""
        idx = np.asarray(indices, dtype=np.int64)
        return GaussianMixture(self.priors, self.means[:, idx], self.covariances[:, idx][:, :, idx])

    def to_dict(self) -> dict:
        return {"priors": self.priors.tolist(), "means": self.means.tolist(),
                "covariances": self.covariances.tolist()}


def _check_mixture(priors, means, covariances, where: str) -> None:
    if priors.ndim != 1 or priors.shape[0] < 1:
        raise LfdInputError(f"{where}.priors: must be a non-empty 1-D array, got shape {priors.shape}")
    k = priors.shape[0]
    if means.ndim != 2 or means.shape[0] != k or means.shape[1] < 1:
        raise LfdInputError(f"{where}.means: must have shape ({k}, D), got {means.shape}")
    d = means.shape[1]
    if covariances.shape != (k, d, d):
        raise LfdInputError(f"{where}.covariances: must have shape ({k}, {d}, {d}), got {covariances.shape}")
    for name, array in (("priors", priors), ("means", means), ("covariances", covariances)):
        if not np.all(np.isfinite(array)):
            raise LfdInputError(f"{where}.{name}: must be finite")
    if np.any(priors <= 0) or abs(priors.sum() - 1.0) > 1e-6:
        raise LfdInputError(f"{where}.priors: must be positive and sum to 1 (sum is {priors.sum():.6g})")
    for i, cov in enumerate(covariances):
        if not np.allclose(cov, cov.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(cov).max())):
            raise LfdInputError(f"{where}.covariances[{i}]: must be symmetric")
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError:
            raise LfdInputError(f"{where}.covariances[{i}]: must be positive definite") from None


def _kmeans_plus_plus(X: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: each new center drawn with probability proportional to squared distance."""
    centers = np.empty((k, X.shape[1]))
    centers[0] = X[rng.integers(X.shape[0])]
    closest = np.sum((X - centers[0]) ** 2, axis=1)
    for c in range(1, k):
        total = closest.sum()
        if total <= 0:  # fewer distinct points than components
            centers[c] = X[rng.integers(X.shape[0])]
            continue
        pick = np.searchsorted(np.cumsum(closest), rng.random() * total)
        centers[c] = X[min(pick, X.shape[0] - 1)]
        closest = np.minimum(closest, np.sum((X - centers[c]) ** 2, axis=1))
    return centers


def kmeans_init(X: np.ndarray, k: int, reg: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Priors, means and covariances of a k-means partition (the thesis's init_GMM_kmeans)."""
    rng = np.random.default_rng(seed)
    centers = _kmeans_plus_plus(X, k, rng)
    # EM refines the partition, so k-means stops once fewer than 0.1 % of labels move.
    labels = _kernels.lloyd(X, centers, 100, X.shape[0] // 1000)
    d = X.shape[1]
    fallback = np.atleast_2d(np.cov(X, rowvar=False)) + reg * np.eye(d)
    priors = np.empty(k)
    covariances = np.empty((k, d, d))
    for c in range(k):
        members = X[labels == c]
        priors[c] = max(len(members), 1)
        covariances[c] = (np.atleast_2d(np.cov(members, rowvar=False)) + reg * np.eye(d)
                          if len(members) > d else fallback)
    return priors / priors.sum(), centers, covariances


def _check_fit_arguments(X, n_components, reg, tol, min_iter, max_iter, seed) -> np.ndarray:
    X = as_data_matrix(X)
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)) or n_components < 1:
        raise LfdInputError(f"n_components: must be an integer >= 1, got {n_components!r}")
    if X.shape[0] < n_components:
        raise LfdInputError(f"X: needs at least n_components={n_components} samples, got {X.shape[0]}")
    if not (reg > 0 and math.isfinite(reg)):
        raise LfdInputError(f"reg: must be a positive finite number, got {reg!r}")
    if not (tol >= 0):
        raise LfdInputError(f"tol: must be >= 0, got {tol!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise LfdInputError(f"seed: must be an integer >= 0, got {seed!r}")
    if not (1 <= min_iter <= max_iter):
        raise LfdInputError(f"min_iter, max_iter: need 1 <= min_iter <= max_iter, got {min_iter}, {max_iter}")
    return X


@dataclass(frozen=True)
class FitReport:
    """How a fit went: iterations used, the final average log-likelihood (EM) or loss (SEDS; None
    where it does not apply), and whether it met its tolerance before its iteration limit."""

    n_iter: int
    log_likelihood: float | None
    converged: bool
    loss: float | None = None


def fit_gmm(X, n_components: int, *, reg: float = 1e-4, tol: float = 1e-4, min_iter: int = 5,
            max_iter: int = 100, seed: int = 0) -> GaussianMixture:
    """Fit a K-component Gaussian mixture to X (N, D) by EM; always returns a `GaussianMixture`
    (`GMMEstimator` gives the same fit with its report).

    reg is added to every covariance's diagonal, in the data's units squared, so every Gaussian's
    standard deviation along each feature is at least sqrt(reg). The default 1e-4 is the thesis's,
    but the thesis's data were in mm (a floor of 0.01 mm); on SI data in metres the same 1e-4 m^2
    floors position SDs at 1 cm, which blurs movements of a few cm: pass reg=1e-10 for the thesis's
    floor in metres, or scale reg to the smallest spread that matters in each feature's units.
    EM stops when the average log-likelihood per sample gains less than tol, after
    min_iter..max_iter iterations; stopping at max_iter first warns `ConvergenceWarning`.
    Deterministic for a given seed.
    """
    return GMMEstimator(n_components, reg=reg, tol=tol, min_iter=min_iter, max_iter=max_iter, seed=seed).fit(X).model_


class GMMEstimator:
    """EM fitting, scikit-learn style: `fit(X)` returns self and sets `model_` (the
    `GaussianMixture`) and `report_` (a `FitReport`: iterations, final average log-likelihood,
    converged). Parameters as for `fit_gmm`; they are checked when `fit` is called."""

    def __init__(self, n_components: int, *, reg: float = 1e-4, tol: float = 1e-4, min_iter: int = 5,
                 max_iter: int = 100, seed: int = 0):
        self.n_components, self.reg, self.tol = n_components, reg, tol
        self.min_iter, self.max_iter, self.seed = min_iter, max_iter, seed

    def fit(self, X) -> "GMMEstimator":
        X = _check_fit_arguments(X, self.n_components, self.reg, self.tol, self.min_iter, self.max_iter, self.seed)
        offset = X.mean(axis=0)
        centred = np.ascontiguousarray(X - offset)  # shift-invariant EM, less round-off far from 0
        priors, means, covariances = kmeans_init(centred, int(self.n_components), self.reg, self.seed)
        previous, converged, it = -np.inf, False, 0
        em_step = _kernels.em_step_for(X.shape[1])
        for it in range(1, self.max_iter + 1):
            total = em_step(centred, priors, means, covariances, self.reg)
            if not math.isfinite(total):
                raise LfdInputError("X: EM lost positive-definite covariances; increase reg or lower n_components")
            average = total / X.shape[0]
            if it >= self.min_iter and average - previous < self.tol:
                converged = True
                break
            previous = average
        self.model_ = GaussianMixture(priors, means + offset, covariances)
        self.report_ = FitReport(it, self.model_.log_likelihood(X), converged)
        if not converged:
            warnings.warn(f"EM: stopped at max_iter={self.max_iter} with the log-likelihood still rising by "
                          f"{average - previous:.3g} per sample per iteration (tol {self.tol:g}); raise max_iter, "
                          f"or accept a fit short of convergence", ConvergenceWarning, stacklevel=2)
        return self


@dataclass(frozen=True)
class SelectionRow:
    n_components: int
    log_likelihood: float
    bic: float
    aic: float


def select_n_components(X, candidates: Iterable[int] = range(1, 16), *, criterion: str = "bic",
                        progress: bool = True, **fit_kwargs) -> tuple[GaussianMixture, list[SelectionRow]]:
    """Fit one mixture per candidate K and keep the one with the lowest BIC (or AIC).

    Shows a tqdm progress bar unless progress=False. Returns (best mixture, one row per K).
    """
    if criterion not in ("bic", "aic"):
        raise LfdInputError(f"criterion: must be 'bic' or 'aic', got {criterion!r}")
    X = as_data_matrix(X)
    candidates = list(candidates)
    if not candidates:
        raise LfdInputError("candidates: must list at least one number of components")
    from tqdm import tqdm

    rows, best, best_score = [], None, np.inf
    for k in tqdm(candidates, desc=f"GMM {criterion.upper()} sweep", unit="K", disable=not progress):
        mixture = fit_gmm(X, k, **fit_kwargs)
        row = SelectionRow(k, mixture.log_likelihood(X), mixture.bic(X), mixture.aic(X))
        rows.append(row)
        score = getattr(row, criterion)
        if score < best_score:
            best, best_score = mixture, score
    return best, rows
