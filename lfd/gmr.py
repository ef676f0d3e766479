"""Gaussian mixture regression (thesis eq. 3.4): the outputs' conditional distribution given inputs.

`GMR` is a compiled query object: the constructor precomputes, per component, the input marginal's
inverse Cholesky factor and log normaliser, the regression gain Sigma_oi Sigma_ii^-1 and the
conditional covariance Sigma_oo - Sigma_oi Sigma_ii^-1 Sigma_io; a query then only runs a small
numba kernel. Component weights are normalised with log-sum-exp, so queries far from the data
still return the nearest component's prediction instead of NaN.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from lfd import _kernels
from lfd.errors import LfdInputError
from lfd.gmm import GaussianMixture, inverse_cholesky


def _index_set(values, n_features: int, field_name: str) -> np.ndarray:
    try:
        idx = np.asarray(values, dtype=np.int64).reshape(-1)
    except (TypeError, ValueError):
        raise LfdInputError(f"{field_name}: must be a sequence of feature indices") from None
    if idx.size == 0:
        raise LfdInputError(f"{field_name}: must name at least one feature")
    if np.any(idx < 0) or np.any(idx >= n_features):
        raise LfdInputError(f"{field_name}: indices must be in 0..{n_features - 1}, got {idx.tolist()}")
    if len(set(idx.tolist())) != idx.size:
        raise LfdInputError(f"{field_name}: indices must not repeat, got {idx.tolist()}")
    return idx


class GMR:
    """Regression of mixture features `outputs` on features `inputs` (index sequences).

    predict(x) takes one input (n_in,) -> (mean (n_out,), covariance (n_out, n_out)) or a batch
    (N, n_in) -> ((N, n_out), (N, n_out, n_out)). The covariance is the law of total covariance
    over the components: sum_k h_k (Sigma_k^cond + m_k m_k^T) - mean mean^T.
    """

    def __init__(self, mixture: GaussianMixture, inputs: Sequence[int], outputs: Sequence[int]):
        if not isinstance(mixture, GaussianMixture):
            raise LfdInputError("mixture: must be an lfd.GaussianMixture")
        d = mixture.n_features
        self.mixture = mixture
        self.inputs = _index_set(inputs, d, "inputs")
        self.outputs = _index_set(outputs, d, "outputs")
        if set(self.inputs.tolist()) & set(self.outputs.tolist()):
            raise LfdInputError("inputs, outputs: must be disjoint index sets")
        self._precompute()

    def _precompute(self) -> None:
        i, o = self.inputs, self.outputs
        cov = self.mixture.covariances
        cov_ii = cov[:, i][:, :, i]
        cov_oi = cov[:, o][:, :, i]
        cov_oo = cov[:, o][:, :, o]
        chol_inv, logdet = inverse_cholesky(cov_ii)
        # gain = Sigma_oi Sigma_ii^-1 = (Sigma_ii^-1 Sigma_io)^T, via the SPD solve
        gain = np.swapaxes(np.linalg.solve(cov_ii, np.swapaxes(cov_oi, 1, 2)), 1, 2)
        cond = cov_oo - gain @ np.swapaxes(cov_oi, 1, 2)
        cond = 0.5 * (cond + np.swapaxes(cond, 1, 2))
        n_in = i.size
        self._mu_in = np.ascontiguousarray(self.mixture.means[:, i])
        self._mu_out = np.ascontiguousarray(self.mixture.means[:, o])
        self._chol_inv = chol_inv
        self._log_norm = np.log(self.mixture.priors) - 0.5 * (n_in * math.log(2 * math.pi) + logdet)
        self._gain = np.ascontiguousarray(gain)
        self._cond_cov = np.ascontiguousarray(cond)
        self._args = (self._mu_in, self._chol_inv, self._log_norm, self._mu_out, self._gain, self._cond_cov)
        self._n_in, self._n_out = n_in, o.size
        self.predict(self._mu_in[0])  # compile (or load from cache) now, not inside a control loop
        self.predict(self._mu_in[:1])

    @property
    def n_inputs(self) -> int:
        return self._n_in

    @property
    def n_outputs(self) -> int:
        return self._n_out

    def predict(self, x):
        """Conditional mean and covariance of the outputs for one input (n_in,) or a batch (N, n_in)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1 and x.shape[0] == self._n_in:
            mean = np.empty(self._n_out)
            cov = np.empty((self._n_out, self._n_out))
            if not _kernels.gmr_query_one(x, *self._args, mean, cov):
                raise LfdInputError("x: must be finite")
            return mean, cov
        if x.ndim == 2 and x.shape[1] == self._n_in:
            x = np.ascontiguousarray(x)
            means = np.empty((x.shape[0], self._n_out))
            covs = np.empty((x.shape[0], self._n_out, self._n_out))
            bad = _kernels.gmr_query_batch(x, *self._args, means, covs)
            if bad >= 0:
                raise LfdInputError(f"x[{bad}]: must be finite")
            return means, covs
        raise LfdInputError(f"x: must have shape ({self._n_in},) or (N, {self._n_in}), got {x.shape}")

    def predict_into(self, x: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> None:
        """Allocation-free query for a control loop: x (n_in,), mean (n_out,), cov (n_out, n_out)
        must be C-contiguous float64 arrays; the results are written into mean and cov."""
        if not _kernels.gmr_query_one(x, *self._args, mean, cov):
            raise LfdInputError("x: must be finite")

    def weights(self, x) -> np.ndarray:
        """Component activation weights h_k(x) for one input (n_in,) -> (K,)."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        if x.shape[0] != self._n_in or not np.all(np.isfinite(x)):
            raise LfdInputError(f"x: must be {self._n_in} finite numbers")
        h = np.empty(self.mixture.n_components)
        _kernels.log_weights(x, self._mu_in, self._chol_inv, self._log_norm, h)
        _kernels.normalise_log(h)
        return h
