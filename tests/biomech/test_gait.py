"""Gait curves (ch. 4): clearance geometry, cycles, spline normalisation, summaries, SPM."""

import numpy as np
import pytest
from scipy import stats as sps

from studio.biomech import gait, stats
from biomech_synthetic import gait_markers


def test_toe_clearance_above_a_tilted_treadmill():
    normal = np.array([0.0, np.sin(0.1), np.cos(0.1)])
    u = np.array([1.0, 0, 0])
    v = np.cross(normal, u)
    markers = np.array([0 * u, 1.2 * u, 0.6 * v, 1.2 * u + 0.6 * v]) + [0, 0, 0.3]
    toe = markers[0] + np.outer([0.0, 0.05, 0.12], normal) + 0.4 * u
    np.testing.assert_allclose(gait.toe_clearance(toe, markers), [0.0, 0.05, 0.12], atol=1e-12)


def test_cycles_are_found_and_normalised():
    rng = np.random.default_rng(0)
    markers, rate = gait_markers(rng, cycles=8)
    tm = np.stack([markers["tm0"], markers["tm1"], markers["tm2"]], axis=1)
    clearance = gait.toe_clearance(markers["toe"], tm)
    cycles = gait.segment_cycles(clearance)
    assert len(cycles) in (7, 8)
    lengths = [b - a for a, b in cycles]
    assert np.allclose(lengths, 1.1 * rate, atol=3)
    curves = gait.normalize_cycles(clearance, cycles, 5000)
    assert curves.shape == (len(cycles), 5000)
    peaks = curves.argmax(axis=1) / 4999
    assert np.all(peaks < 0.45)  # swing first, as in Fig. 4.4


def test_spline_normalisation_is_exact_for_cubics():
    t = np.linspace(0, 1, 37)
    y = 2 * t ** 3 - t ** 2 + 0.5
    tt = np.linspace(0, 1, 5000)
    np.testing.assert_allclose(gait.normalize_cycle(y, 5000), 2 * tt ** 3 - tt ** 2 + 0.5,
                               atol=1e-12)


def test_max_clearance_table_in_millimetres():
    curves = np.zeros((3, 100))
    curves[:, 40] = [0.030, 0.034, 0.038]
    row, = gait.max_clearance_table({"imitation left": curves})
    assert row["mean_mm"] == pytest.approx(34.0) and row["sd_mm"] == pytest.approx(4.0)
    summary = gait.mean_sd(curves)
    assert summary.sd[40] == pytest.approx(0.004)


def test_per_index_ks_equals_scipy_loop():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(10, 50)), rng.normal(0.5, 1, size=(12, 50))
    res = stats.per_index_ks(a, b)
    for k in (0, 17, 49):
        ref = sps.ks_2samp(a[:, k], b[:, k])
        assert res.p_value[k] == pytest.approx(ref.pvalue)
        assert res.h[k] == int(ref.pvalue < 0.05)


def test_spm_detects_a_difference_in_part_of_the_cycle():
    rng = np.random.default_rng(2)
    x = np.linspace(0, 1, 101)
    bump = 0.03 * np.exp(-((x - 0.3) / 0.08) ** 2)

    def curves(n, amp):
        return amp * bump + 0.004 * np.cumsum(rng.standard_normal((n, 101)), axis=1) / 10

    a, b = curves(12, 1.0), curves(12, 0.0)
    rft = stats.spm_two_sample(a, b)
    perm = stats.spm_two_sample(a, b, permutations=200, seed=0)
    for r in (rft, perm):
        assert r.h[30] == 1 and r.h[90] == 0 and r.p_value < 0.05
    same = stats.spm_two_sample(curves(12, 1.0), curves(12, 1.0), permutations=200, seed=0)
    assert same.h.mean() < 0.2
    a3 = np.stack([a, a], axis=2)
    b3 = np.stack([b, b + 0.001 * rng.standard_normal(b.shape)], axis=2)
    t2 = stats.spm_two_sample(a3, b3, permutations=100, seed=0)
    assert t2.name == "SPM{T2}" and t2.h[30] == 1


def _smooth_curves(rng, n, q=101, components=None):
    from scipy.ndimage import gaussian_filter1d

    shape = (n, q) if components is None else (n, q, components)
    return gaussian_filter1d(rng.standard_normal(shape), 8, axis=1)


