import warnings

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from sklearn.mixture import GaussianMixture as SklearnMixture

import lfd


def trajectory_data(rng, n=3000):
    t = np.linspace(0, 4 * np.pi, n)
    return np.c_[np.sin(t), np.cos(0.5 * t), t / 10] * 100.0 + rng.standard_normal((n, 3))


def blob_data(rng, k=6, n_per=400):
    centres = rng.uniform(-20, 20, (k, 3))
    return np.vstack([c + rng.standard_normal((n_per, 3)) @ rng.standard_normal((3, 3)) for c in centres])


def test_score_samples_match_scipy(random_mixture):
    rng = np.random.default_rng(0)
    mixture = random_mixture(rng, 4, 3)
    X = rng.standard_normal((50, 3)) * 3
    expected = logsumexp([np.log(p) + multivariate_normal(m, c).logpdf(X)
                          for p, m, c in zip(mixture.priors, mixture.means, mixture.covariances)], axis=0)
    np.testing.assert_allclose(mixture.score_samples(X), expected, rtol=1e-12)
    np.testing.assert_allclose(mixture.responsibilities(X).sum(axis=1), 1.0, rtol=1e-12)


@pytest.mark.parametrize("make_data, k", [(trajectory_data, 12), (blob_data, 6)])
def test_fit_reaches_sklearn_log_likelihood(make_data, k):
    rng = np.random.default_rng(1)
    X = make_data(rng)
    ours = lfd.fit_gmm(X, k).log_likelihood(X)
    reference = SklearnMixture(k, reg_covar=1e-4, tol=1e-6, max_iter=500, random_state=0).fit(X).score(X)
    assert ours >= reference - 0.01 * abs(reference)  # as good as scikit-learn, or better


def test_fit_is_seeded_and_respects_iteration_limits():
    rng = np.random.default_rng(2)
    X = trajectory_data(rng, 1000)
    fitted = lfd.GMMEstimator(5, seed=3).fit(X)
    a, report = fitted.model_, fitted.report_
    b = lfd.fit_gmm(X, 5, seed=3)
    np.testing.assert_array_equal(a.means, b.means)
    assert 5 <= report.n_iter <= 100
    with pytest.warns(lfd.ConvergenceWarning, match="max_iter=7"):
        capped = lfd.GMMEstimator(5, max_iter=7, min_iter=7, tol=0.0).fit(X).report_
    assert capped.n_iter == 7 and not capped.converged


def test_regularisation_floors_covariances():
    X = np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 50, axis=0)  # two points, zero spread
    mixture = lfd.fit_gmm(X, 2, reg=1e-3)
    eigenvalues = np.linalg.eigvalsh(mixture.covariances)
    assert np.all(eigenvalues >= 1e-3 * (1 - 1e-9))


def test_bic_sweep_finds_the_number_of_blobs():
    rng = np.random.default_rng(4)
    centres = np.array([[0, 0], [10, 0], [0, 10], [10, 10]], dtype=float)
    X = np.vstack([c + rng.standard_normal((300, 2)) for c in centres])
    best, rows = lfd.select_n_components(X, range(1, 8), progress=False)
    assert best.n_components == 4
    assert [r.n_components for r in rows] == list(range(1, 8))
    n = X.shape[0]
    row = rows[3]
    assert row.bic == pytest.approx(-2 * row.log_likelihood * n + best.n_parameters * np.log(n))


@pytest.mark.parametrize("kwargs, field", [
    ({"X": np.ones(5), "n_components": 1}, "X"),
    ({"X": np.full((5, 2), np.nan), "n_components": 1}, "X"),
    ({"X": np.ones((5, 2)), "n_components": 0}, "n_components"),
    ({"X": np.ones((2, 2)), "n_components": 3}, "X"),
    ({"X": np.ones((5, 2)), "n_components": 1, "reg": 0.0}, "reg"),
    ({"X": np.ones((5, 2)), "n_components": 1, "min_iter": 9, "max_iter": 3}, "min_iter"),
])
def test_fit_rejects_bad_arguments(kwargs, field):
    with pytest.raises(lfd.LfdInputError, match=field):
        lfd.fit_gmm(**kwargs)


def test_mixture_rejects_invalid_parameters():
    good = dict(priors=[0.5, 0.5], means=[[0.0], [1.0]], covariances=[[[1.0]], [[1.0]]])
    lfd.GaussianMixture(**good)
    with pytest.raises(ValueError, match="priors"):
        lfd.GaussianMixture(**{**good, "priors": [0.7, 0.7]})
    with pytest.raises(ValueError, match=r"covariances\[1\]: must be positive definite"):
        lfd.GaussianMixture(**{**good, "covariances": [[[1.0]], [[-1.0]]]})
    with pytest.raises(ValueError, match="means"):
        lfd.GaussianMixture(**{**good, "means": [[0.0, 1.0]]})


