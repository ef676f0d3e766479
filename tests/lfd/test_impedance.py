import numpy as np
import pytest
from scipy.stats import multivariate_normal

import lfd

GOAL = np.array([0.6, 0.5, 0.4])
CENTRES = np.array([[0.0, 0.0, 0.0], [0.2, 0.1, 0.05], [0.35, 0.3, 0.1]])  # m, well apart
THERAPIST = np.array([[200.0, 150.0, 80.0], [400.0, 250.0, 120.0], [100.0, 600.0, 300.0]])  # N/m
ENVIRONMENT = np.array([50.0, 80.0, 30.0])  # task + patient springs, N/m


def spring_data(rng, stiffness_per_region, n_per=400, noise_n=0.05):
    X = np.vstack([c + 0.01 * rng.standard_normal((n_per, 3)) for c in CENTRES])
    region = np.repeat(np.arange(len(CENTRES)), n_per)
    F = stiffness_per_region[region] * (GOAL - X) + noise_n * rng.standard_normal(X.shape)
    return X, F


def test_recovers_piecewise_therapist_stiffness():
    rng = np.random.default_rng(0)
    assisted = spring_data(rng, ENVIRONMENT + THERAPIST)
    unassisted = spring_data(rng, np.tile(ENVIRONMENT, (3, 1)))
    mixture = lfd.fit_gmm(np.vstack([assisted[0], unassisted[0]]), 3)
    model = lfd.ImpedanceModel.fit(mixture, GOAL, assisted=assisted, unassisted=unassisted)
    order = [int(np.argmin(np.linalg.norm(mixture.means - c, axis=1))) for c in CENTRES]
    assert sorted(order) == [0, 1, 2]
    np.testing.assert_allclose(model.stiffness[order], THERAPIST, rtol=0.05)
    np.testing.assert_allclose(model.unassisted_stiffness[order], np.tile(ENVIRONMENT, (3, 1)), rtol=0.05)
    # reproduction inside a region is that region's therapist spring (eq. 5.6)
    x = CENTRES[1] + 0.002
    np.testing.assert_allclose(model.force(x), THERAPIST[1] * (GOAL - x), rtol=0.05)


def test_force_is_the_weighted_spring_mixture():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((300, 3))
    mixture = lfd.fit_gmm(X, 4)
    F = rng.standard_normal((300, 3))
    model = lfd.ImpedanceModel.fit(mixture, np.zeros(3), assisted=(X, F), unassisted=(X, 0.5 * F))
    x = np.array([0.3, -0.2, 0.1])
    dens = np.array([p * multivariate_normal(m, c).pdf(x)
                     for p, m, c in zip(mixture.priors, mixture.means, mixture.covariances)])
    w = dens / dens.sum()
    np.testing.assert_allclose(model.force(x), (w @ model.stiffness) * (0 - x), rtol=1e-10)
    np.testing.assert_allclose(model.stiffness, model.assisted_stiffness - model.unassisted_stiffness)
    np.testing.assert_allclose(model.force(np.vstack([x, x])), np.vstack([model.force(x)] * 2))


def test_from_consecutive_demonstrations():
    rng = np.random.default_rng(2)
    goal = np.array([0.0, 0.3, 0.0])

    def drawer(stiffness, label):
        t = np.linspace(0, 2, 400)
        y = 0.3 * (1 - np.exp(-2 * t)) + 0.001 * rng.standard_normal(t.size)
        pos = np.c_[0.02 * np.sin(t), y, 0.01 * np.cos(t)]
        return lfd.Demonstration.from_arrays(t, {"x": pos, "f": stiffness * (goal - pos)}, label=label)

    diff = lfd.consecutive([drawer(300.0, "a") for _ in range(3)], [drawer(100.0, "n") for _ in range(3)],
                           position="x", force="f", n_samples=100)
    assert diff.assisted[0].shape == (300, 3) and diff.positions.shape == (600, 3)
    np.testing.assert_allclose(diff.goal, [0.02 * np.sin(2), 0.3 * (1 - np.exp(-4)), 0.01 * np.cos(2)], atol=2e-3)
    model = lfd.ImpedanceModel.fit(lfd.fit_gmm(diff.positions, 3), diff.goal,
                                   assisted=diff.assisted, unassisted=diff.unassisted)
    assert model.stiffness.shape == (3, 3)


def test_rejects_mismatched_data():
    mixture = lfd.GaussianMixture([1.0], [[0.0, 0.0, 0.0]], [np.eye(3)])
    X = np.ones((10, 3))
    with pytest.raises(lfd.LfdInputError, match="goal"):
        lfd.ImpedanceModel.fit(mixture, [0.0, 0.0], assisted=(X, X), unassisted=(X, X))
    with pytest.raises(lfd.LfdInputError, match="assisted.F"):
        lfd.ImpedanceModel.fit(mixture, np.zeros(3), assisted=(X, np.ones((10, 2))), unassisted=(X, X))
    with pytest.raises(lfd.LfdInputError, match="unassisted"):
        lfd.ImpedanceModel.fit(mixture, np.zeros(3), assisted=(X, X), unassisted=X)


def test_assisted_force_is_the_therapist_plus_the_unassisted_spring():
    rng = np.random.default_rng(3)
    assisted = spring_data(rng, ENVIRONMENT + THERAPIST)
    unassisted = spring_data(rng, np.tile(ENVIRONMENT, (3, 1)))
    mixture = lfd.fit_gmm(np.vstack([assisted[0], unassisted[0]]), 3)
    model = lfd.ImpedanceModel.fit(mixture, GOAL, assisted=assisted, unassisted=unassisted)
    x = assisted[0][::50]
    w = model.weights(x)
    np.testing.assert_allclose(model.assisted_force(x), model.force(x) + (w @ model.unassisted_stiffness) * (GOAL - x),
                               rtol=1e-10)
    # within a region the net model force is that region's assisted spring (the sensed force, eq. 5.4)
    np.testing.assert_allclose(model.assisted_force(CENTRES[2]), (ENVIRONMENT + THERAPIST[2]) * (GOAL - CENTRES[2]),
                               rtol=0.05)


def test_constructor_validates_shapes_values_and_k_t():
    mixture = lfd.GaussianMixture([0.5, 0.5], [[0.0, 0.0], [1.0, 1.0]], [np.eye(2), np.eye(2)])
    k_a, k_na = np.full((2, 2), 300.0), np.full((2, 2), 100.0)
    model = lfd.ImpedanceModel(mixture, [0.5, 0.5], k_a - k_na, k_a, k_na)
    assert not model.stiffness.flags.writeable and not model.goal.flags.writeable  # immutable description
    with pytest.raises(lfd.LfdInputError, match=r"stiffness: must have shape \(2, 2\)"):
        lfd.ImpedanceModel(mixture, [0.5, 0.5], np.ones(2), k_a, k_na)
    with pytest.raises(lfd.LfdInputError, match="assisted_stiffness: must be finite"):
        lfd.ImpedanceModel(mixture, [0.5, 0.5], k_a - k_na, np.full((2, 2), np.nan), k_na)
    with pytest.raises(lfd.LfdInputError, match="K_T = K_A - K_NA"):
        lfd.ImpedanceModel(mixture, [0.5, 0.5], k_a, k_a, k_na)
    with pytest.raises(lfd.LfdInputError, match="x: must have 2 columns"):
        model.force(np.zeros(3))
