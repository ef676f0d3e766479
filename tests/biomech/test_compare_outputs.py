"""`compare` outputs a researcher can reuse (every figure also as SVG, every table also as CSV),
and `compare gait` overground: no treadmill markers, cycles from the heel's strikes."""
import csv
import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from biomech_synthetic import arm_recording, gait_markers, overground_walk

from studio.biomech import io
from studio.cli import main


def _csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def _is_svg(path):
    return ET.parse(path).getroot().tag.endswith("svg")


def _write_overground(path, rate_hz, peaks):
    heel, toe, _, _ = overground_walk(rate_hz, peaks=peaks)
    io.write_trc(path, {"RHEE": heel, "RTOE": toe}, rate_hz)


@pytest.mark.parametrize("rate_hz", [60.0, 200.0])
def test_overground_gait_through_the_cli_finds_the_known_swing_peaks(tmp_path, capsys, rate_hz):
    a_peaks, b_peaks = np.full(8, 0.03), np.linspace(0.05, 0.06, 8)
    _write_overground(tmp_path / "a.trc", rate_hz, a_peaks)
    _write_overground(tmp_path / "b.trc", rate_hz, b_peaks)
    out_dir = tmp_path / "report"
    assert main(["compare", "gait", "--a", str(tmp_path / "a.trc"), "--b", str(tmp_path / "b.trc"),
                 "--toe", "RTOE", "--heel", "RHEE", "--samples", "500", "-o", str(out_dir), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    a_row, b_row = out["max_clearance"]
    # cycles run strike to strike: cycle i holds stride i+1's swing (no strike before the first stride,
    # none after the last)
    strikes = overground_walk(rate_hz)[2]
    assert a_row["n_cycles"] == b_row["n_cycles"] == len(strikes) - 1
    assert a_row["mean_mm"] == pytest.approx(1000 * a_peaks[1:len(strikes)].mean(), abs=1.0)
    assert b_row["mean_mm"] == pytest.approx(1000 * b_peaks[1:len(strikes)].mean(), abs=1.0)
    assert out["cycles"]["walking"] == "overground" and "heel strike to heel strike" in out["cycles"]["convention"]
    html = (out_dir / "report.html").read_text()
    assert "heel strike" in html and "stance first" in html and "Cycle start rule" in html
    table = _csv(out_dir / "max_clearance.csv")
    assert [float(r["mean_mm"]) for r in table] == pytest.approx([a_row["mean_mm"], b_row["mean_mm"]])


def test_overground_needs_a_heel_and_refuses_mixed_or_missing_markers(tmp_path, capsys):
    _write_overground(tmp_path / "a.trc", 100.0, None)
    files = ["--a", str(tmp_path / "a.trc"), "--b", str(tmp_path / "a.trc"), "--toe", "RTOE"]
    out = ["-o", str(tmp_path / "r")]
    for extra, needle in (([], "--heel: needed without --treadmill"),
                          (["--heel", "RHEE", "--treadmill", "tm0"], "not both"),
                          (["--heel", "LHEE"], "no marker(s) LHEE"),
                          (["--treadmill", "RHEE", "--rate", "100"], "--rate: only for overground"),
                          (["--heel", "RHEE", "--rate", "-5"], "--rate")):
        assert main(["compare", "gait", *files, *extra, *out]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "r").exists()


def test_a_csv_without_a_frame_rate_needs_rate(tmp_path, capsys):
    heel, toe, _, _ = overground_walk(100.0)
    path = tmp_path / "walk.csv"
    rows = ["RHEE_x,RHEE_y,RHEE_z,RTOE_x,RTOE_y,RTOE_z"] + [",".join(f"{v:.6f}" for v in (*h, *t))
                                                            for h, t in zip(heel, toe)]
    path.write_text("\n".join(rows) + "\n")
    args = ["compare", "gait", "--a", str(path), "--b", str(path), "--toe", "RTOE", "--heel", "RHEE",
            "--samples", "200", "-o", str(tmp_path / "r")]
    assert main(args) == 2
    assert "--rate" in capsys.readouterr().err
    assert main(args + ["--rate", "100"]) == 0


def test_treadmill_gait_figures_are_svg_too_and_the_same_bytes_twice(tmp_path):
    rng = np.random.default_rng(2)
    files = []
    for name, peak in (("a", 0.10), ("b", 0.04)):
        markers, rate = gait_markers(rng, peak=peak)
        files.append(str(tmp_path / f"{name}.trc"))
        io.write_trc(files[-1], markers, rate)
    for run in ("one", "two"):
        assert main(["compare", "gait", "--a", files[0], "--b", files[1], "--toe", "toe", "--treadmill",
                     "tm0,tm1,tm2", "--samples", "300", "-o", str(tmp_path / run)]) == 0
    for stem in ("mean_sd", "per_index"):
        svg = tmp_path / "one" / f"{stem}.svg"
        assert _is_svg(svg) and (tmp_path / "one" / f"{stem}.png").is_file()
        assert svg.read_bytes() == (tmp_path / "two" / f"{stem}.svg").read_bytes()
    summary = json.loads((tmp_path / "one" / "summary.json").read_text())
    table = _csv(tmp_path / "one" / "max_clearance.csv")
    assert [r["condition"] for r in table] == ["A", "B"]
    assert float(table[0]["sd_mm"]) == pytest.approx(summary["max_clearance"][0]["sd_mm"], rel=1e-6)
    assert summary["cycles"]["walking"] == "treadmill"


def _write_arm_csv(path, rec):
    rows = ["trial,hand_x,hand_y,hand_z,elbow_x,elbow_y,elbow_z,shoulder_x,shoulder_y,shoulder_z"]
    for k in range(len(rec)):
        values = (*rec.hand[k], *rec.elbow[k], *rec.shoulder[k])
        rows.append(",".join([str(rec.trial[k]), *(f"{v:.6f}" for v in values)]))
    path.write_text("\n".join(rows) + "\n")


def test_arm_report_tables_are_csv_and_its_figure_svg(tmp_path, capsys):
    rng = np.random.default_rng(0)
    _write_arm_csv(tmp_path / "real.csv", arm_recording(rng, trials=2, frames=300))
    _write_arm_csv(tmp_path / "robot.csv", arm_recording(rng, trials=2, frames=300, elbow_shift=0.03))
    out_dir = tmp_path / "arm"
    assert main(["compare", "arm", "--real", str(tmp_path / "real.csv"), "--robot", str(tmp_path / "robot.csv"),
                 "--voxel", "0.05", "-o", str(out_dir), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert _is_svg(out_dir / "voxel_map.svg") and (out_dir / "voxel_map.png").is_file()
    whole = _csv(out_dir / "whole_dataset.csv")
    assert [r["displacement"] for r in whole] == ["H2E (hand to elbow)", "E2S (elbow to shoulder)"]
    assert float(whole[0]["Zn"]) == pytest.approx(summary["whole_dataset"]["h2e"]["Zn"], rel=1e-6)
    measurable = _csv(out_dir / "measurable_voxels_mm.csv")
    assert len(measurable) == summary["voxels"]["n_measurable"]
    voxels = {(r["i"], r["j"], r["k"]): r for r in _csv(out_dir / "voxels.csv")}
    for row in measurable:  # the report's mm view of voxels.csv
        assert float(row["x_mm"]) == pytest.approx(1000 * float(voxels[(row["i"], row["j"], row["k"])]["x_m"]))
