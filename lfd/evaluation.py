"""Evaluating learnt behaviours as the thesis does.

- `leave_one_out`: each demonstration in turn is left out, a GMM is fit to the rest and GMR over
  the left-out inputs is compared with its recorded outputs; mean absolute error per fold and per
  behaviour label (thesis Table 3.1, there in mm of therapist position).
- `variance_statistics`: mean, max and min of the GMR output variance along a reproduction
  (Table 6.1).
- `t_test`: Student's (equal variances, as in ch. 6) or Welch's two-sample t-test, via scipy.
- `force_comparison`: MAE, maximum absolute error and Pearson correlation between reproduced and
  demonstrated forces (ch. 5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy import stats

from lfd.errors import LfdInputError
from lfd.gmm import as_data_matrix, fit_gmm
from lfd.gmr import GMR


@dataclass(frozen=True)
class Fold:
    left_out: int
    label: str
    mae: np.ndarray  # (n_out,), mean absolute error over the left-out demonstration


@dataclass(frozen=True)
class LeaveOneOut:
    folds: list[Fold]

    def by_label(self) -> dict[str, np.ndarray]:
        """Average MAE per behaviour label (the table's 'overall average' row), (n_out,) each."""
        labels = dict.fromkeys(f.label for f in self.folds)
        return {label: np.mean([f.mae for f in self.folds if f.label == label], axis=0) for label in labels}

    @property
    def mean(self) -> np.ndarray:
        return np.mean([f.mae for f in self.folds], axis=0)


def leave_one_out(datasets: Sequence[np.ndarray], inputs: Sequence[int], outputs: Sequence[int],
                  n_components: int, *, labels: Sequence[str] | None = None, **fit_kwargs) -> LeaveOneOut:
    """Leave-one-out cross-validation over demonstrations, each a (N_i, D) data matrix."""
    if len(datasets) < 2:
        raise LfdInputError("datasets: leave-one-out needs at least 2 demonstrations")
    matrices = [as_data_matrix(m, f"datasets[{i}]") for i, m in enumerate(datasets)]
    d = matrices[0].shape[1]
    for i, m in enumerate(matrices):
        if m.shape[1] != d:
            raise LfdInputError(f"datasets[{i}]: must have {d} columns like datasets[0]")
    labels = list(labels) if labels is not None else [""] * len(matrices)
    if len(labels) != len(matrices):
        raise LfdInputError(f"labels: need one per dataset ({len(matrices)}), got {len(labels)}")
    inputs, outputs = list(inputs), list(outputs)
    folds = []
    for i, held in enumerate(matrices):
        train = np.vstack([m for j, m in enumerate(matrices) if j != i])
        gmr = GMR(fit_gmm(train, n_components, **fit_kwargs), inputs, outputs)
        predicted, _ = gmr.predict(held[:, inputs])
        folds.append(Fold(i, labels[i], np.mean(np.abs(predicted - held[:, outputs]), axis=0)))
    return LeaveOneOut(folds)


@dataclass(frozen=True)
class VarianceStatistics:
    mean: np.ndarray
    max: np.ndarray
    min: np.ndarray

    def to_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "max": self.max.tolist(), "min": self.min.tolist()}


def variance_statistics(covariances) -> VarianceStatistics:
    """Mean, max and min over a reproduction of each output's GMR variance; covariances (N, n, n)."""
    covariances = np.asarray(covariances, dtype=np.float64)
    if covariances.ndim != 3 or covariances.shape[1] != covariances.shape[2] or covariances.shape[0] == 0:
        raise LfdInputError(f"covariances: must have shape (N, n_out, n_out), got {covariances.shape}")
    variances = np.diagonal(covariances, axis1=1, axis2=2)
    return VarianceStatistics(variances.mean(axis=0), variances.max(axis=0), variances.min(axis=0))


@dataclass(frozen=True)
class TTest:
    statistic: float
    p_value: float
    equal_var: bool


def t_test(a, b, *, equal_var: bool = True) -> TTest:
    """Two-sample t-test: Student's with equal_var=True (thesis ch. 6), Welch's otherwise."""
    a, b = np.asarray(a, dtype=np.float64).ravel(), np.asarray(b, dtype=np.float64).ravel()
    if a.size < 2 or b.size < 2:
        raise LfdInputError("a, b: each sample needs at least 2 values")
    result = stats.ttest_ind(a, b, equal_var=equal_var)
    return TTest(float(result.statistic), float(result.pvalue), equal_var)


@dataclass(frozen=True)
class ForceComparison:
    mae: float
    max_abs_error: float
    correlation: float

    def to_dict(self) -> dict:
        return {"mae": self.mae, "max_abs_error": self.max_abs_error, "correlation": self.correlation}


def force_comparison(reproduced, demonstrated) -> ForceComparison:
    """MAE, maximum absolute error and Pearson correlation of two equally long force profiles."""
    r = np.asarray(reproduced, dtype=np.float64).ravel()
    d = np.asarray(demonstrated, dtype=np.float64).ravel()
    if r.shape != d.shape or r.size < 2:
        raise LfdInputError(f"reproduced, demonstrated: need equal lengths >= 2, got {r.size} and {d.size}")
    error = np.abs(r - d)
    correlation = float(stats.pearsonr(r, d).statistic) if np.std(r) > 0 and np.std(d) > 0 else float("nan")
    return ForceComparison(float(error.mean()), float(error.max()), correlation)
