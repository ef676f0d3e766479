"""Energy distance against scipy (1-D), and the wrappers' agreement with scipy."""

import numpy as np
import pytest
from scipy import stats as sps

from studio.biomech import stats


def test_energy_statistic_is_scipy_energy_distance_squared_in_1d():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=40), rng.normal(0.4, 1.3, size=55)
    res = stats.energy_test(a, b, permutations=0)
    assert res.statistic == pytest.approx(sps.energy_distance(a, b) ** 2, rel=1e-12)


def test_energy_test_detects_shift_in_3d():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(60, 3))
    assert stats.energy_test(a, rng.normal(0.8, 1, size=(60, 3)), seed=0).p_value < 0.01
    assert stats.energy_test(a, rng.normal(size=(60, 3)), permutations=199, seed=0).p_value > 0.01


def test_univariate_wrappers_match_scipy():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=30), rng.normal(0.3, 2, size=25)
    assert stats.welch_t(a, b).p_value == pytest.approx(sps.ttest_ind(a, b, equal_var=False).pvalue)
    assert stats.student_t(a, b).statistic == pytest.approx(sps.ttest_ind(a, b).statistic)
    assert stats.cramer_von_mises(a, b).p_value == pytest.approx(
        sps.cramervonmises_2samp(a, b).pvalue)
    with pytest.raises(ValueError, match="a: needs at least 2 finite values"):
        stats.ks_2samp([1.0], b)
