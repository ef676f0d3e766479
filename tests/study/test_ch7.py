"""ch. 7 through the CLI: robot-AR painting sessions vs the free-roller stand-in; the whole-set
Fasano-Franceschini numbers equal the library's on the exported points, the voxel percentages
are those of the exported voxel table, and the same seed gives the same bytes."""
import csv
import json

import numpy as np
import pytest

from studio.biomech.ff import fasano_franceschini
from studio.cli import main
from studio.study import ch7


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("ch7")
    assert main(["study", "ch7", "--quick", "--seed", "3", "-o", str(out), "--json"]) == 0
    return out, json.loads((out / "numbers.json").read_text())


def _columns(rows, prefix):
    return np.array([[float(r[f"{prefix}_{a}_m"]) for a in "xyz"] for r in rows])


@pytest.mark.slow
def test_quick_run_writes_the_study_folder(quick):
    out, doc = quick
    assert doc["chapter"] == "ch7" and doc["quick"] is True
    for name in ("report.html", "table.csv", "tables/voxels.csv", "figures/fig7_4_voxels.svg",
                 "figures/fig7_4_voxels.png", "whole_set_points.csv", "recordings/robot_ar_1.trc",
                 "recordings/real_1.trc", "recordings/robot_ar_1/metadata.json"):
        assert (out / name).is_file(), name
    assert {r["quantity"] for r in doc["table"]} >= {"25 mm voxels similar, H2E", "25 mm voxels similar, E2S"}
    assert doc["ours"]["coverage_robot_ar_mean"] > 0.05  # the patient painted through the robot


@pytest.mark.slow
def test_whole_set_statistics_equal_the_librarys_on_the_exported_points(quick):
    out, doc = quick
    with open(out / "whole_set_points.csv") as fh:
        rows = list(csv.DictReader(fh))
    real = [r for r in rows if r["condition"] == "real"]
    robot = [r for r in rows if r["condition"] == "robot_ar"]
    assert len(real) == len(robot) == doc["ours"]["whole_set_n_robot"]
    for which in ("h2e", "e2s"):
        r = fasano_franceschini(_columns(real, which), _columns(robot, which), convention="thesis")
        # the CSV keeps 6 significant digits: the statistic of the rounded points is the same to ~1e-3
        assert r.D == pytest.approx(doc["ours"][f"whole_set_{which}_D"], abs=2e-3)
        assert r.Zn == pytest.approx(doc["ours"][f"whole_set_{which}_Zn"], rel=5e-3)


@pytest.mark.slow
def test_voxel_percentages_are_those_of_the_voxel_table(quick):
    out, doc = quick
    with open(out / "tables" / "voxels.csv") as fh:
        rows = [r for r in csv.DictReader(fh) if r["measurable"] == "1"]
    assert len(rows) == doc["ours"]["voxels_measurable"]
    for which in ("h2e", "e2s"):
        similar = [r[f"{which}_similar"] == "True" for r in rows]
        expected = 100 * np.mean(similar) if rows else None
        got = doc["ours"][f"voxels_{which}_percent_similar"]
        assert (got is None and expected is None) or got == pytest.approx(expected)


def test_the_arm_model_keeps_segment_lengths_and_follows_effort():
    rng = np.random.default_rng(0)
    arm = ch7.ArmModel(np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]), rng)
    hand = np.array([0.35, -0.1, -0.2])
    rest = arm.markers(hand, np.zeros(3), 1.0)
    h, e, s = rest[:3], rest[3:6], rest[6:]
    assert np.linalg.norm(e - s) == pytest.approx(ch7.UPPER_ARM_M)
    assert np.linalg.norm(h - e) == pytest.approx(ch7.FOREARM_M)
    assert e[2] < s[2]  # the elbow hangs below the shoulder at rest
    pushed = ch7.ArmModel(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.random.default_rng(0)).markers(
        hand, np.array([20.0, 0.0, 0.0]), 1.0)
    assert pushed[8] > s[2] and pushed[5] > e[2]  # effort raises the shoulder and the elbow
    far = arm.markers(np.array([1.0, 0.0, 0.0]), np.zeros(3), 1.0)  # out of reach: the shoulder leans in
    assert np.linalg.norm(far[:3] - far[6:]) == pytest.approx(ch7.EASY_REACH * (ch7.UPPER_ARM_M + ch7.FOREARM_M))


@pytest.mark.slow
def test_the_same_seed_gives_the_same_numbers(tmp_path, monkeypatch):
    monkeypatch.setitem(ch7.QUICK, "seconds_per_trial", 3.0)
    for name in ("a", "b"):
        assert main(["study", "ch7", "--quick", "--seed", "5", "-o", str(tmp_path / name), "--json"]) == 0
    assert (tmp_path / "a" / "numbers.json").read_bytes() == (tmp_path / "b" / "numbers.json").read_bytes()
