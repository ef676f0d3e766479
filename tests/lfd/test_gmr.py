import numpy as np
import pytest
from gmr import GMM

import lfd


@pytest.mark.parametrize("seed, k, d, inputs", [(0, 12, 3, [0, 1]), (1, 5, 4, [2]), (2, 3, 5, [0, 3, 4]),
                                                (3, 1, 2, [1])])
def test_matches_the_gmr_package(seed, k, d, inputs, random_mixture):
    rng = np.random.default_rng(seed)
    mixture = random_mixture(rng, k, d)
    outputs = [i for i in range(d) if i not in inputs]  # the gmr package orders outputs ascending
    ours = lfd.GMR(mixture, inputs, outputs)
    reference = GMM(k, priors=mixture.priors, means=mixture.means, covariances=mixture.covariances)
    queries = rng.standard_normal((20, len(inputs))) * 3
    batch_mean, batch_cov = ours.predict(queries)
    for x, mean_b, cov_b in zip(queries, batch_mean, batch_cov):
        expected = reference.condition(inputs, x).to_mvn()
        mean, cov = ours.predict(x)
        np.testing.assert_allclose(mean, expected.mean, rtol=0, atol=1e-10)
        np.testing.assert_allclose(cov, expected.covariance, rtol=0, atol=1e-10)
        np.testing.assert_allclose(mean_b, mean, rtol=0, atol=1e-14)
        np.testing.assert_allclose(cov_b, cov, rtol=0, atol=1e-14)
    np.testing.assert_allclose(batch_mean, reference.predict(inputs, queries), rtol=0, atol=1e-10)


def test_single_gaussian_is_exact_conditioning():
    cov = np.array([[2.0, 0.6], [0.6, 1.0]])
    gmr = lfd.GMR(lfd.GaussianMixture([1.0], [[1.0, -1.0]], [cov]), [0], [1])
    mean, var = gmr.predict(np.array([3.0]))
    assert mean[0] == pytest.approx(-1.0 + 0.6 / 2.0 * 2.0)
    assert var[0, 0] == pytest.approx(1.0 - 0.6 ** 2 / 2.0)


def test_far_from_the_data_is_finite_and_follows_the_nearest_component(random_mixture):
    rng = np.random.default_rng(5)
    mixture = random_mixture(rng, 6, 3)
    gmr = lfd.GMR(mixture, [0, 1], [2])
    for x in ([1e6, -1e6], [1e12, 3.0], [-1e150, 1e150]):
        mean, cov = gmr.predict(np.array(x))
        assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))
        assert cov[0, 0] >= 0
    weights = gmr.weights([1e6, 0.0])
    assert np.isclose(weights.max(), 1.0) and np.isclose(weights.sum(), 1.0)


def test_predict_into_writes_the_same_result(random_mixture):
    rng = np.random.default_rng(6)
    gmr = lfd.GMR(random_mixture(rng, 4, 3), [0], [1, 2])
    x = np.array([0.4])
    mean, cov = np.empty(2), np.empty((2, 2))
    gmr.predict_into(x, mean, cov)
    expected = gmr.predict(x)
    np.testing.assert_array_equal(mean, expected[0])
    np.testing.assert_array_equal(cov, expected[1])


def test_rejects_bad_queries_and_index_sets(random_mixture):
    rng = np.random.default_rng(7)
    mixture = random_mixture(rng, 2, 3)
    gmr = lfd.GMR(mixture, [0, 1], [2])
    with pytest.raises(lfd.LfdInputError, match="shape"):
        gmr.predict(np.zeros(3))
    with pytest.raises(lfd.LfdInputError, match="finite"):
        gmr.predict(np.array([np.nan, 0.0]))
    with pytest.raises(lfd.LfdInputError, match=r"x\[1\]"):
        gmr.predict(np.array([[0.0, 0.0], [np.inf, 0.0]]))
    with pytest.raises(lfd.LfdInputError, match="disjoint"):
        lfd.GMR(mixture, [0, 1], [1])
    with pytest.raises(lfd.LfdInputError, match="outputs"):
        lfd.GMR(mixture, [0], [5])


def test_output_and_input_order_is_respected(random_mixture):
    mixture = random_mixture(np.random.default_rng(8), 5, 4)
    x = np.array([0.2, -0.7])
    mean, cov = lfd.GMR(mixture, [0, 3], [1, 2]).predict(x)
    swapped_mean, swapped_cov = lfd.GMR(mixture, [3, 0], [2, 1]).predict(x[::-1])
    np.testing.assert_allclose(swapped_mean, mean[::-1], atol=1e-13)
    np.testing.assert_allclose(swapped_cov, cov[::-1, ::-1], atol=1e-13)