def test_min_iter_and_tol_decide_when_em_stops():
    X = trajectory_data(np.random.default_rng(5), 600)
    # a gain can never reach tol=1e9, so EM stops at the first iteration it is allowed to
    for min_iter in (5, 8):
        report = lfd.GMMEstimator(4, tol=1e9, min_iter=min_iter).fit(X).report_
        assert report.n_iter == min_iter and report.converged
    # each extra iteration cannot lower the log-likelihood (EM's monotonicity), so tol=0 runs to max_iter
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lfd.ConvergenceWarning)  # tol=0: stopping at max_iter is the point
        lls = [lfd.GMMEstimator(4, tol=0.0, min_iter=n, max_iter=n).fit(X).report_.log_likelihood for n in (5, 10, 20)]
    assert lls[0] <= lls[1] + 1e-9 <= lls[2] + 2e-9


def test_log_domain_e_step_survives_points_far_from_every_tight_cluster():
    rng = np.random.default_rng(6)
    clusters = np.vstack([rng.normal(0.0, 1e-3, (200, 2)), rng.normal(1.0, 1e-3, (200, 2))])
    far = np.array([[0.5, -0.5], [30.0, -40.0]])
    mixture = lfd.fit_gmm(clusters, 2, reg=1e-10)
    # hundreds of SDs from both clusters: every density underflows to 0 in the linear domain
    assert all(multivariate_normal(m, c).pdf(far).max() == 0.0 for m, c in zip(mixture.means, mixture.covariances))
    expected = logsumexp([np.log(p) + multivariate_normal(m, c).logpdf(far)
                          for p, m, c in zip(mixture.priors, mixture.means, mixture.covariances)], axis=0)
    np.testing.assert_allclose(mixture.score_samples(far), expected, rtol=1e-10)
    np.testing.assert_allclose(mixture.responsibilities(far).sum(axis=1), 1.0)
    # EM itself, with those points in the data, stays finite and as good as scikit-learn
    X = np.vstack([clusters, far])
    ours = lfd.fit_gmm(X, 3, reg=1e-10)
    assert np.all(np.isfinite(ours.means)) and np.all(np.isfinite(ours.score_samples(X)))
    reference = SklearnMixture(3, reg_covar=1e-10, tol=1e-8, max_iter=500, random_state=0).fit(X).score(X)
    assert ours.log_likelihood(X) >= reference - 0.01 * abs(reference)


def test_aic_row_and_progress_bar(capsys):
    rng = np.random.default_rng(7)
    X = np.vstack([c + rng.standard_normal((200, 2)) for c in ([0, 0], [8, 8])])
    best, rows = lfd.select_n_components(X, [1, 2, 3], criterion="aic", progress=True)
    assert best.n_components == 2
    n_parameters = {1: 5, 2: 11, 3: 17}  # (K-1) + K*2 + K*3
    for row in rows:
        assert row.aic == pytest.approx(-2 * row.log_likelihood * X.shape[0] + 2 * n_parameters[row.n_components])
    assert "GMM AIC sweep" in capsys.readouterr().err
    with pytest.raises(lfd.LfdInputError, match="criterion"):
        lfd.select_n_components(X, [1], criterion="dic")


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_fit_rejects_bad_seeds(seed):
    with pytest.raises(lfd.LfdInputError, match="seed"):
        lfd.fit_gmm(np.random.default_rng(0).standard_normal((20, 2)), 2, seed=seed)


def test_em_stopped_at_max_iter_warns_and_says_so_in_the_report():
    X = trajectory_data(np.random.default_rng(8), 800)
    with pytest.warns(lfd.ConvergenceWarning, match=r"EM: stopped at max_iter=3 .*tol 1e-09"):
        mixture = lfd.fit_gmm(X, 6, tol=1e-9, min_iter=1, max_iter=3)
    assert isinstance(mixture, lfd.GaussianMixture)  # the return type never depends on how the fit went
    with warnings.catch_warnings():
        warnings.simplefilter("error", lfd.ConvergenceWarning)  # a converged fit is silent
        fitted = lfd.GMMEstimator(2, max_iter=500).fit(X)
    assert fitted.report_.converged and fitted.report_.n_iter < 500


def test_the_three_estimators_share_one_shape():
    rng = np.random.default_rng(9)
    X = rng.normal(size=(200, 2))
    F = -40.0 * X + rng.normal(0, 0.1, X.shape)
    t = np.linspace(0, 2, 100)
    reach = [np.outer(1 - lfd.synthetic.minimum_jerk(t / 2), start) for start in ([0.3, 0.1], [0.1, -0.3], [-0.2, 0.2])]
    fits = [(lfd.GMMEstimator(2), (X,), {}, lfd.GaussianMixture),
            (lfd.ImpedanceEstimator(2), (), dict(assisted=(X, F), unassisted=(X, 0.5 * F), goal=[0, 0]), lfd.ImpedanceModel),
            (lfd.SEDSEstimator(2), ([x for x in reach], [np.gradient(x, t, axis=0) for x in reach]), {}, lfd.SEDS)]
    for estimator, args, kwargs, kind in fits:
        assert not hasattr(estimator, "model_")  # learnt attributes exist only after fit
        assert estimator.fit(*args, **kwargs) is estimator
        assert isinstance(estimator.model_, kind) and isinstance(estimator.report_, lfd.FitReport)
        assert estimator.report_.n_iter >= 1
    impedance = fits[1][0].model_
    np.testing.assert_allclose(impedance.stiffness, 20.0, rtol=0.02)  # K_A - K_NA = 40 - 20 N/m on each axis
