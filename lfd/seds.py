"""Stable Estimator of Dynamical Systems (SEDS), after Khansari-Zadeh and Billard (2011),
"Learning Stable Nonlinear Dynamical Systems With Gaussian Mixture Models", IEEE T-RO 27(5).

The motion is a first-order system relative to the target x*:

    xdot = f(x) = sum_k h_k(x) A_k (x - x*),   h_k(x) = pi_k N(x; mu_k, S_k) / sum_j pi_j N(x; mu_j, S_j)

which is GMR of velocity on position for a joint GMM whose components satisfy the paper's
constraint b_k = 0 (mu_xdot,k = A_k mu_x,k in the target frame). With the second constraint
A_k + A_k^T negative definite, V(x) = |x - x*|^2 decreases along every trajectory
(Vdot = sum_k h_k (x - x*)^T A_k (x - x*) < 0), so x* is globally asymptotically stable.

Fitting ("SEDS-MSE"): start from an EM fit of the joint [x - x*, xdot] data, take
A_k = Sigma_xdot x Sigma_x^-1 pushed into the stable set, then minimise the mean squared velocity
error over priors (softmax), means, position covariances (Cholesky, log diagonal) and A_k with
scipy's SLSQP, subject to eig((A_k + A_k^T)/2) <= -margin, with analytic gradients of the loss
and of the constraints.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import minimize

from lfd.errors import LfdInputError, finite_array
from lfd.gmm import GaussianMixture, as_data_matrix, fit_gmm


@dataclass(frozen=True, eq=False)
class SEDS:
    """A learnt stable dynamical system (immutable). mixture is over absolute positions (D,),
    A (K, D, D) in 1/s, target (D,). velocity(x) gives xdot for positions (D,) or (N, D), in the
    data's units per s."""

    mixture: GaussianMixture
    A: np.ndarray
    target: np.ndarray

    def __post_init__(self):
        """Check shapes and finiteness, and that every (A_k + A_k^T) is negative definite: a model
        that breaks the Lyapunov condition is not a SEDS and could drive the arm away from x*."""
        if not isinstance(self.mixture, GaussianMixture):
            raise LfdInputError("mixture: must be an lfd.GaussianMixture")
        k, d = self.mixture.n_components, self.mixture.n_features
        for name, shape in (("A", (k, d, d)), ("target", (d,))):
            object.__setattr__(self, name, finite_array(getattr(self, name), name, shape))
        top = np.max(np.linalg.eigvalsh(0.5 * (self.A + np.swapaxes(self.A, 1, 2))), axis=1)
        if np.any(top >= 0):
            i = int(np.argmax(top >= 0))
            raise LfdInputError(f"A[{i}]: A + A^T must be negative definite (largest eigenvalue of the "
                                f"symmetric part is {top[i]:.3g}); the system would not be stable")

    @classmethod
    def from_dict(cls, mixture: GaussianMixture, document) -> "SEDS":
        """Rebuild from `to_dict()` output and its position mixture; errors name the field."""
        if not isinstance(document, dict):
            raise LfdInputError("must be an object with A and target")
        for name in ("A", "target"):
            if name not in document:
                raise LfdInputError(f"{name}: is missing")
        return cls(mixture, document["A"], document["target"])

    def to_dict(self) -> dict:
        return {"A": self.A.tolist(), "target": self.target.tolist()}

    def velocity(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        single = x.ndim == 1
        X = as_data_matrix(x[None] if single else x, "x", self.target.shape[0])
        h = self.mixture.responsibilities(X)
        rel = X - self.target
        v = np.einsum("nk,kij,nj->ni", h, self.A, rel)
        return v[0] if single else v

    def simulate(self, starts, *, dt: float, n_steps: int) -> np.ndarray:
        """Integrate from starts (M, D) with 4th-order Runge-Kutta; returns (n_steps + 1, M, D)."""
        x = as_data_matrix(np.atleast_2d(starts), "starts", self.target.shape[0]).copy()
        path = np.empty((n_steps + 1,) + x.shape)
        path[0] = x
        for step in range(n_steps):
            k1 = self.velocity(x)
            k2 = self.velocity(x + 0.5 * dt * k1)
            k3 = self.velocity(x + 0.5 * dt * k2)
            k4 = self.velocity(x + dt * k3)
            x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            path[step + 1] = x
        return path

    def max_symmetric_eigenvalue(self) -> float:
        """Largest eigenvalue of any (A_k + A_k^T)/2; negative means the Lyapunov condition holds."""
        sym = 0.5 * (self.A + np.swapaxes(self.A, 1, 2))
        return float(np.max(np.linalg.eigvalsh(sym)))


@dataclass(frozen=True)
class StabilityReport:
    """Numerical check of global asymptotic stability."""

    lyapunov_condition: bool  # every (A_k + A_k^T) negative definite
    max_symmetric_eigenvalue: float
    lyapunov_decreasing: bool  # Vdot < 0 at every sampled point
    n_starts: int
    n_converged: int
    max_final_distance: float

    @property
    def stable(self) -> bool:
        return self.lyapunov_condition and self.lyapunov_decreasing and self.n_converged == self.n_starts


def check_stability(model: SEDS, *, n_starts: int = 100, radius: float | None = None, dt: float = 0.01,
                    n_steps: int = 2000, tolerance: float | None = None, seed: int = 0) -> StabilityReport:
    """Check GAS numerically: the algebraic Lyapunov condition, Vdot < 0 at 10,000 random points
    out to 10 x radius, and convergence to the target from n_starts random starts within radius
    (default: twice the mixture's extent around the target) after n_steps of RK4."""
    rng = np.random.default_rng(seed)
    d = model.target.shape[0]
    spread = np.max(np.linalg.norm(model.mixture.means - model.target, axis=1) + 3 * np.sqrt(
        np.max(np.linalg.eigvalsh(model.mixture.covariances), axis=1)))
    radius = float(radius or 2.0 * spread)
    tolerance = float(tolerance or 1e-3 * radius)
    probes = model.target + _ball(rng, 10_000, d, 10.0 * radius)
    vdot = np.einsum("ni,ni->n", probes - model.target, model.velocity(probes))
    starts = model.target + _ball(rng, n_starts, d, radius)
    final = model.simulate(starts, dt=dt, n_steps=n_steps)[-1]
    distance = np.linalg.norm(final - model.target, axis=1)
    max_eig = model.max_symmetric_eigenvalue()
    return StabilityReport(max_eig < 0, max_eig, bool(np.all(vdot < 0)), n_starts,
                           int(np.sum(distance < tolerance)), float(distance.max()))


def _ball(rng, n: int, d: int, radius: float) -> np.ndarray:
    direction = rng.standard_normal((n, d))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return direction * radius * rng.random((n, 1)) ** (1.0 / d)


class _Packing:
    """Flatten/unflatten (logits, means, Cholesky factors with log diagonal, A) for the optimiser."""

    def __init__(self, k: int, d: int):
        self.k, self.d = k, d
        self.tril = np.tril_indices(d)
        self.diag = self.tril[0] == self.tril[1]
        self.sizes = [k, k * d, k * len(self.tril[0]), k * d * d]

    def pack(self, priors, means, covariances, A) -> np.ndarray:
        chol = np.linalg.cholesky(covariances)[:, self.tril[0], self.tril[1]]
        chol[:, self.diag] = np.log(chol[:, self.diag])
        return np.concatenate([np.log(priors), means.ravel(), chol.ravel(), A.ravel()])

    def pack_gradient(self, L, d_logits, d_means, d_L, d_A) -> np.ndarray:
        """Chain rule to the packed parameters (log diagonal of L)."""
        d_chol = d_L[:, self.tril[0], self.tril[1]]
        d_chol[:, self.diag] *= L[:, self.tril[0], self.tril[1]][:, self.diag]
        return np.concatenate([d_logits, d_means.ravel(), d_chol.ravel(), d_A.ravel()])

    def unpack(self, theta):
        k, d = self.k, self.d
        logits, means, chol, A = np.split(theta, np.cumsum(self.sizes)[:-1])
        logits = logits - logits.max()
        priors = np.exp(logits) / np.exp(logits).sum()
        chol = chol.reshape(k, -1).copy()
        chol[:, self.diag] = np.exp(chol[:, self.diag])
        L = np.zeros((k, d, d))
        L[:, self.tril[0], self.tril[1]] = chol
        return priors, means.reshape(k, d), L, A.reshape(k, d, d)


def _loss_and_gradient(priors, means, L, A, X, V, scale):
    """SEDS-MSE loss 0.5 mean |f(x) - v|^2 / scale and its gradient in the packed parameters'
    natural form: (d/d log-prior logits, d/d means, d/d L (lower), d/d A)."""
    n = X.shape[0]
    L_inv = np.linalg.inv(L)
    diff = X[:, None, :] - means[None]  # (N, K, D)
    z = np.einsum("kij,nkj->nki", L_inv, diff)
    log_w = np.log(priors) - np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)), axis=1) - 0.5 * np.sum(z * z, axis=2)
    log_w -= log_w.max(axis=1, keepdims=True)
    h = np.exp(log_w)
    h /= h.sum(axis=1, keepdims=True)
    y = np.einsum("kij,nj->nki", A, X)  # each component's velocity A_k x
    error = np.einsum("nk,nki->ni", h, y) - V
    c = 1.0 / (n * scale)
    loss = 0.5 * c * float(np.sum(error * error))
    g = c * np.einsum("ni,nki->nk", error, y)  # dJ/dh
    q = h * (g - np.sum(h * g, axis=1, keepdims=True))  # dJ/d log-weight (softmax)
    u = np.einsum("kji,nkj->nki", L_inv, z)  # Sigma_k^-1 (x - mu_k)
    d_logits = q.sum(axis=0)
    d_means = np.einsum("nk,nki->ki", q, u)
    d_L = np.einsum("nk,nki,nkj->kij", q, u, z)
    d_L -= d_logits[:, None, None] * np.eye(X.shape[1]) / np.diagonal(L, axis1=1, axis2=2)[:, :, None]
    d_A = c * np.einsum("nk,ni,nj->kij", h, error, X)
    return loss, (d_logits, d_means, np.tril(d_L), d_A)


