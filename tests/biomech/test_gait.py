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
