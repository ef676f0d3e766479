import numpy as np
import pytest

import lfd


def _random_mixture(rng, k, d):
    a = rng.standard_normal((k, d, d))
    covariances = a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(d)
    priors = rng.random(k) + 0.1
    return lfd.GaussianMixture(priors / priors.sum(), 3 * rng.standard_normal((k, d)), covariances)


@pytest.fixture
def random_mixture():
    """make(rng, K, D) -> a random, well-conditioned GaussianMixture."""
    return _random_mixture
