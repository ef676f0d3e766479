"""SEDS learns the textbook demonstrations (issue 15, item 7): LASA-like drawings and minimum-jerk
reaches, all starting at rest and ending at rest at one point. Every random start arrives (the
Lyapunov bound, with the margin a rate, says when), and the reproduction error is reported."""
import json
import warnings

import numpy as np
import pytest

import lfd
from lfd.synthetic import LASA_LIKE_SHAPES, lasa_like, minimum_jerk_reaches


def quiet_fit(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", lfd.ConvergenceWarning)  # a fit short of SLSQP's tolerance is still stable
        return lfd.fit_seds(*args, **kwargs)


@pytest.mark.slow
@pytest.mark.parametrize("shape", LASA_LIKE_SHAPES)
def test_lasa_like_shapes_are_learnt_stable_and_close(shape):
    times, positions, velocities = lasa_like(shape, 7, samples=100, seed=0)
    model = quiet_fit(positions, velocities, 4, target=np.zeros(2))
    report = lfd.check_stability(model, n_starts=100, seed=1)
    assert report.lyapunov_condition and report.lyapunov_decreasing
    assert report.n_converged >= 99, report
    error = lfd.reproduction_error(model, times, positions)
    size = np.ptp(np.vstack(positions), axis=0).max()
    print(f"\n{shape}: {report.n_converged}/100 random starts converge; reproduction error mean "
          f"{error.mean() * 1e3:.1f} mm, worst demonstration {error.max() * 1e3:.1f} mm (shape {size * 1e3:.0f} mm across)")
    assert error.mean() < 0.1 * size  # each drawing is followed, not merely ended at the origin


def test_the_margin_is_a_rate_so_a_start_at_rest_far_away_still_arrives():
    # Straight reaches in a plane of 3-D space: nothing in the data says how fast to close the third
    # axis, and a near-zero margin left starts off the plane creeping for hours.
    rng = np.random.default_rng(0)
    target = np.array([0.5, 0.0, 0.3])
    starts = target + np.c_[rng.uniform(-0.3, 0.3, (7, 2)), np.zeros(7)]
    times, positions, velocities = minimum_jerk_reaches(starts, target)
    for k in (1, 2, 3):
        model = quiet_fit(positions, velocities, k)
        rate = -model.max_symmetric_eigenvalue()
        assert rate >= 0.2 * lfd.seds.contraction_rate(positions, velocities, target) * (1 - 1e-9)
        report = lfd.check_stability(model, n_starts=100, seed=k)
        assert report.n_converged >= 99, (k, report)
        assert lfd.reproduction_error(model, times, positions).mean() < 0.02  # within 2 cm of 7 straight lines
    # The bound itself: from 1 m away every start is within exp(-rate t) of the target.
    far = target + np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    path = model.simulate(far, dt=0.01, n_steps=1000)
    bound = np.exp(-rate * 0.01 * np.arange(1001))[:, None] * 1.0
    assert np.all(np.linalg.norm(path - target, axis=2) <= bound + 1e-6)


def test_learn_cli_learns_minimum_jerk_reaches_at_every_k(tmp_path, capsys):
    from studio.cli import main

    rng = np.random.default_rng(4)
    target = np.array([0.4, 0.3])
    times, positions, _ = minimum_jerk_reaches(target + rng.uniform(-0.25, 0.25, (5, 2)), target)
    demos = []
    for i, (t, x) in enumerate(zip(times, positions)):
        path = tmp_path / f"reach{i}.csv"
        rows = [",".join(f"{v:.10g}" for v in row) for row in np.c_[t, x]]
        path.write_text("\n".join(["time (s),hand[0] (m),hand[1] (m)", *rows]) + "\n")
        demos.append(str(path))
    for k in ("1", "2", "3"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", lfd.ConvergenceWarning)
            code = main(["learn", "--mode", "seds", *demos, "--position", "hand", "-k", k,
                         "-o", str(tmp_path / f"m{k}.json"), "--json"])
        result = json.loads(capsys.readouterr().out)
        assert code == 0 and result["stability"]["n_converged"] == 100, (k, result)
