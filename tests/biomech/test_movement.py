"""Movement metrics against their published definitions and closed forms."""
import numpy as np
import pytest
from scipy import integrate, optimize

from studio.biomech import movement as mv

FS = 1000.0


def _gaussian_speed(sigma_s: float, duration_s: float = 2.0) -> np.ndarray:
    t = np.arange(0.0, duration_s, 1.0 / FS)
    return np.exp(-((t - duration_s / 2) ** 2) / (2 * sigma_s ** 2))


@pytest.mark.parametrize("sigma_s", [0.08, 0.1, 0.15])
def test_sparc_of_a_gaussian_equals_the_arc_length_of_its_analytic_spectrum(sigma_s):
    # |F{exp(-t^2/2s^2)}|(f), normalised, is exp(-2 pi^2 s^2 f^2): the arc length over [0, fc] where it
    # falls to 0.05, with frequency normalised by fc, is an integral scipy evaluates independently.
    a = 2 * np.pi ** 2 * sigma_s ** 2
    fc = np.sqrt(np.log(1 / 0.05) / a)
    assert fc < 10.0
    arc, _ = integrate.quad(lambda f: np.sqrt((1 / fc) ** 2 + (2 * a * f * np.exp(-a * f * f)) ** 2), 0, fc)
    assert mv.sparc(_gaussian_speed(sigma_s), FS) == pytest.approx(-arc, rel=5e-3)


def test_sparc_of_a_minimum_jerk_reach_is_independent_of_its_amplitude_and_duration():
    values = [mv.sparc(mv.speed(mv.minimum_jerk([0, 0, 0], [d, 0.1, 0], T, FS), FS), FS)
              for d in (0.1, 0.4) for T in (0.6, 1.0, 2.5)]
    assert np.ptp(values) < 5e-3  # FFT grid resolution only
    assert -1.45 < values[0] < -1.35


def test_sparc_falls_as_sub_movements_are_added():
    t = np.arange(0.0, 3.0, 1.0 / FS)

    def submovement(t0, T=1.0):
        tau = np.clip((t - t0) / T, 0, 1)
        return 30 * tau ** 2 * (1 - tau) ** 2 / T

    smooth = mv.sparc(submovement(0.0), FS)
    two = mv.sparc(submovement(0.0) + submovement(0.8), FS)
    three = mv.sparc(submovement(0.0) + submovement(0.8) + submovement(1.6), FS)
    assert smooth > two > three


def test_path_length_ratio_of_a_semicircle_is_half_pi_and_of_a_straight_reach_one():
    theta = np.linspace(0, np.pi, 20001)
    semicircle = np.column_stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)]) * 0.2
    assert mv.path_length_ratio(semicircle) == pytest.approx(np.pi / 2, rel=1e-6)
    assert mv.path_length_ratio(mv.minimum_jerk([0, 0, 0], [0.3, 0.2, 0.1], 1.0, FS)) == pytest.approx(1.0, abs=1e-9)


def test_movement_time_of_a_minimum_jerk_reach_matches_its_speed_polynomial():
    T, threshold = 1.2, 0.05
    # speed ~ 30 tau^2 (1 - tau)^2, peak 1.875 at tau = 0.5: first crossing of threshold * peak
    tau0 = optimize.brentq(lambda s: 30 * s * s * (1 - s) ** 2 - threshold * 1.875, 1e-9, 0.5)
    expected = T * (1 - 2 * tau0)
    measured = mv.movement_time(mv.minimum_jerk([0, 0, 0], [0.25, 0, 0], T, FS), FS, threshold)
    assert measured == pytest.approx(expected, abs=2.0 / FS)


def test_range_of_motion_and_force_summary():
    x = np.array([[0.0, 1.0, 2.0], [0.5, -1.0, 2.0], [0.2, 0.0, 2.5]])
    np.testing.assert_allclose(mv.range_of_motion(x), [0.5, 2.0, 0.5])
    forces = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]])
    summary = mv.force_summary(forces)
    assert summary.peak_n == 5.0 and summary.mean_n == 3.0


@pytest.mark.parametrize("call, message", [
    (lambda: mv.sparc(np.zeros(100), FS), "zero everywhere"),
    (lambda: mv.sparc([1.0, np.nan, 2.0], FS), "finite"),
    (lambda: mv.speed(np.ones((5, 3)), 0.0), "rate_hz"),
    (lambda: mv.path_length_ratio(np.zeros((4, 3))), "coincide"),
    (lambda: mv.movement_time(np.ones((1, 3)), FS), "N >= 2"),
    (lambda: mv.movement_time(np.ones((4, 3)), FS, threshold=1.5), "threshold"),
])
def test_bad_input_is_refused_with_a_message_naming_it(call, message):
    with pytest.raises(ValueError, match=message):
        call()
