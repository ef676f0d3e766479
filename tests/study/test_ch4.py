"""ch. 4 through the CLI: therapist demonstrations, GMR imitation and unassisted foot-drop walks
through the session runtime; Table 4.1 is recomputed from the exported tracker files, and
assistance raises the affected toe's clearance."""
import json

import numpy as np
import pytest

from studio.biomech.io import read_markers
from studio.cli import main
from studio.study import ch4


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch4")
    assert main(["study", "ch4", "--quick", "-o", str(out), "--json"]) == 0
    return out, json.loads((out / "numbers.json").read_text())


@pytest.mark.slow
def test_quick_run_writes_table_4_1_beside_the_thesis(quick):
    out, doc = quick
    rows = {(r["condition"].split(" ")[0], r["foot"]): r for r in doc["table"]}
    assert set(rows) == {(c, f) for c in ch4.CONDITIONS for f in ("left", "right")}
    assert rows[("imitation", "left")]["thesis_p1_mean_mm"] == 33.26
    for name in ("figures/fig4_4_toe_clearance.svg", "figures/fig4_5_per_index_ks.svg", "tables/per_index_ks.csv",
                 "recordings/ch4_gmr.json", "recordings/demonstration_1/metadata.json", "recordings/imitation_1.trc"):
        assert (out / name).is_file(), name
    model = json.loads((out / "recordings" / "ch4_gmr.json").read_text())
    assert model["kind"] == "gmr" and len(model["mixture"]["priors"]) == ch4.K
    # the model file is what `run --mode assist --model` takes: its gait inputs are the treadmill's live
    # signals, and another task's session refuses it
    from tasks import templates

    from studio.session.assist import load_checked_model

    assert load_checked_model(out / "recordings" / "ch4_gmr.json", templates.make("treadmill_gait")).mapping.inputs \
        == ch4.INPUTS
    with pytest.raises(ValueError, match="another task"):
        load_checked_model(out / "recordings" / "ch4_gmr.json", templates.make("painting_wall"))


def _peaks(trc, foot):
    """Each swing's highest toe point over the belt markers, straight from the TRC (no splines)."""
    markers, rate = read_markers(trc)
    keep = slice(int(ch4.LEAD_IN_S * rate), None)
    belt = np.mean([markers[n][keep, 2] for n in ("belt_front", "belt_back", "belt_side")], axis=0)
    height = markers[f"{foot}_toe"][keep, 2] - belt
    swing = height > 0.01
    starts = np.flatnonzero(~swing[:-1] & swing[1:]) + 1
    return [height[a:b].max() for a, b in zip(starts[:-1], starts[1:])]


@pytest.mark.slow
def test_max_clearance_matches_the_tracker_files_and_assistance_raises_it(quick):
    out, doc = quick
    ours = doc["ours"]
    for condition in ch4.CONDITIONS:
        peaks = _peaks(out / "recordings" / f"{condition}_1.trc", "left")
        # the spline through 100 Hz samples may overshoot the highest sample by a little
        assert ours[f"{condition}_left_max_clearance_mean_m"] == pytest.approx(np.mean(peaks), abs=0.002)
    assert ours["imitation_left_max_clearance_mean_m"] > ours["unassisted_left_max_clearance_mean_m"]
    assert ours["demonstration_left_max_clearance_mean_m"] > ours["unassisted_left_max_clearance_mean_m"]
    # the healthy foot is not lifted: its clearance is the same in every condition
    right = [ours[f"{c}_right_max_clearance_mean_m"] for c in ch4.CONDITIONS]
    assert np.ptp(right) < 0.003
    finding = next(f for f in doc["findings"] if "imitation" in f["name"])
    assert finding["holds"] is True


def test_the_live_gait_inputs_are_the_feet_of_the_scenario():
    """The GMR's inputs read live in the loop equal the feet the tracker records."""
    from tasks import templates

    import studio.session as session_api

    session = session_api.build(templates.make("treadmill_gait"), mode="practice")
    scenario = session.primary
    for t in np.linspace(0.0, 3.0, 13):
        scenario.time = t
        pos, vel = scenario.toe_progress(t)
        assert scenario.live_input("gait.toe_difference") == pytest.approx(pos[1] - pos[0])
        assert scenario.live_input("gait.unaffected_toe_velocity") == pytest.approx(vel[1])
    # in stance a foot rides the belt backwards at belt speed; over a stride it comes back
    t = np.linspace(0, scenario.period, 3001)
    left = np.array([scenario.toe_progress(x)[0][0] for x in t])
    assert left[0] == pytest.approx(left[-1], abs=1e-6)
    assert np.isclose(np.gradient(left, t), -scenario.belt_speed, atol=1e-3).mean() == pytest.approx(0.6, abs=0.02)
    session.close()
