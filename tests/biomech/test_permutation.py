"""Permutation p-values: agreement with the R package within Monte-Carlo error, with an
independent brute-force permutation loop, and block permutation."""

import math

import numpy as np
import pytest

from studio.biomech import fasano_franceschini
from studio.biomech.ff import _permuted_labels
from biomech_helpers import numpy_reference


@pytest.mark.parametrize("case", ["2d_shift", "3d_permutation"])
def test_p_value_agrees_with_r_within_monte_carlo_error(r_cases, case):
    a, b, row = r_cases[case]
    r_p, r_b = float(row["p_value"]), int(row["n_permute"])
    ours = fasano_franceschini(a, b, permutations=4000, seed=11)
    assert ours.p_value_conservative >= ours.p_value
    p = 0.5 * (ours.p_value + r_p)
    se = math.sqrt(p * (1 - p) * (1 / 4000 + 1 / r_b))
    assert abs(ours.p_value - r_p) < 4.5 * se


@pytest.mark.parametrize("convention", ["r", "thesis"])
def test_p_value_equals_brute_force_permutation(convention):
    rng = np.random.default_rng(4)
    a = np.round(rng.normal(size=(25, 3)), 1)
    b = np.round(rng.normal(0.3, 1, size=(20, 3)), 1)
    res = fasano_franceschini(a, b, permutations=200, seed=9, convention=convention)
    # Same generator, same relabellings, statistics from the definition.
    gen = np.random.default_rng(9)
    labels = _permuted_labels(gen, len(a), len(b), 200, None)
    pooled = np.vstack([a, b])
    observed = sum(numpy_reference(a, b, convention))
    d = np.array([sum(numpy_reference(pooled[lab], pooled[~lab], convention)) for lab in labels])
    greater = int(np.sum(d > observed + 1e-12))
    equal = int(np.sum(np.abs(d - observed) <= 1e-12))
    assert (res.n_greater, res.n_equal) == (greater, equal)
    assert res.p_value == pytest.approx((greater + (1 + equal) * gen.random()) / 201)


def test_seeded_p_values_are_reproducible():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(80, 3)), rng.normal(size=(70, 3))
    p1 = fasano_franceschini(a, b, permutations=100, seed=3).p_value
    assert p1 == fasano_franceschini(a, b, permutations=100, seed=3).p_value
    assert fasano_franceschini(a, b).p_value is None


def test_null_p_values_are_uniform_ish():
    rng = np.random.default_rng(8)
    ps = [fasano_franceschini(rng.normal(size=(30, 2)), rng.normal(size=(30, 2)),
                              permutations=99, seed=k).p_value for k in range(60)]
    assert 0.3 < np.mean(ps) < 0.7
    assert np.mean(np.array(ps) < 0.05) < 0.2


def test_block_labels_keep_blocks_together():
    rng = np.random.default_rng(1)
    blocks_a = np.repeat([0, 1, 2], 4)
    blocks_b = np.repeat([0, 1], 5)
    labels = _permuted_labels(rng, 12, 10, 50, (blocks_a, blocks_b))
    block_of = np.concatenate([blocks_a, blocks_b + 3])
    for lab in labels:
        for k in range(5):
            assert len(set(lab[block_of == k])) == 1
        assert len(np.unique(block_of[lab])) == 3


def test_block_permutation_respects_correlated_trials():
    """Trials with their own random offsets, same distribution in both conditions: frames are
    not independent, so frame permutation is anti-conservative while trial blocks are not."""
    rng = np.random.default_rng(12)

    def condition():
        return np.vstack([rng.normal(rng.normal(0, 1, 3), 0.2, size=(40, 3)) for _ in range(4)])

    a, b = condition(), condition()
    blocks = (np.repeat(np.arange(4), 40), np.repeat(np.arange(4), 40))
    frame = fasano_franceschini(a, b, permutations=200, seed=1)
    block = fasano_franceschini(a, b, permutations=200, seed=1, blocks=blocks)
    assert frame.p_value < 0.01
    assert block.p_value > 0.05 and block.block_permutation
