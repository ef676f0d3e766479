"""FCE scoring against the DOT strength table, scipy's coefficient of variation and PILE's endpoints."""
import numpy as np
import pytest
from scipy import stats

from studio.dashboard import fce


@pytest.mark.parametrize("pounds, level", [
    (0, "sedentary"), (10, "sedentary"), (10.5, "light"), (20, "light"), (35, "medium"), (50, "medium"),
    (51, "heavy"), (100, "heavy"), (101, "very heavy"), (300, "very heavy")])
def test_demand_level_follows_the_dot_strength_table_in_pounds(pounds, level):
    assert fce.physical_demand_level(pounds * 0.45359237) == level


@pytest.mark.parametrize("trials", [[100, 102, 98, 101], [80, 120, 95, 60, 110], [5.0, 5.0]])
def test_effort_consistency_is_scipys_sample_variation_and_flags_above_15_percent(trials):
    result = fce.effort_consistency(trials)
    expected = 100 * stats.variation(trials, ddof=1)
    assert result.cv_percent == pytest.approx(expected)
    assert result.flagged == (expected > 15)


def _stages(loads, **last):
    stages = [fce.LiftStage(load, 4, peak_heart_rate_bpm=110) for load in loads]
    if last:
        stages[-1] = fce.LiftStage(loads[-1], **{"lifts_completed": 4, "peak_heart_rate_bpm": 110, **last})
    return stages


def test_pile_loads_rise_by_the_protocols_increment():
    np.testing.assert_allclose(np.diff(fce.pile_loads("male", 5)), 10 * 0.45359237)
    np.testing.assert_allclose(np.diff(fce.pile_loads("female", 5)), 5 * 0.45359237)


def test_pile_stops_at_the_safety_endpoint_before_55_percent_of_body_mass():
    loads = fce.pile_loads("male", 12)  # up to 54 kg
    result = fce.pile_progression(_stages(loads), body_mass_kg=70.0, age_years=40)
    assert result.endpoint == "safety"
    assert result.heaviest_safe_lift_kg < 0.55 * 70.0 <= loads[result.endpoint_stage]
    assert result.heaviest_safe_lift_kg == loads[result.endpoint_stage - 1]


def test_pile_aerobic_endpoint_is_85_percent_of_age_predicted_maximum():
    loads = fce.pile_loads("female", 4)
    limit = 0.85 * (220 - 50)
    below = fce.pile_progression(_stages(loads, peak_heart_rate_bpm=limit - 1), 80.0, 50)
    at = fce.pile_progression(_stages(loads, peak_heart_rate_bpm=limit), 80.0, 50)
    assert below.endpoint is None and below.heaviest_safe_lift_kg == loads[-1]
    assert at.endpoint == "aerobic" and at.heaviest_safe_lift_kg == loads[-2]


def test_pile_psychophysical_endpoint_on_a_failed_lift_or_a_stop():
    loads = fce.pile_loads("male", 3)
    failed = fce.pile_progression(_stages(loads, lifts_completed=2), 90.0, 30)
    stopped = fce.pile_progression(_stages(loads, stopped_by_patient=True), 90.0, 30)
    for result in (failed, stopped):
        assert result.endpoint == "psychophysical" and result.endpoint_stage == 2
        assert result.demand_level == fce.physical_demand_level(loads[1])
    first = fce.pile_progression([fce.LiftStage(loads[0], 1)], 90.0, 30)
    assert first.heaviest_safe_lift_kg == 0.0 and first.demand_level == "sedentary"


@pytest.mark.parametrize("call, message", [
    (lambda: fce.effort_consistency([3.0]), "at least 2"),
    (lambda: fce.effort_consistency([0.0, 0.0]), "mean"),
    (lambda: fce.physical_demand_level(-1.0), "heaviest lift"),
    (lambda: fce.pile_progression([], 0.0, 30), "body_mass_kg"),
    (lambda: fce.pile_progression([], 70.0, 300), "age_years"),
    (lambda: fce.pile_loads("other", 3), "sex"),
])
def test_bad_input_is_refused_naming_it(call, message):
    with pytest.raises(ValueError, match=message):
        call()
