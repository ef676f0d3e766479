"""Gait without treadmill markers: heel strikes and the floor from the foot markers alone."""
import numpy as np
import pytest

from biomech_synthetic import OVERGROUND_SLOPE as SLOPE
from biomech_synthetic import overground_walk as _walk

from studio.biomech import gait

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
