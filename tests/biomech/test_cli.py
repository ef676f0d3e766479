"""`rehab-studio compare ff|arm|gait`: outputs and exit codes."""

import json

import numpy as np
import pytest
from biomech_helpers import arm_csv

from studio.biomech import fasano_franceschini, io
from studio.cli import main
from biomech_synthetic import arm_recording, gait_markers


def _write_points(path, pts, header="x,y,z"):
    np.savetxt(path, pts, delimiter=",", header=header, comments="", fmt="%.17g")
    return str(path)


def test_compare_ff_json_matches_api(tmp_path, capsys):
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(120, 3)), rng.normal(0.2, 1, size=(90, 3))
    pa, pb = _write_points(tmp_path / "a.csv", a), _write_points(tmp_path / "b.csv", b)
    assert main(["compare", "ff", pa, pb, "--permutations", "99", "--seed", "4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = fasano_franceschini(a, b, permutations=99, seed=4)
    assert out["statistic"] == ref.statistic and out["p_value"] == pytest.approx(ref.p_value)
    assert 0 <= out["table_significance_percent"] <= 100
    assert main(["compare", "ff", pa, pb, "--convention", "thesis"]) == 0
    assert "thesis table significance" in capsys.readouterr().out


def test_compare_ff_malformed_csv_exits_2(tmp_path, capsys):
    good = _write_points(tmp_path / "a.csv", np.zeros((3, 3)))
    bad = tmp_path / "b.csv"
    bad.write_text("x,y,z\n1,2,3\n1,2,x\n")
    assert main(["compare", "ff", good, str(bad)]) == 2
    err = capsys.readouterr().err
    assert "b.csv: row 3, column 'z'" in err and "Traceback" not in err
    assert main(["compare", "ff", good, str(tmp_path / "missing.csv")]) == 2
    two_d = _write_points(tmp_path / "c.csv", np.zeros((3, 2)), header="x,y")
    assert main(["compare", "ff", good, two_d]) == 2




def test_compare_arm_writes_a_report(tmp_path, capsys):
    rng = np.random.default_rng(1)
    real = arm_csv(tmp_path / "real.csv", arm_recording(rng, frames=200))
    robot = arm_csv(tmp_path / "robot.csv", arm_recording(rng, frames=200))
    out_dir = tmp_path / "rep"
    assert main(["compare", "arm", "--real", real, "--robot", robot, "--voxel", "0.05",
                 "-o", str(out_dir), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["voxels"]["n_measurable"] > 0
    html = (out_dir / "report.html").read_text()
    assert "data:image/png;base64," in html
    assert (out_dir / "voxels.csv").read_text().startswith("i,j,k,")
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["whole_dataset"]["h2e"]["similar"] is True


def test_compare_gait_writes_a_report(tmp_path, capsys):
    rng = np.random.default_rng(2)
    files = {}
    for g, peak in (("a", 0.10), ("b", 0.04)):
        m, rate = gait_markers(rng, peak=peak)
        files[g] = str(tmp_path / f"{g}.trc")
        io.write_trc(files[g], m, rate)
    out_dir = tmp_path / "gait"
    assert main(["compare", "gait", "--a", files["a"], "--b", files["b"], "--toe", "toe",
                 "--treadmill", "tm0,tm1,tm2", "--samples", "500", "-o", str(out_dir),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    a_row, b_row = out["max_clearance"]
    assert a_row["mean_mm"] == pytest.approx(100, abs=10) and b_row["mean_mm"] == pytest.approx(40, abs=5)
    assert out["ks_similar_fraction"] < 0.9
    assert (out_dir / "per_index.png").stat().st_size > 0
    assert main(["compare", "gait", "--a", files["a"], "--b", files["b"], "--toe", "heel",
                 "--treadmill", "tm0", "-o", str(out_dir)]) == 2


# ---------------------------------------------------------------- review: researchers' inputs

def _one_error_line(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "internal error" not in err
    for needle in needles:
        assert needle in err, err
    return err


def _blocked_csv(path, rng, offsets):
    rows = ["trial,x,y,z"]
    for t, centre in enumerate(offsets):
        rows += [f"T{t},{p[0]:.17g},{p[1]:.17g},{p[2]:.17g}" for p in rng.normal(centre, 0.2, (40, 3))]
    path.write_text("\n".join(rows) + "\n")
    return str(path)


def test_compare_ff_blocks_column_permutes_whole_trials(tmp_path, capsys):
    """Trial offsets shared by no one: frame permutation calls a difference, trial blocks do
    not - and the CLI gives exactly the API's block-permutation p-value."""
    rng = np.random.default_rng(12)
    pa = _blocked_csv(tmp_path / "a.csv", rng, rng.normal(0, 1, (4, 3)))
    pb = _blocked_csv(tmp_path / "b.csv", rng, rng.normal(0, 1, (4, 3)))
    args = ["compare", "ff", pa, pb, "--permutations", "200", "--seed", "1", "--json"]
    assert main(args + ["--blocks-column", "trial"]) == 0
    blocked = json.loads(capsys.readouterr().out)
    a, la = io.read_labelled_points_csv(pa, "trial")
    b, lb = io.read_labelled_points_csv(pb, "trial")
    ref = fasano_franceschini(a, b, permutations=200, seed=1, blocks=(la, lb))
    assert blocked["p_value"] == pytest.approx(ref.p_value) and blocked["block_permutation"]
    assert (blocked["n_blocks_a"], blocked["n_blocks_b"]) == (4, 4) and blocked["p_value"] > 0.05
    # without the option the trial column is no coordinate (issue 15, item 3): the same
    # statistic, frames permuted one by one - and they call the difference that blocks do not
    assert main(args) == 0
    frames = json.loads(capsys.readouterr().out)
    assert frames["columns"] == ["x", "y", "z"] and frames["statistic"] == blocked["statistic"]
    assert frames["p_value"] < 0.05 < blocked["p_value"]
    assert main(["compare", "ff", pa, pb, "--permutations", "9", "--blocks-column", "subject"]) == 2
    _one_error_line(capsys, "a.csv: missing column 'subject'")
    assert main(["compare", "ff", pa, pb, "--blocks-column", "trial"]) == 2
    _one_error_line(capsys, "--blocks-column", "--permutations")


@pytest.mark.parametrize("content, needle", [
    (b"", "empty file"),
    (b"x,y,z\n", "no data rows"),
    (bytes(range(256)) * 3, "not a UTF-8 text CSV file"),
    (b"x,y,z\n1,2,3\n4,5\n", "row 3: has 2 columns, expected 3"),
    (b"x,y,z\n1,2,3\n4,nan,6\n", "row 3, column 'y': must be finite"),
    (b"x,y\n1,2\n3,4\n", "has 2 columns"),
])
def test_compare_ff_bad_files_exit_2_with_one_line(tmp_path, capsys, content, needle):
    good = _write_points(tmp_path / "good.csv", np.arange(30.0).reshape(10, 3))
    bad = tmp_path / "bad.csv"
    bad.write_bytes(content)
    assert main(["compare", "ff", good, str(bad)]) == 2
    _one_error_line(capsys, "bad.csv", needle)


def test_compare_ff_one_point_samples(tmp_path, capsys):
    one = _write_points(tmp_path / "one.csv", [[0.1, 0.2, 0.3]])
    many = _write_points(tmp_path / "many.csv", np.random.default_rng(0).normal(size=(20, 3)))
    assert main(["compare", "ff", one, many, "--json"]) == 0  # the R package allows n = 1
    out = json.loads(capsys.readouterr().out)
    assert out["n1"] == 1 and out["table_flagged"]
    assert main(["compare", "ff", one, many, "--convention", "thesis"]) == 2
    _one_error_line(capsys, "one.csv", "at least 2 rows")


def _arm_files(tmp_path, rng, frames=120):
    real = arm_csv(tmp_path / "real.csv", arm_recording(rng, frames=frames))
    robot = arm_csv(tmp_path / "robot.csv", arm_recording(rng, frames=frames))
    return real, robot


def _tree(directory):
    return {p.name: p.read_bytes() for p in directory.iterdir()}


def test_compare_arm_bad_inputs_keep_the_existing_report(tmp_path, capsys):
    rng = np.random.default_rng(3)
    real, robot = _arm_files(tmp_path, rng)
    out_dir = tmp_path / "rep"
    assert main(["compare", "arm", "--real", real, "--robot", robot, "--voxel", "0.05",
                 "-o", str(out_dir)]) == 0
    capsys.readouterr()
    (out_dir / "notes.txt").write_text("mine")
    before = _tree(out_dir)
    trc = tmp_path / "ragged.trc"
    m = {"hand": rng.normal(size=(30, 3)), "elbow": rng.normal(size=(30, 3)),
         "shoulder": rng.normal(size=(30, 3))}
    io.write_trc(trc, m, 20.0)
    lines = trc.read_text().splitlines()
    lines[8] = "\t".join(lines[8].split("\t")[:-2])
    trc.write_text("\n".join(lines) + "\n")
    c3d = tmp_path / "few.c3d"
    io.write_c3d(c3d, {k: v[:5] for k, v in m.items()}, 20.0)
    garbage = tmp_path / "garbage.c3d"
    garbage.write_bytes(bytes(range(256)) * 4)
    missing = tmp_path / "missing.csv"
    missing.write_text("trial,hand_x,hand_y,hand_z\n1,0,0,0\n")
    cases = [([str(trc)], "ragged.trc: row 9"), ([str(c3d)], "few.c3d: 5 usable frame(s)"),
             ([str(garbage)], "garbage.c3d: not a readable C3D file"),
             ([str(missing)], "missing.csv: missing column 'elbow_x'"),
             ([str(tmp_path / "nope.trc")], "nope.trc")]
    for files, needle in cases:
        assert main(["compare", "arm", "--real", *files, "--robot", robot,
                     "-o", str(out_dir)]) == 2, needle
        _one_error_line(capsys, needle)
    for opt, needle in ((["--voxel", "0"], "--voxel: must be > 0"),
                        (["--correction", "fwer"], "needs --permutations > 0"),
                        (["--markers", "hand,wrist"], "--markers")):
        assert main(["compare", "arm", "--real", real, "--robot", robot, "-o", str(out_dir),
                     *opt]) == 2
        _one_error_line(capsys, needle)
    assert _tree(out_dir) == before
    assert [p.name for p in tmp_path.iterdir() if "partial" in p.name] == []


def test_a_run_failing_half_way_leaves_the_report_directory_alone(tmp_path, capsys, monkeypatch):
    from studio.biomech import report

    rng = np.random.default_rng(4)
    real, robot = _arm_files(tmp_path, rng)
    out_dir = tmp_path / "rep"
    args = ["compare", "arm", "--real", real, "--robot", robot, "--voxel", "0.05",
            "-o", str(out_dir)]
    assert main(args) == 0
    before = _tree(out_dir)

    def broken(*a, **k):
        raise RuntimeError("disk full while drawing")

    monkeypatch.setattr(report, "voxel_map_figure", broken)  # after the JSON/CSV are staged
    assert main(args) == 1
    assert _tree(out_dir) == before
    assert [p.name for p in tmp_path.iterdir() if "partial" in p.name] == []


def test_compare_gait_bad_inputs_exit_2(tmp_path, capsys):
    rng = np.random.default_rng(5)
    good = str(tmp_path / "good.c3d")
    m, rate = gait_markers(rng, cycles=6)
    io.write_c3d(good, m, rate)
    one = str(tmp_path / "one.trc")
    io.write_trc(one, gait_markers(rng, cycles=1.0)[0], rate)
    flat_markers = {k: v.copy() for k, v in m.items()}
    flat_markers["toe"][:, 2] = 0.02
    flat = str(tmp_path / "flat.c3d")
    io.write_c3d(flat, flat_markers, rate)
    toe_only = tmp_path / "toe.csv"
    toe_only.write_text("toe_x,toe_y,toe_z\n0,0,0.1\n")
    base = ["--toe", "toe", "--treadmill", "tm0,tm1,tm2", "-o", str(tmp_path / "g")]
    for a_file, needle in ((one, "one.trc: 1 gait cycle(s)"), (flat, "flat.c3d"),
                           (str(toe_only), "toe.csv: no marker(s) tm0")):
        assert main(["compare", "gait", "--a", a_file, "--b", good, *base]) == 2
        _one_error_line(capsys, needle)
    for opt, needle in ((["--samples", "1"], "--samples: must be >= 10"),
                        (["--alpha", "2"], "--alpha"),
                        (["--spm-permutations", "-1"], "--spm-permutations")):
        assert main(["compare", "gait", "--a", good, "--b", good, *base, *opt]) == 2
        _one_error_line(capsys, needle)
    assert not (tmp_path / "g").exists()


def test_report_figures_are_labelled(tmp_path):
    """What a reader needs on each figure: axis units, titles, legends (Fig. 4.4/4.5/7.4)."""
    from studio.biomech import arm, report

    rng = np.random.default_rng(6)
    va = arm.voxel_analysis(arm_recording(rng, frames=150), arm_recording(rng, frames=150),
                            voxel=0.05)
    fig = report.voxel_map_figure(va, "map")
    for ax in fig.axes:
        assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x (mm)", "y (mm)", "z (mm)")
        assert "measurable similar" in ax.get_title()
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "measurable" in labels and "similar" in labels
    curves = {"imitation": 0.03 + 0.01 * rng.random((4, 50)), "baseline": 0.1 + 0.01 * rng.random((5, 50))}
    ax = report.mean_sd_figure(curves, "clearance").axes[0]
    assert ax.get_ylabel() == "toe clearance (mm)" and ax.get_xlabel() == "gait cycle (%)"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["imitation: mean (4 cycles)", "imitation: +- 1 SD",
                      "baseline: mean (5 cycles)", "baseline: +- 1 SD"]
    mean_line = ax.get_lines()[1].get_ydata()
    np.testing.assert_allclose(mean_line, curves["baseline"].mean(axis=0) * 1000)
    ax = report.ks_map_figure({"KS": np.r_[np.zeros(10), np.ones(10)]}, "ks").axes[0]
    assert ax.get_xlabel() == "gait cycle (%)"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["h = 0 (similar)",
                                                                  "h = 1 (different)"]
    # beyond the tables the level is said in words from where Zn lies, never from the sign of
    # an extrapolated spline (table_level_text(percent) printed "< 30 %" for a -1.6e6 % look-up)
    from studio.biomech.significance import table_verdict

    assert table_verdict(100, 5.0, 0.1).level == "above 99 % (beyond the tables)"
    assert table_verdict(100, 0.3, 0.1).level == "below 30 % (beyond the tables)"


def test_progress_bars_on_long_runs(tmp_path, capsys):
    rng = np.random.default_rng(7)
    pa = _write_points(tmp_path / "a.csv", rng.normal(size=(50, 3)))
    pb = _write_points(tmp_path / "b.csv", rng.normal(size=(40, 3)))
    assert main(["compare", "ff", pa, pb, "--permutations", "30", "--seed", "0",
                 "--progress"]) == 0
    assert "permutations: 100%" in capsys.readouterr().err
    real, robot = _arm_files(tmp_path, rng)
    assert main(["compare", "arm", "--real", real, "--robot", robot, "--voxel", "0.05",
                 "--permutations", "5", "--seed", "0", "--progress", "-o",
                 str(tmp_path / "r")]) == 0
    assert "voxel permutations: 100%" in capsys.readouterr().err
