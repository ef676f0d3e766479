"""Learning a therapist's impedance (stiffness) from consecutive demonstrations (thesis ch. 5).

Forces on the robot are modelled as springs linearised about the goal point x_f (eq. 5.4). With
activation weights w_i(x) of a GMM over positions (eq. 5.3), a weighted least-squares fit per
component and per axis gives the assisted stiffness K_A (therapist + patient + task) and the
unassisted K_NA (patient + task); the therapist's stiffness is K_T = K_A - K_NA (eq. 5.5) and the
reproduced therapist force is f_T(x) = sum_i w_i(x) K_T,i * (x_f - x), per axis (eq. 5.6,
appendix D.2). Units: positions in m, forces in N, stiffness in N/m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd.errors import LfdInputError, finite_array
from lfd.gmm import GaussianMixture, as_data_matrix


def _pair(data, name: str, d: int) -> tuple[np.ndarray, np.ndarray]:
    try:
        X, F = data
    except (TypeError, ValueError):
        raise LfdInputError(f"{name}: must be a pair (positions X, forces F)") from None
    X = as_data_matrix(X, f"{name}.X", d)
    F = as_data_matrix(F, f"{name}.F", d)
    if X.shape[0] != F.shape[0]:
        raise LfdInputError(f"{name}: X and F must have the same number of rows ({X.shape[0]} != {F.shape[0]})")
    return X, F


def weighted_stiffness(weights: np.ndarray, displacement: np.ndarray, force: np.ndarray) -> np.ndarray:
    """Per component i and axis j: K_ij = (sum_n w_in X_nj F_nj) / (sum_n w_in X_nj^2), (K, D).

    The scalar weighted least-squares solution (X^T W_i X)^-1 X^T W_i F of appendix D.2.
    """
    numerator = weights.T @ (displacement * force)
    denominator = weights.T @ (displacement * displacement)
    if np.any(denominator <= 0):
        i, j = np.argwhere(denominator <= 0)[0]
        raise LfdInputError(f"stiffness[{i}][{j}]: no weighted displacement from the goal to fit against")
    return numerator / denominator


@dataclass(frozen=True, eq=False)
class ImpedanceModel:
    """Learnt therapist stiffness per Gaussian component and axis (immutable).

    mixture is the GMM over positions (D = position width), goal (D,) the task goal x_f in m,
    stiffness (K, D) the therapist's K_T in N/m, and assisted_stiffness / unassisted_stiffness
    K_A, K_NA (K, D). Constructing one checks every shape and that all numbers are finite, and
    that K_T = K_A - K_NA.
    """

    mixture: GaussianMixture
    goal: np.ndarray
    stiffness: np.ndarray
    assisted_stiffness: np.ndarray
    unassisted_stiffness: np.ndarray

    def __post_init__(self):
        if not isinstance(self.mixture, GaussianMixture):
            raise LfdInputError("mixture: must be an lfd.GaussianMixture")
        k, d = self.mixture.n_components, self.mixture.n_features
        object.__setattr__(self, "goal", finite_array(self.goal, "goal", (d,)))
        for name in ("stiffness", "assisted_stiffness", "unassisted_stiffness"):
            object.__setattr__(self, name, finite_array(getattr(self, name), name, (k, d)))
        expected = self.assisted_stiffness - self.unassisted_stiffness
        scale = max(1.0, float(np.abs(self.assisted_stiffness).max()), float(np.abs(self.unassisted_stiffness).max()))
        if not np.allclose(self.stiffness, expected, rtol=0, atol=1e-9 * scale):
            raise LfdInputError("stiffness: must equal assisted_stiffness - unassisted_stiffness (K_T = K_A - K_NA)")

    @classmethod
    def from_dict(cls, mixture: GaussianMixture, document) -> "ImpedanceModel":
        """Rebuild from `to_dict()` output and its position mixture; errors name the field."""
        if not isinstance(document, dict):
            raise LfdInputError("must be an object with goal, stiffness, assisted_stiffness, unassisted_stiffness")
        fields = ("goal", "stiffness", "assisted_stiffness", "unassisted_stiffness")
        for name in fields:
            if name not in document:
                raise LfdInputError(f"{name}: is missing")
        return cls(mixture, *(document[name] for name in fields))

    @classmethod
    def fit(cls, mixture: GaussianMixture, goal, *, assisted, unassisted) -> "ImpedanceModel":
        """WLS stiffness from assisted=(X_A, F_A) and unassisted=(X_NA, F_NA), positions (N, D) in m
        and sensed forces (N, D) in N; goal (D,) is usually the mean of the assisted endpoints."""
        if not isinstance(mixture, GaussianMixture):
            raise LfdInputError("mixture: must be an lfd.GaussianMixture")
        d = mixture.n_features
        goal = np.asarray(goal, dtype=np.float64)
        if goal.shape != (d,) or not np.all(np.isfinite(goal)):
            raise LfdInputError(f"goal: must be {d} finite numbers, got shape {goal.shape}")
        stiffness = {}
        for name, data in (("assisted", assisted), ("unassisted", unassisted)):
            X, F = _pair(data, name, d)
            stiffness[name] = weighted_stiffness(mixture.responsibilities(X), goal - X, F)
        k_a, k_na = stiffness["assisted"], stiffness["unassisted"]
        return cls(mixture, goal, k_a - k_na, k_a, k_na)

    def weights(self, x) -> np.ndarray:
        """Activation weights w_i for one position (D,) -> (K,) or positions (N, D) -> (N, K)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            return self.mixture.responsibilities(x[None])[0]
        return self.mixture.responsibilities(x)

    def force(self, x) -> np.ndarray:
        """Therapist force f_T at position x (D,) -> (D,), or for positions (N, D) -> (N, D), in N."""
        return self._spring_force(x, self.stiffness)

    def assisted_force(self, x) -> np.ndarray:
        """The modelled sensed force with the therapist, sum_i w_i K_A,i (x_f - x) = f_T + f_NA, in N:
        the net force the thesis compares with the assisted demonstrations (Fig. 5.8)."""
        return self._spring_force(x, self.assisted_stiffness)

    def _spring_force(self, x, stiffness: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        single = x.ndim == 1
        X = as_data_matrix(x[None] if single else x, "x", self.goal.shape[0])
        w = self.mixture.responsibilities(X)
        forces = (w @ stiffness) * (self.goal - X)
        return forces[0] if single else forces

    def to_dict(self) -> dict:
        return {"goal": self.goal.tolist(), "stiffness": self.stiffness.tolist(),
                "assisted_stiffness": self.assisted_stiffness.tolist(),
                "unassisted_stiffness": self.unassisted_stiffness.tolist()}


class ImpedanceEstimator:
    """Impedance learning, scikit-learn style: `fit(assisted=(X_A, F_A), unassisted=(X_NA, F_NA),
    goal=None)` fits the GMM over all the positions by EM (`GMMEstimator`), then the stiffness by
    weighted least squares (`ImpedanceModel.fit`), returns self and sets `model_` (the
    `ImpedanceModel`) and `report_` (the EM's `FitReport`). goal (D,) in m defaults to the last
    assisted position; with several demonstrations pass the mean of their endpoints
    (`lfd.consecutive` gives it as `.goal`)."""

    def __init__(self, n_components: int, *, reg: float = 1e-4, tol: float = 1e-4, max_iter: int = 100, seed: int = 0):
        self.n_components, self.reg, self.tol, self.max_iter, self.seed = n_components, reg, tol, max_iter, seed

    def fit(self, *, assisted, unassisted, goal=None) -> "ImpedanceEstimator":
        from lfd.gmm import GMMEstimator

        try:
            d = int(np.shape(assisted[0])[-1])
        except (TypeError, IndexError, KeyError):
            raise LfdInputError("assisted: must be a pair (positions X, forces F)") from None
        X_a, X_na = _pair(assisted, "assisted", d)[0], _pair(unassisted, "unassisted", d)[0]
        em = GMMEstimator(self.n_components, reg=self.reg, tol=self.tol, max_iter=self.max_iter,
                          seed=self.seed).fit(np.vstack([X_a, X_na]))
        self.model_ = ImpedanceModel.fit(em.model_, X_a[-1] if goal is None else goal, assisted=assisted,
                                         unassisted=unassisted)
        self.report_ = em.report_
        return self
