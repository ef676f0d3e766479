"""Stable Estimator of Dynamical Systems (SEDS), after Khansari-Zadeh and Billard (2011),
"Learning Stable Nonlinear Dynamical Systems With Gaussian Mixture Models", IEEE T-RO 27(5).

The motion is a first-order system relative to the target x*:

    xdot = f(x) = sum_k h_k(x) A_k (x - x*),   h_k(x) = pi_k N(x; mu_k, S_k) / sum_j pi_j N(x; mu_j, S_j)

which is GMR of velocity on position for a joint GMM whose components satisfy the paper's
constraint b_k = 0 (mu_xdot,k = A_k mu_x,k in the target frame). With the second constraint
A_k + A_k^T negative definite, V(x) = |x - x*|^2 decreases along every trajectory
(Vdot = sum_k h_k (x - x*)^T A_k (x - x*) < 0), so x* is globally asymptotically stable.

Fitting ("SEDS-MSE"): start from an EM fit of the joint [x - x*, xdot] data, take each A_k as
the responsibility-weighted least-squares fit of xdot on x - x*, projected onto the stable set
(the symmetric part's eigenvalues clipped), then minimise the mean squared velocity error over
priors (softmax), means, position covariances (Cholesky, log diagonal) and A_k with scipy's SLSQP,
subject to eig((A_k + A_k^T)/2) <= -margin, with analytic gradients of the loss and of the
constraints, on data scaled to one length unit.

The margin is a rate: |x - x*| shrinks at least as fast as exp(-margin t). A margin near 0 is
stable only in the limit: demonstrations that start at rest far from the target (a minimum-jerk
reach, a LASA drawing) pull some A_k towards 0, and starts in that region then take hours to
arrive. So the default margin is a fifth of the demonstrations' own contraction rate.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from lfd.errors import ConvergenceWarning, LfdInputError, finite_array
from lfd.gmm import FitReport, GaussianMixture, as_data_matrix, fit_gmm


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


MAX_CHECK_STEPS = 20_000


def check_stability(model: SEDS, *, n_starts: int = 100, radius: float | None = None, dt: float | None = None,
                    n_steps: int | None = None, tolerance: float | None = None, seed: int = 0) -> StabilityReport:
    """Check GAS numerically: the algebraic Lyapunov condition, Vdot < 0 at 10,000 random points
    out to 10 x radius, and convergence to within `tolerance` (default 1e-3 x radius) of the target
    from n_starts random starts within radius (default: twice the mixture's extent around the
    target) by RK4 with step dt (default 10 ms, shorter for a fast system).

    The Lyapunov condition bounds the horizon needed: with m = -max eig((A_k + A_k^T)/2),
    |x(t) - x*| <= |x(0) - x*| exp(-m t), so every start has arrived by ln(radius / tolerance) / m.
    By default it integrates 1.5 times that (at least 2000 steps, at most MAX_CHECK_STEPS), and
    stops as soon as every start has arrived."""
    rng = np.random.default_rng(seed)
    d = model.target.shape[0]
    spread = np.max(np.linalg.norm(model.mixture.means - model.target, axis=1) + 3 * np.sqrt(
        np.max(np.linalg.eigvalsh(model.mixture.covariances), axis=1)))
    radius = float(radius or 2.0 * spread)
    tolerance = float(tolerance or 1e-3 * radius)
    probes = model.target + _ball(rng, 10_000, d, 10.0 * radius)
    vdot = np.einsum("ni,ni->n", probes - model.target, model.velocity(probes))
    max_eig = model.max_symmetric_eigenvalue()
    if dt is None:  # RK4 is stable for steps below about 2.8 / |eigenvalue|
        dt = min(0.01, 0.5 / max(float(np.max(np.linalg.norm(model.A, ord=2, axis=(1, 2)))), 1e-12))
    if n_steps is None:
        arrival = np.log(radius / tolerance) / -max_eig if max_eig < 0 else np.inf
        n_steps = int(min(max(2000, np.ceil(1.5 * arrival / dt)), MAX_CHECK_STEPS))
    x = model.target + _ball(rng, n_starts, d, radius)
    with threadpool_limits(1):
        for done in range(0, n_steps, 100):
            x = model.simulate(x, dt=dt, n_steps=min(100, n_steps - done))[-1]
            distance = np.linalg.norm(x - model.target, axis=1)
            if np.all(distance < tolerance):
                break
    return StabilityReport(max_eig < 0, max_eig, bool(np.all(vdot < 0)), n_starts,
                           int(np.sum(distance < tolerance)), float(distance.max()))


def reproduction_error(model: SEDS, times: Sequence[np.ndarray], positions: Sequence[np.ndarray]) -> np.ndarray:
    """Per demonstration, how far its points lie from the path the model traces from its first
    point (mean distance to the nearest point of that path, in the positions' unit, e.g. m): the
    shape is compared, not the speed along it. The model runs for twice the demonstration's
    duration, sampled 4 times as finely. -> (M,)"""
    errors = []
    for i, (t, x) in enumerate(zip(times, positions)):
        t, x = np.asarray(t, dtype=np.float64), as_data_matrix(x, f"positions[{i}]", model.target.shape[0])
        if t.shape != (x.shape[0],) or np.any(np.diff(t) <= 0):
            raise LfdInputError(f"times[{i}]: must be increasing, one per position")
        dt = float(np.min(np.diff(t))) / 4
        path = model.simulate(x[0], dt=dt, n_steps=int(np.ceil(2 * (t[-1] - t[0]) / dt)))[:, 0]
        nearest = np.min(np.linalg.norm(x[:, None, :] - path[None], axis=2), axis=1)
        errors.append(float(np.mean(nearest)))
    return np.array(errors)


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

    def bounds(self) -> list[tuple[float, float]]:
        """Box bounds for SLSQP on data in units of order 1 (see `SEDSEstimator.fit`): priors within
        e^-20 of each other, means within 10 lengths, Gaussian widths 1e-3 to 10 lengths."""
        chol = [(np.log(1e-3), np.log(10.0)) if diagonal else (-10.0, 10.0) for diagonal in self.diag] * self.k
        return [(-20.0, 20.0)] * self.k + [(-10.0, 10.0)] * (self.k * self.d) + chol + [(None, None)] * (
            self.k * self.d * self.d)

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


def _project_stable(A: np.ndarray, margin: float) -> np.ndarray:
    """The nearest matrices (Frobenius) whose symmetric parts have eigenvalues <= -margin: clip the
    symmetric part's eigenvalues, keep the antisymmetric part."""
    sym = 0.5 * (A + np.swapaxes(A, 1, 2))
    values, vectors = np.linalg.eigh(sym)
    clipped = np.einsum("kij,kj,klj->kil", vectors, np.minimum(values, -margin), vectors)
    return clipped + (A - sym)


def contraction_rate(positions, velocities, target) -> float:
    """How fast the demonstrations close on the target (1/s): the rate a of the isotropic linear
    system xdot = -a (x - x*) that fits them best in least squares (> 0 when they approach it)."""
    X, V = np.vstack(positions) - target, np.vstack(velocities)
    return float(np.sum(V * -X) / max(float(np.sum(X * X)), 1e-300))


def fit_seds(positions: Sequence[np.ndarray], velocities: Sequence[np.ndarray], n_components: int, *,
             target=None, margin: float | None = None, reg: float = 1e-6, max_iter: int = 500, seed: int = 0) -> SEDS:
    """Fit SEDS to demonstrations: positions[i] (T_i, D) and velocities[i] (T_i, D) per demonstration.
    Always returns a `SEDS`; `SEDSEstimator` gives the same fit with its report.

    target defaults to the mean final position. margin (1/s) bounds the symmetric parts'
    eigenvalues at or below -margin, so that |x - x*| shrinks at least as fast as exp(-margin t)
    from anywhere; the default is a fifth of the demonstrations' own contraction rate
    (`contraction_rate`, at least 1e-3 /s), so that every start arrives within a few multiples of
    the demonstrations' duration, not only in the limit. reg regularises the initial EM fit.
    """
    return SEDSEstimator(n_components, target=target, margin=margin, reg=reg, max_iter=max_iter,
                         seed=seed).fit(positions, velocities).model_


class SEDSEstimator:
    """SEDS fitting, scikit-learn style: `fit(positions, velocities)` returns self and sets `model_`
    (the `SEDS`), `report_` (a `FitReport`: optimiser iterations, whether it converged, the final
    loss: half the mean squared velocity error over the mean squared velocity) and `margin_` (1/s).
    Parameters as for `fit_seds`. Warns `ConvergenceWarning` when the optimiser stops at max_iter."""

    def __init__(self, n_components: int, *, target=None, margin: float | None = None, reg: float = 1e-6,
                 max_iter: int = 500, seed: int = 0):
        self.n_components, self.target, self.margin = n_components, target, margin
        self.reg, self.max_iter, self.seed = reg, max_iter, seed

    def fit(self, positions: Sequence[np.ndarray], velocities: Sequence[np.ndarray]) -> "SEDSEstimator":
        xs, vs, target = _check_demonstrations(positions, velocities, self.target)
        margin = self.margin
        if margin is None:
            margin = max(0.2 * contraction_rate(xs, vs, target), 1e-3)
        if not (margin > 0 and np.isfinite(margin)):
            raise LfdInputError(f"margin: must be a finite number > 0, got {margin}")
        # Positions and velocities in one length unit (the demonstrations' RMS distance to the
        # target): A, in 1/s, is unchanged, and the optimiser sees parameters of order 1.
        length = float(np.sqrt(np.mean(np.sum((np.vstack(xs) - target) ** 2, axis=1)))) or 1.0
        X, V = (np.vstack(xs) - target) / length, np.vstack(vs) / length
        d = X.shape[1]
        with threadpool_limits(1):  # on matrices this small, BLAS threads only wait for each other
            joint = fit_gmm(np.hstack([X, V]), self.n_components, reg=self.reg, seed=self.seed)  # checks K
            k = joint.n_components
            start = GaussianMixture(joint.priors, joint.means[:, :d], joint.covariances[:, :d, :d])
            A0 = _project_stable(_weighted_least_squares(start.responsibilities(X), X, V), 2 * margin)
            theta, loss, n_iter, converged = _optimise(start, A0, X, V, margin, self.max_iter)
        priors, means, L, A = _Packing(k, d).unpack(theta)
        A = _project_stable(A, margin)  # clears any round-off violation left by the optimiser
        mixture = GaussianMixture(priors, means * length + target, length ** 2 * (L @ np.swapaxes(L, 1, 2)))
        self.model_, self.margin_ = SEDS(mixture, A, target), float(margin)
        self.report_ = FitReport(n_iter, None, converged, loss=loss)
        if not converged:
            warnings.warn(f"SEDS: the optimiser stopped at max_iter={self.max_iter} before converging "
                          f"(loss {loss:.3g}); raise max_iter for a closer fit", ConvergenceWarning, stacklevel=2)
        return self


def _check_demonstrations(positions, velocities, target):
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
    return xs, vs, target


def _weighted_least_squares(h: np.ndarray, X: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Per component k, the A_k minimising sum_n h_nk |A_k x_n - v_n|^2 (K, D, D)."""
    d = X.shape[1]
    xx = np.einsum("nk,ni,nj->kij", h, X, X) + 1e-9 * np.eye(d)
    vx = np.einsum("nk,ni,nj->kij", h, V, X)
    return np.linalg.solve(xx, np.swapaxes(vx, 1, 2)).swapaxes(1, 2)


def _optimise(start: GaussianMixture, A0, X, V, margin: float, max_iter: int):
    """SEDS-MSE by SLSQP from (start, A0): (theta, loss, iterations, converged)."""
    k, d = A0.shape[0], X.shape[1]
    packing = _Packing(k, d)
    theta0 = packing.pack(start.priors, start.means, start.covariances, A0)
    a_start = len(theta0) - k * d * d
    scale = max(float(np.mean(V * V)), 1e-300)

    def loss(theta):
        priors, means, L, A = packing.unpack(theta)
        value, grads = _loss_and_gradient(priors, means, L, A, X, V, scale)
        return value, packing.pack_gradient(L, *grads)

    def stability(theta):  # >= 0 where every symmetric part has eigenvalues <= -margin
        A = theta[a_start:].reshape(k, d, d)
        return (-np.linalg.eigvalsh(0.5 * (A + np.swapaxes(A, 1, 2))) - margin).ravel()

    def stability_jacobian(theta):  # d(-lambda)/dA = -v v^T for each eigenpair of the symmetric part
        A = theta[a_start:].reshape(k, d, d)
        _, vectors = np.linalg.eigh(0.5 * (A + np.swapaxes(A, 1, 2)))
        jac = np.zeros((k * d, theta.size))
        for c in range(k):
            for i in range(d):
                v = vectors[c][:, i]
                jac[c * d + i, a_start + c * d * d:a_start + (c + 1) * d * d] = -np.outer(v, v).ravel()
        return jac

    result = minimize(loss, theta0, jac=True, method="SLSQP", bounds=packing.bounds(),
                      constraints=[{"type": "ineq", "fun": stability, "jac": stability_jacobian}],
                      options={"maxiter": max_iter, "ftol": 1e-6})
    start_loss = loss(theta0)[0]
    # SLSQP may end a hair outside the feasible set; within margin/2 the projection restores it
    if np.all(np.isfinite(result.x)) and np.all(stability(result.x) >= -0.5 * margin) and result.fun <= start_loss:
        return result.x, float(result.fun), int(result.nit), result.status != 9  # 9: iteration limit
    return theta0, float(start_loss), int(result.nit), False
