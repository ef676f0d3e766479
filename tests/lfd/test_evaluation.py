import numpy as np
import pytest
from scipy import stats

import lfd


def test_leave_one_out_error_is_the_noise_level():
    rng = np.random.default_rng(0)
    sigma = 0.05
    datasets, labels = [], []
    for label, phase in (("slow", 0.0), ("fast", 0.5)):
        for _ in range(3):
            x = np.linspace(-2, 2, 200)
            y = np.sin(x + phase) + sigma * rng.standard_normal(x.size)
            datasets.append(np.c_[x, np.full_like(x, phase), y])
            labels.append(label)
    result = lfd.leave_one_out(datasets, [0, 1], [2], 10, labels=labels, seed=1)
    assert [f.left_out for f in result.folds] == list(range(6))
    # MAE of Gaussian noise is sigma * sqrt(2 / pi); model error adds a little
    expected = sigma * np.sqrt(2 / np.pi)
    for label, mae in result.by_label().items():
        assert expected * 0.8 < mae[0] < expected * 1.6, label
    np.testing.assert_allclose(result.mean, np.mean([f.mae for f in result.folds], axis=0))


def test_variance_statistics():
    covs = np.array([[[1.0, 0.2], [0.2, 4.0]], [[3.0, 0.0], [0.0, 2.0]], [[2.0, 0.1], [0.1, 9.0]]])
    stats = lfd.variance_statistics(covs)
    np.testing.assert_allclose(stats.mean, [2.0, 5.0])
    np.testing.assert_allclose(stats.max, [3.0, 9.0])
    np.testing.assert_allclose(stats.min, [1.0, 2.0])


def test_student_and_welch_t_tests_match_the_formulas():
    a = np.array([273.4, 151.5, 170.5, 258.9])  # thesis Table 6.1, RMKT means
    b = np.array([223.1, 686.8, 596.8, 489.1])  # TMKT means
    na, nb = a.size, b.size
    va, vb = a.var(ddof=1), b.var(ddof=1)
    pooled = ((na - 1) * va + (nb - 1) * vb) / (na + nb - 2)
    student = lfd.t_test(a, b)
    assert student.statistic == pytest.approx((a.mean() - b.mean()) / np.sqrt(pooled * (1 / na + 1 / nb)))
    welch = lfd.t_test(a, b, equal_var=False)
    assert welch.statistic == pytest.approx((a.mean() - b.mean()) / np.sqrt(va / na + vb / nb))
    assert 0 < student.p_value < 1 and welch.p_value > student.p_value
    # two-sided p from the t distribution: na + nb - 2 degrees of freedom, or Welch-Satterthwaite's
    assert student.p_value == pytest.approx(2 * stats.t.sf(abs(student.statistic), na + nb - 2))
    df = (va / na + vb / nb) ** 2 / ((va / na) ** 2 / (na - 1) + (vb / nb) ** 2 / (nb - 1))
    assert welch.p_value == pytest.approx(2 * stats.t.sf(abs(welch.statistic), df))


def test_force_comparison():
    demonstrated = np.array([0.0, 1.0, 2.0, 3.0])
    reproduced = np.array([0.5, 1.0, 1.0, 4.0])
    result = lfd.force_comparison(reproduced, demonstrated)
    assert result.mae == pytest.approx(2.5 / 4)
    assert result.max_abs_error == pytest.approx(1.0)
    assert result.correlation == pytest.approx(np.corrcoef(reproduced, demonstrated)[0, 1])
    with pytest.raises(lfd.LfdInputError):
        lfd.force_comparison(reproduced, demonstrated[:3])