def test_batched_statistic_curves_equal_spm1d():
    import spm1d

    rng = np.random.default_rng(5)
    pooled2 = 0.1 + 0.01 * _smooth_curves(rng, 13)
    pooled3 = np.stack([pooled2, 0.5 * pooled2 + 0.01 * _smooth_curves(rng, 13)], axis=2)
    in_a = np.array([rng.permutation(13) < 6 for _ in range(4)])
    t = stats.two_sample_curves(pooled2, in_a)
    t2 = stats.two_sample_curves(pooled3, in_a)
    for k, lab in enumerate(in_a):
        np.testing.assert_allclose(t[k], spm1d.stats.ttest2(pooled2[lab], pooled2[~lab]).z,
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(t2[k], spm1d.stats.hotellings2(pooled3[lab], pooled3[~lab]).z,
                                   rtol=1e-8)


@pytest.mark.parametrize("components", [None, 2])
def test_spm_permutation_maxima_equal_a_spm1d_replay(components):
    """Independent brute force: the same seeded relabellings, each scored by spm1d itself."""
    import spm1d

    rng = np.random.default_rng(6)
    a, b = _smooth_curves(rng, 6, 40, components), _smooth_curves(rng, 7, 40, components)
    ours = stats.permutation_maxima(a, b, 30, seed=3)
    gen = np.random.default_rng(3)
    pooled = np.concatenate([a, b])
    ref = []
    for _ in range(30):
        perm = gen.permutation(13)
        x, y = pooled[perm[:6]], pooled[perm[6:]]
        z = spm1d.stats.ttest2(x, y).z if components is None else spm1d.stats.hotellings2(x, y).z
        ref.append(np.max(np.abs(z)) if components is None else np.max(z))
    np.testing.assert_allclose(ours, ref, rtol=1e-8)


def test_spm_permutation_p_value_equals_exhaustive_enumeration():
    """5 + 5 curves have 252 relabellings: the exact p-value, within Monte-Carlo error."""
    import itertools

    rng = np.random.default_rng(7)
    a, b = _smooth_curves(rng, 5, 50) + 0.4, _smooth_curves(rng, 5, 50)
    pooled = np.concatenate([a, b])
    in_a = np.array([np.isin(np.arange(10), c) for c in itertools.combinations(range(10), 5)])
    maxima = np.max(np.abs(stats.two_sample_curves(pooled, in_a)), axis=1)
    observed = np.max(np.abs(stats.two_sample_curves(pooled, in_a[:1])))  # (0..4) is a
    exact = np.mean(maxima >= observed - 1e-12)
    res = stats.spm_two_sample(a, b, permutations=3000, seed=1)
    se = np.sqrt(exact * (1 - exact) / 3000)
    assert abs(res.p_value - exact) < 4.5 * se + 1 / 3001


@pytest.mark.parametrize("components", [None, 2])
def test_spm_permutation_threshold_agrees_with_spm1d_parametric(components):
    """On smooth Gaussian curves random field theory is accurate: the permutation critical
    value must be close to spm1d's parametric one (and to spm1d's own non-parametric t)."""
    import spm1d

    rng = np.random.default_rng(8)
    a, b = _smooth_curves(rng, 15, components=components), _smooth_curves(rng, 15, components=components)
    perm = stats.spm_two_sample(a, b, permutations=2000, seed=0)
    rft = stats.spm_two_sample(a, b)
    assert rft.inference == "random field theory" and perm.inference.startswith("max-statistic")
    assert perm.critical == pytest.approx(rft.critical, rel=0.1)
    if components is None:
        np.random.seed(0)  # spm1d permutes with numpy's global generator: unseeded, its critical value moved with test order
        np_t = spm1d.stats.nonparam.ttest2(a, b).inference(0.05, two_tailed=True, iterations=2000)
        assert perm.critical == pytest.approx(np_t.zstar, rel=0.05)


def test_flat_signals_are_refused_with_a_short_message():
    rng = np.random.default_rng(9)
    with pytest.raises(ValueError, match=r"clearance: the toe rises only .* mm"):
        gait.segment_cycles(0.02 + 1e-4 * rng.standard_normal(500))
    a, b = rng.normal(size=(5, 30)), rng.normal(size=(6, 30))
    a[:, 3] = b[:, 3] = 1.0
    with pytest.raises(ValueError, match=r"zero variance at 1 of 30 nodes \(first at index 3\)"):
        stats.spm_two_sample(a, b)
