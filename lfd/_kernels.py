"""Compiled inner loops (numba, cached on disk) for k-means, EM and GMR queries.

Everything here works on plain float64 arrays so the public classes stay thin. Log densities are
combined with log-sum-exp so nothing overflows or turns into NaN far from the data.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

LOG_2PI = math.log(2.0 * math.pi)


@njit(cache=True)
def lloyd(X, centers, max_iter, min_changed):
    """Lloyd's k-means from `centers` (K, D), updated in place, until at most `min_changed` labels
    change; returns labels (N,)."""
    n, d = X.shape
    k_count = centers.shape[0]
    labels = np.full(n, -1, dtype=np.int64)
    sums = np.zeros((k_count, d))
    counts = np.zeros(k_count)
    for _ in range(max_iter):
        changed = 0
        sums[:] = 0.0
        counts[:] = 0.0
        for i in range(n):
            best, best_k = np.inf, 0
            for k in range(k_count):
                dist = 0.0
                for j in range(d):
                    diff = X[i, j] - centers[k, j]
                    dist += diff * diff
                if dist < best:
                    best, best_k = dist, k
            if labels[i] != best_k:
                labels[i] = best_k
                changed += 1
            counts[best_k] += 1.0
            for j in range(d):
                sums[best_k, j] += X[i, j]
        for k in range(k_count):
            if counts[k] > 0:  # an empty cluster keeps its old center
                for j in range(d):
                    centers[k, j] = sums[k, j] / counts[k]
        if changed <= min_changed:
            break
    return labels


@njit(cache=True)
def cholesky_lower(A, L):
    """Cholesky factor of the symmetric matrix A into L (lower); returns log det(A) or NaN if not PD."""
    d = A.shape[0]
    logdet = 0.0
    for i in range(d):
        for j in range(i + 1):
            s = A[i, j]
            for m in range(j):
                s -= L[i, m] * L[j, m]
            if i == j:
                if s <= 0.0:
                    return np.nan
                L[i, i] = math.sqrt(s)
                logdet += 2.0 * math.log(L[i, i])
            else:
                L[i, j] = s / L[j, j]
        for j in range(i + 1, d):
            L[i, j] = 0.0
    return logdet


# Responsibilities below exp(-50) relative to the largest cannot change a double-precision sum
# that already holds 1.0, so those terms are skipped (no exp, no accumulation).
NEGLIGIBLE_LOG = -50.0


@functools.lru_cache(maxsize=None)
def em_step_for(d: int):
    """The EM pass compiled for D = d features: a constant D lets numba unroll the small loops
    over dimensions, which halves the time per iteration. Each D is compiled once and cached."""

    @njit(cache=True)
    def em_step(X, priors, means, covariances, reg):
        """One fused E+M pass over X, updating the mixture in place; returns the total log-likelihood.

        Sufficient statistics are accumulated about each component's previous mean, which keeps the
        covariance update free of the cancellation of E[xx^T] - mu mu^T.
        Returns NaN if a covariance stopped being positive definite.
        """
        n = X.shape[0]
        k_count = priors.shape[0]
        chol = np.zeros((d, d))
        chol_inv = np.zeros((k_count, d, d))
        log_norm = np.empty(k_count)
        for k in range(k_count):
            logdet = cholesky_lower(covariances[k], chol)
            if math.isnan(logdet):
                return np.nan
            invert_lower(chol, chol_inv[k])
            log_norm[k] = math.log(priors[k]) - 0.5 * (d * LOG_2PI + logdet)
        weight = np.zeros(k_count)
        first = np.zeros((k_count, d))
        second = np.zeros((k_count, d, d))
        log_p = np.empty(k_count)
        diffs = np.empty((k_count, d))
        total = 0.0
        for i in range(n):
            peak = -np.inf
            for k in range(k_count):
                for j in range(d):
                    diffs[k, j] = X[i, j] - means[k, j]
                maha = 0.0
                for a in range(d):
                    s = 0.0
                    for b in range(a + 1):
                        s += chol_inv[k, a, b] * diffs[k, b]
                    maha += s * s
                log_p[k] = log_norm[k] - 0.5 * maha
                if log_p[k] > peak:
                    peak = log_p[k]
            acc = 0.0
            for k in range(k_count):
                shifted = log_p[k] - peak
                log_p[k] = math.exp(shifted) if shifted > NEGLIGIBLE_LOG else 0.0
                acc += log_p[k]
            total += peak + math.log(acc)
            inv = 1.0 / acc
            for k in range(k_count):
                if log_p[k] == 0.0:
                    continue
                r = log_p[k] * inv
                weight[k] += r
                for a in range(d):
                    ra = r * diffs[k, a]
                    first[k, a] += ra
                    for b in range(a + 1):
                        second[k, a, b] += ra * diffs[k, b]
        eps = 10.0 * np.finfo(np.float64).eps
        for k in range(k_count):
            w = weight[k] + eps
            priors[k] = w / (n + k_count * eps)
            for a in range(d):
                first[k, a] /= w
            for a in range(d):
                for b in range(a + 1):
                    c = second[k, a, b] / w - first[k, a] * first[k, b]
                    if a == b:
                        c += reg
                    covariances[k, a, b] = c
                    covariances[k, b, a] = c
            for a in range(d):
                means[k, a] += first[k, a]
        return total

    return em_step


@njit(cache=True)
def invert_lower(L, out):
    """Inverse of a lower-triangular matrix (forward substitution on the identity)."""
    d = L.shape[0]
    for col in range(d):
        for row in range(d):
            if row < col:
                out[row, col] = 0.0
                continue
            s = 1.0 if row == col else 0.0
            for m in range(col, row):
                s -= L[row, m] * out[m, col]
            out[row, col] = s / L[row, row]


@njit(cache=True)
def log_weights(x, mu, chol_inv, log_norm, out):
    """out[k] = log(pi_k N(x; mu_k, Sigma_k)) for one sample, with Sigma_k^-1 = chol_inv^T chol_inv."""
    k_count, d = mu.shape
    for k in range(k_count):
        maha = 0.0
        for a in range(d):
            s = 0.0
            for b in range(a + 1):
                s += chol_inv[k, a, b] * (x[b] - mu[k, b])
            maha += s * s
        out[k] = log_norm[k] - 0.5 * maha


@njit(cache=True)
def normalise_log(log_w):
    """Turn log weights into probabilities in place (log-sum-exp); returns the log normaliser."""
    peak = -np.inf
    for k in range(log_w.shape[0]):
        if log_w[k] > peak:
            peak = log_w[k]
    acc = 0.0
    for k in range(log_w.shape[0]):
        log_w[k] = math.exp(log_w[k] - peak)
        acc += log_w[k]
    for k in range(log_w.shape[0]):
        log_w[k] /= acc
    return peak + math.log(acc)


@njit(cache=True)
def gmr_query(x, mu_in, chol_inv, log_norm, mu_out, gain, cond_cov, mean, cov, h, m):
    """Conditional mean and covariance of the outputs given one input x (scratch h (K,), m (K, n_out)).

    mean = sum_k h_k m_k, cov = sum_k h_k (Sigma_k^cond + (m_k - mean)(m_k - mean)^T),
    the law of total covariance written about the mixture mean for numerical safety.
    Returns False if x is not finite.
    """
    k_count, n_in = mu_in.shape
    n_out = mu_out.shape[1]
    for a in range(n_in):
        if not math.isfinite(x[a]):
            return False
    log_weights(x, mu_in, chol_inv, log_norm, h)
    normalise_log(h)
    for a in range(n_out):
        mean[a] = 0.0
    for k in range(k_count):
        for a in range(n_out):
            s = mu_out[k, a]
            for b in range(n_in):
                s += gain[k, a, b] * (x[b] - mu_in[k, b])
            m[k, a] = s
            mean[a] += h[k] * s
    for a in range(n_out):
        for b in range(a + 1):
            s = 0.0
            for k in range(k_count):
                s += h[k] * (cond_cov[k, a, b] + (m[k, a] - mean[a]) * (m[k, b] - mean[b]))
            cov[a, b] = s
            cov[b, a] = s
    return True


@njit(cache=True)
def gmr_query_one(x, mu_in, chol_inv, log_norm, mu_out, gain, cond_cov, mean, cov):
    """gmr_query with its own scratch space: the single-query hot path."""
    k_count = mu_in.shape[0]
    h = np.empty(k_count)
    m = np.empty((k_count, mu_out.shape[1]))
    return gmr_query(x, mu_in, chol_inv, log_norm, mu_out, gain, cond_cov, mean, cov, h, m)


@njit(cache=True)
def gmr_query_batch(X, mu_in, chol_inv, log_norm, mu_out, gain, cond_cov, means, covs):
    """gmr_query for every row of X; returns the index of the first non-finite row, or -1."""
    k_count = mu_in.shape[0]
    h = np.empty(k_count)
    m = np.empty((k_count, mu_out.shape[1]))
    for i in range(X.shape[0]):
        if not gmr_query(X[i], mu_in, chol_inv, log_norm, mu_out, gain, cond_cov,
                         means[i], covs[i], h, m):
            return i
    return -1


@njit(cache=True)
def responsibilities_batch(X, mu, chol_inv, log_norm, out):
    """Posterior component probabilities (N, K) into out; returns the per-sample log densities."""
    n = X.shape[0]
    log_density = np.empty(n)
    for i in range(n):
        log_weights(X[i], mu, chol_inv, log_norm, out[i])
        log_density[i] = normalise_log(out[i])
    return log_density
