"""Gait without treadmill markers: heel strikes and the floor from the foot markers alone."""
import numpy as np
import pytest

from studio.biomech import gait

PERIOD_S, STANCE, STEP_M, SLOPE = 1.1, 0.6, 0.7, 0.02


def _walk(rate_hz: float, strides: int = 8, peaks=None, slope: float = SLOPE, heel_rise: float = 0.08):
    """Heel and toe markers of an overground walk on a ramp; swing peaks of the toe's clearance known."""
    peaks = np.linspace(0.03, 0.05, strides) if peaks is None else np.asarray(peaks)
    t = np.arange(0.0, strides * PERIOD_S, 1.0 / rate_hz)
    k = np.minimum((t // PERIOD_S).astype(int), strides - 1)
    phase = (t - k * PERIOD_S) / PERIOD_S
    swing = np.clip((phase - STANCE) / (1 - STANCE), 0.0, 1.0)
    x_heel = STEP_M * (k + 10 * swing ** 3 - 15 * swing ** 4 + 6 * swing ** 5)
    x_toe = x_heel + 0.2
    bump = np.sin(np.pi * swing) ** 2 * (phase > STANCE)
    heel = np.column_stack([x_heel, 0.1 * np.ones_like(t), slope * x_heel + heel_rise * bump])
    toe_clearance = peaks[k] * bump
    toe = np.column_stack([x_toe, 0.1 * np.ones_like(t), slope * x_toe + toe_clearance * np.sqrt(1 + slope ** 2)])
    strikes_true = np.round(np.arange(1, strides + 1) * PERIOD_S * rate_hz).astype(int)
    strikes_true = strikes_true[strikes_true < len(t)]
    return heel, toe, strikes_true, peaks


@pytest.mark.parametrize("rate_hz", [60.0, 100.0, 200.0])
def test_heel_strikes_are_found_within_a_frame_on_a_ramp(rate_hz):
    heel, _, strikes_true, _ = _walk(rate_hz)
    strikes = gait.heel_strikes(heel, rate_hz)
    assert len(strikes) == len(strikes_true)
    assert np.all(np.abs(strikes - strikes_true) <= max(1, 0.01 * rate_hz))  # within 10 ms or a frame


@pytest.mark.parametrize("rate_hz", [60.0, 200.0])
def test_overground_clearance_peaks_equal_the_swing_peaks_over_the_sloped_floor(rate_hz):
    heel, toe, strikes_true, peaks = _walk(rate_hz)
    curves = gait.overground_clearance_curves(toe, heel, rate_hz, n_samples=500)
    assert curves.shape == (len(strikes_true) - 1, 500)
    # cycle i runs from the strike ending stride i to the one ending stride i+1: stride i+1's swing
    np.testing.assert_allclose(curves.max(axis=1), peaks[1:len(strikes_true)], atol=1e-3)
    # stance first: the toe is on the floor at the start of each cycle
    np.testing.assert_allclose(curves[:, :50], 0.0, atol=1e-3)


def test_floor_line_recovers_the_ramp():
    heel, *_ = _walk(100.0)
    offset, slope, direction = gait.floor_line(heel)
    assert slope == pytest.approx(SLOPE, abs=1e-3)
    assert offset == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(direction, [1, 0, 0], atol=1e-9)


def test_a_heel_that_never_lifts_is_refused():
    heel, *_ = _walk(100.0, heel_rise=0.0)
    with pytest.raises(ValueError, match="no swing phase"):
        gait.heel_strikes(heel, 100.0)