def _stable_start(A: np.ndarray, margin: float) -> np.ndarray:
    """Shift each A_k by a multiple of I so its symmetric part's eigenvalues are <= -2 margin."""
    A = A.copy()
    for k in range(A.shape[0]):
        top = np.max(np.linalg.eigvalsh(0.5 * (A[k] + A[k].T)))
        if top > -2 * margin:
            A[k] -= (top + 2 * margin) * np.eye(A.shape[1])
    return A


def fit_seds(positions: Sequence[np.ndarray], velocities: Sequence[np.ndarray], n_components: int, *,
             target=None, margin: float = 1e-3, reg: float = 1e-6, max_iter: int = 300, seed: int = 0) -> SEDS:
    """Fit SEDS to demonstrations: positions[i] (T_i, D) and velocities[i] (T_i, D) per demonstration.

    target defaults to the mean final position. margin (1/s, in units of A) bounds the symmetric
    parts' eigenvalues away from 0; reg regularises the initial EM fit of the joint data.
    """
    if len(positions) == 0 or len(positions) != len(velocities):
        raise LfdInputError("positions, velocities: need the same, non-zero number of demonstrations")
    xs = [as_data_matrix(p, f"positions[{i}]") for i, p in enumerate(positions)]
    d = xs[0].shape[1]
    vs = [as_data_matrix(v, f"velocities[{i}]", d) for i, v in enumerate(velocities)]
    for i, (x, v) in enumerate(zip(xs, vs)):
        if x.shape != v.shape or x.shape[1] != d:
            raise LfdInputError(f"velocities[{i}]: must have the shape of positions[{i}] {x.shape}")
    target = np.mean([x[-1] for x in xs], axis=0) if target is None else np.asarray(target, dtype=np.float64)
    if target.shape != (d,) or not np.all(np.isfinite(target)):
        raise LfdInputError(f"target: must be {d} finite numbers")
    if not margin > 0:
        raise LfdInputError(f"margin: must be > 0, got {margin}")
    X = np.vstack(xs) - target
    V = np.vstack(vs)
    scale = max(float(np.mean(V * V)), 1e-300)

    joint = fit_gmm(np.hstack([X, V]), n_components, reg=reg, seed=seed)
    sx, svx = joint.covariances[:, :d, :d], joint.covariances[:, d:, :d]
    A0 = _stable_start(np.linalg.solve(sx, np.swapaxes(svx, 1, 2)).swapaxes(1, 2), margin)
    packing = _Packing(n_components, d)
    theta0 = packing.pack(joint.priors, joint.means[:, :d], sx, A0)
    a_start = len(theta0) - n_components * d * d

    def loss(theta):
        priors, means, L, A = packing.unpack(theta)
        value, grads = _loss_and_gradient(priors, means, L, A, X, V, scale)
        return value, packing.pack_gradient(L, *grads)

    def stability(theta):  # >= 0 where every symmetric part has eigenvalues <= -margin
        A = theta[a_start:].reshape(n_components, d, d)
        return (-np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, 1, 2))) - margin).ravel()

    def stability_jacobian(theta):  # d(-lambda)/dA = -v v^T for each eigenpair of the symmetric part
        A = theta[a_start:].reshape(n_components, d, d)
        _, vectors = np.linalg.eigh(0.5 * (A + np.swapaxes(A, 1, 2)))
        jac = np.zeros((n_components * d, theta.size))
        for k in range(n_components):
            for i in range(d):
                v = vectors[k][:, i]
                start = a_start + k * d * d
                jac[k * d + i, start:start + d * d] = -np.outer(v, v).ravel()
        return jac

    result = minimize(loss, theta0, jac=True, method="SLSQP",
                      constraints=[{"type": "ineq", "fun": stability, "jac": stability_jacobian}],
                      options={"maxiter": max_iter, "ftol": 1e-10})
    # SLSQP may end a hair outside the feasible set; within margin/2 the shift below restores it
    feasible = np.all(stability(result.x) >= -0.5 * margin)
    theta = result.x if feasible and result.fun <= loss(theta0)[0] else theta0
    priors, means, L, A = packing.unpack(theta)
    A = _stable_start(A, margin / 2)  # clears any round-off violation left by the optimiser
    mixture = GaussianMixture(priors, means + target, L @ np.swapaxes(L, 1, 2))
    return SEDS(mixture, A, target)
