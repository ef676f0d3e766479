"""`rehab-studio compare ff|arm|gait`: outputs and exit codes."""

import json

import numpy as np
import pytest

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


def _arm_csv(path, rec):
    rows = [dict(trial=t, **{f"{j}_{a}": getattr(rec, j)[k][i]
                             for j in ("hand", "elbow", "shoulder") for i, a in enumerate("xyz")})
            for k, t in enumerate(rec.trial)]
    io.write_rows_csv(path, rows)
    return str(path)


def test_compare_arm_writes_a_report(tmp_path, capsys):
    rng = np.random.default_rng(1)
    real = _arm_csv(tmp_path / "real.csv", arm_recording(rng, frames=200))
    robot = _arm_csv(tmp_path / "robot.csv", arm_recording(rng, frames=200))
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
