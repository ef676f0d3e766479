"""Each chapter's --quick protocol end to end through the session runtime, and the numbers that can
be checked independently: ch. 6's t-test against scipy, ch. 3's leave-one-out folds against the raw
recordings, ch. 5's force comparison against its own binned table; the same seed gives the same
numbers.json bytes."""
import csv
import html
import json

import numpy as np
import pytest
from scipy import stats

from studio.cli import main
from studio.study import run_study

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def ch5(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch5")
    assert main(["study", "ch5", "--quick", "--seed", "3", "-o", str(out), "--json"]) == 0
    return out


@pytest.fixture(scope="module")
def ch6(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch6")
    run_study("ch6", out, quick=True, seed=0)
    return out


@pytest.fixture(scope="module")
def ch3(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch3")
    run_study("ch3", out, quick=True, seed=0)
    return out


def _numbers(out):
    return json.loads((out / "numbers.json").read_text())


def _study_folder_is_complete(out, sessions: int):
    doc = _numbers(out)
    assert (out / "report.html").is_file() and (out / "table.csv").is_file()
    assert list((out / "figures").glob("*.svg")) and list((out / "figures").glob("*.png"))
    recorded = [p for p in (out / "recordings").iterdir() if (p / "metadata.json").is_file()]
    assert len(recorded) == sessions
    report = (out / "report.html").read_text()
    for finding in doc["findings"]:  # each finding's direction is stated plainly, with its reason
        assert finding["explanation"] and html.escape(finding["name"]) in report
        assert ("does NOT hold" if not finding["holds"] else "holds") in report
    with open(out / "table.csv") as fh:
        assert len(list(csv.DictReader(fh))) == len(doc["table"])
    return doc


def test_ch5_learnt_force_against_the_demonstrations_and_the_same_bytes_again(ch5, tmp_path):
    doc = _study_folder_is_complete(ch5, sessions=3)
    rows = doc["tables"]["fig5_8_binned"]
    with open(ch5 / "tables" / "fig5_8_binned.csv") as fh:
        assert [float(r["reproduced_n"]) for r in csv.DictReader(fh)] == pytest.approx(
            [r["reproduced_n"] for r in rows], rel=1e-5)
    demonstrated = np.array([r["demonstrated_n"] for r in rows])
    reproduced = np.array([r["reproduced_n"] for r in rows])
    ours = doc["ours"]
    assert ours["compared_bins"] == len(rows) > 5
    assert ours["mae_n"] == pytest.approx(np.mean(np.abs(reproduced - demonstrated)), rel=1e-7)
    assert ours["max_abs_error_n"] == pytest.approx(np.max(np.abs(reproduced - demonstrated)), rel=1e-7)
    assert ours["correlation"] == pytest.approx(stats.pearsonr(reproduced, demonstrated).statistic, abs=1e-7)
    assert {r["quantity"] for r in doc["table"]} >= {"correlation rho"}
    again = tmp_path / "again"
    run_study("ch5", again, quick=True, seed=3)
    assert (again / "numbers.json").read_bytes() == (ch5 / "numbers.json").read_bytes()


def test_ch5_unassisted_drawer_is_pulled_fully_open_then_returns_against_the_patient(ch5):
    from studio.recording import open_session
    from studio.study import ch5 as chapter
    from tasks import templates

    travel = templates.make("drawer").object("drawer")["params"]["travel_m"]
    signals = open_session(ch5 / "recordings" / "unassisted-1").signals
    t, x = signals["robot.tool_position"]
    _, experimenter = signals["therapist.force"]  # the experimenter's hand, recorded as the other human's
    axis = int(np.argmax(np.ptp(x, axis=0)))
    opening = np.abs(x[:, axis] - x[0, axis])
    top = int(np.argmax(opening))
    assert opening[top] >= 0.95 * travel
    pulling = np.linalg.norm(experimenter, axis=1) > 0
    grip, release = t[pulling][0], t[pulling][-1]
    assert grip >= chapter.GRIP_S[True] and release < t[top] + 1.0  # let go at the top
    assert not pulling[t > release].any() and not pulling[t < grip].any()
    # back towards the patient's equilibrium: the opening falls after the release, and keeps falling
    after = opening[t > release + 0.1]
    assert after[-1] < opening[top] - 0.05 and np.all(np.diff(after[:: max(1, len(after) // 20)]) < 0)
    assert _numbers(ch5)["ours"]["pull_release_at_s"][0] == pytest.approx(release, abs=0.01)


def test_ch6_t_test_is_scipys_on_the_participants_variances(ch6):
    doc = _study_folder_is_complete(ch6, sessions=12)
    rmkt, tmkt = doc["ours"]["participant_means_rmkt_mm2_s2"], doc["ours"]["participant_means_tmkt_mm2_s2"]
    expected = stats.ttest_ind(rmkt, tmkt, equal_var=True)
    assert doc["ours"]["p_value"] == pytest.approx(expected.pvalue, rel=1e-6)
    assert doc["ours"]["t_statistic"] == pytest.approx(expected.statistic, rel=1e-6)
    # the thesis's p = 0.0348 is Student's test on its Table 6.1 means
    assert doc["thesis"]["p_value_recomputed_from_table"] == pytest.approx(0.0348, abs=5e-5)
    for row in doc["table"][:-1]:
        assert 0 < row["min_ours"] <= row["mean_ours"] <= row["max_ours"]
    assert [r["mean_ours"] for r in doc["table"] if r["modality"] == "RMKT"] == rmkt
    # TMKT demonstrations are the session's telerobotic ones: the master is in their recordings, not in RMKT's
    from studio.recording import open_session

    tmkt_demo, rmkt_demo = open_session(ch6 / "recordings" / "p1-tmkt-demo1"), open_session(ch6 / "recordings" / "p1-rmkt-demo1")
    assert tmkt_demo.metadata["parameters"]["demonstration"] == "telerobotic"
    assert "master.position" in tmkt_demo.units and "master.position" not in rmkt_demo.units


def test_ch3_leave_one_out_folds_never_hold_the_left_out_demonstration(ch3, monkeypatch):
    import lfd
    import lfd.evaluation as evaluation
    from studio.session.demos import read_demonstrations
    from studio.study import ch3 as chapter

    doc = _study_folder_is_complete(ch3, sessions=8 + 6)  # + phase one: a demonstration and a reproduction each
    folds = doc["ours"]["folds"]
    from studio.recording import open_session

    demo = open_session(ch3 / "recordings" / folds[0]["left_out"])  # over the session's telerobot
    assert demo.metadata["parameters"]["demonstration"] == "telerobotic" and demo.units["master.force"] == "N"
    folders = [ch3 / "recordings" / f["left_out"] for f in folds]
    demos, _ = read_demonstrations(folders)
    matrices = [lfd.simultaneous([d], list(chapter.INPUTS), [chapter.OUTPUT], n_samples=chapter.SAMPLES)[0]
                for d in demos]
    trained_on = []
    real_fit = evaluation.fit_gmm

    def recording_fit(X, k, **kw):
        trained_on.append(np.array(X))
        return real_fit(X, k, **kw)

    monkeypatch.setattr(evaluation, "fit_gmm", recording_fit)
    from studio.study.common import child_seed

    result = lfd.leave_one_out(matrices, [0, 1], [2], chapter.N_COMPONENTS, labels=[f["label"] for f in folds],
                               reg=chapter.REG, seed=child_seed(0, "gmm") % 2**31)
    assert len(trained_on) == len(matrices)
    for i, train in enumerate(trained_on):  # fold i trains on exactly the other demonstrations
        assert np.array_equal(train, np.vstack([m for j, m in enumerate(matrices) if j != i]))
        assert len(train) == sum(len(m) for m in matrices) - len(matrices[i])
    # the table's errors are the recordings' errors
    assert [f.mae[0] * 1000 for f in result.folds] == pytest.approx([f["mae_mm"] for f in folds], rel=1e-6)


def test_ch3_phase_one_reproduces_each_held_height_from_its_own_demonstration(ch3):
    from studio.recording import open_session
    from studio.study import ch3 as chapter

    phase_one = _numbers(ch3)["ours"]["phase_one"]
    assert set(phase_one) == set(chapter.PHASE_ONE_HOLD_M)
    lowered = {}
    for behaviour, row in phase_one.items():
        name = behaviour.replace(" ", "")
        demo = open_session(ch3 / "recordings" / f"phase1-{name}-1").signals["therapist.position"]
        repro = open_session(ch3 / "recordings" / f"phase1-{name}-reproduction").signals["therapist.position"]
        rest = demo[1][0, 2]
        settled = demo[0] >= chapter.SETTLE_S
        # the table is the recordings': the demonstrated hold, and the reproduction's (traced every 10 ticks)
        assert row["demonstrated_lowered_mm"] == pytest.approx((rest - demo[1][settled, 2].mean()) * 1000, abs=1e-6)
        assert row["reproduced_lowered_mm"] == pytest.approx(
            (rest - repro[1][repro[0] >= chapter.SETTLE_S, 2].mean()) * 1000, abs=1.0)
        # the demonstration held the therapist's end where the behaviour says (within 5 mm of noise and lag)
        assert row["demonstrated_lowered_mm"] == pytest.approx(-row["hold_mm"], abs=5.0)
        lowered[behaviour] = row["reproduced_lowered_mm"]
    # the reproductions keep the demonstrated behaviours apart: assisting lowers, resisting raises
    assert lowered["plus 45"] > lowered["zero"] > lowered["negative 45"]
    assert (ch3 / "tables" / "phase_one.csv").is_file() and (ch3 / "figures" / "fig3_6_phase_one.svg").is_file()


def test_bad_chapter_and_a_foreign_folder_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["study", "ch9", "-o", str(tmp_path / "x")])
    assert exc.value.code == 2
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    assert main(["study", "ch5", "--quick", "-o", str(tmp_path / "mine")]) == 2
    assert "holds no earlier study" in capsys.readouterr().err
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
