"""Issue 15, items 1-6: what a researcher reads from `compare ff` and `compare arm`."""

import json
import math
import re

import numpy as np
import pytest
from biomech_helpers import arm_csv

from studio.biomech import arm, ff, report
from studio.biomech.ff import fasano_franceschini, smallest_attainable_p
from studio.biomech.significance import table_verdict, thesis_table_lookup
from studio.cli import main
from biomech_synthetic import arm_recording


def _csv(path, pts, header="x,y,z", extra=None):
    cols = pts if extra is None else np.column_stack([extra, pts])
    np.savetxt(path, cols, delimiter=",", header=header, comments="", fmt="%.17g")
    return str(path)


def _ff_json(capsys, *argv):
    assert main(["compare", "ff", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _percent_fields(d):
    for k, v in d.items():
        if "percent" in k and isinstance(v, (int, float)):
            yield k, v


# ---------------------------------------------------------------- 1: beyond the tables

def test_an_extrapolated_lookup_is_not_shown_as_a_level():
    # the raw kstest3dSL spline leaves 0..100 % on both sides of the tables
    assert not 0 <= thesis_table_lookup(100, 5.0, 0.1).percent <= 100
    big, small = table_verdict(100, 5.0, 0.1), table_verdict(100, 0.3, 0.1)
    assert (big.similar, big.percent, big.level) == (False, None, "above 99 % (beyond the tables)")
    assert (small.similar, small.percent, small.level) == (True, None, "below 30 % (beyond the tables)")
    assert big.critical_zn == pytest.approx(table_verdict(100, 1.5, 0.1).critical_zn)
    inside = table_verdict(100, 1.5, 0.2)
    assert inside.percent == pytest.approx(thesis_table_lookup(100, 1.5, 0.2).percent)
    assert inside.similar == (inside.percent < 95)


def test_compare_ff_says_a_shift_differs_and_prints_no_raw_level(tmp_path, capsys):
    rng = np.random.default_rng(0)
    a = rng.normal(0, 0.01, (200, 3))
    pa, pc = _csv(tmp_path / "a.csv", a), _csv(tmp_path / "c.csv", a + [0.02, 0, 0])
    out = _ff_json(capsys, pa, pc)
    assert not 0 <= thesis_table_lookup(out["n"], out["Zn"], out["correlation"]).percent <= 100  # raw
    assert out["table_level"] == "above 99 % (beyond the tables)" and out["table_similar"] is False
    assert out["table_significance_percent"] is None
    assert all(0 <= v <= 100 for _, v in _percent_fields(out))
    assert out["verdict"].startswith("the two samples differ at α = 0.05")
    assert main(["compare", "ff", pa, pc]) == 0
    text = capsys.readouterr().out
    assert "above 99 %" in text and "< 30 %" not in text and "below 30" not in text


# ---------------------------------------------------------------- 2: header units

def _decimal_csv(path, micrometres, unit, shift):
    """Points given as whole micrometres, written exactly in `unit` (the decimal point moved)."""
    from decimal import Decimal

    rows = [",".join(str(Decimal(int(v)).scaleb(-shift)) for v in row) for row in micrometres]
    path.write_text(f"x ({unit}),y ({unit}),z ({unit})\n" + "\n".join(rows) + "\n")
    return str(path)


def test_the_same_points_in_m_and_in_mm_are_the_same(tmp_path, capsys):
    um = np.random.default_rng(1).integers(-80_000, 80_000, (120, 3))  # motion capture: 1 um steps
    pm = _decimal_csv(tmp_path / "m.csv", um, "m", 6)
    for unit, shift in (("mm", 3), ("cm", 4)):
        other = _decimal_csv(tmp_path / f"{unit}.csv", um, unit, shift)
        out = _ff_json(capsys, pm, other, "--permutations", "99", "--seed", "0")
        assert out["D"] == 0 and out["statistic"] == 0 and out["p_value_conservative"] == 1
        assert out["verdict"].startswith("no evidence of a difference")
        assert out["verdict"].endswith("; the two files hold the same points")
        assert out["units"] == {"a": "m", "b": unit, "used": "m"}
    pts = um * 1e-6
    bad = _csv(tmp_path / "in.csv", pts, "x (in),y (in),z (in)")
    assert main(["compare", "ff", pm, bad]) == 2
    err = capsys.readouterr().err
    assert "in.csv" in err and "unknown length unit 'in'" in err and len(err.splitlines()) == 1


# ---------------------------------------------------------------- 3: a trial column

def test_a_trial_column_never_changes_the_statistic(tmp_path, capsys):
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(90, 3)), rng.normal(0.3, 1, (80, 3))
    plain = _ff_json(capsys, _csv(tmp_path / "a.csv", a), _csv(tmp_path / "b.csv", b))
    ta = _csv(tmp_path / "ta.csv", a, "trial,x,y,z", np.repeat([1, 2, 3], 30))
    tb = _csv(tmp_path / "tb.csv", b, "trial,x,y,z", np.repeat([7, 8], 40))
    with_trial = _ff_json(capsys, ta, tb)
    assert with_trial["columns"] == ["x", "y", "z"]
    assert (with_trial["statistic"], with_trial["D"]) == (plain["statistic"], plain["D"])
    chosen = _ff_json(capsys, ta, tb, "--columns", "z,y,x")
    assert chosen["columns"] == ["z", "y", "x"] and chosen["D"] == plain["D"]
    assert main(["compare", "ff", ta, tb, "--columns", "trial,x,y"]) == 2
    assert "'trial' holds block labels" in capsys.readouterr().err
    assert main(["compare", "ff", ta, tb]) == 0
    assert "on columns x, y, z" in capsys.readouterr().out


# ---------------------------------------------------------------- 4: unreachable alpha

def test_smallest_attainable_p_counts_the_distinct_relabellings():
    # 3 + 3 trials: C(6, 3) = 20 relabellings, each statistic shared by its swap
    assert smallest_attainable_p(3, 3, 10_000) == pytest.approx(2 / 20)
    assert smallest_attainable_p(3, 4, 10_000) == pytest.approx(1 / math.comb(7, 3))
    assert smallest_attainable_p(500, 500, 199) == pytest.approx(1 / 200)


def test_voxel_permutation_of_three_plus_three_trials_warns(tmp_path, capsys):
    rng = np.random.default_rng(5)
    paths = {}
    for name in ("real", "robot"):
        rec = arm_recording(rng, trials=3, frames=150)
        paths[name] = arm_csv(tmp_path / f"{name}.csv", rec)
    assert main(["compare", "arm", "--real", paths["real"], "--robot", paths["robot"], "--voxel", "0.05",
                 "--permutations", "200", "--seed", "1", "-o", str(tmp_path / "r"), "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    floor = out["voxels"]["settings"]["smallest_attainable_p"]
    assert floor == pytest.approx(0.1) and "p can never fall below 0.1" in captured.err
    assert out["warnings"] and "cannot show a difference at α = 0.05" in out["verdicts"]["voxels_h2e"]
    ps = [v["h2e"]["p_value"] for v in json.loads((tmp_path / "r" / "voxels.json").read_text())["voxels"]
          if v["measurable"]]
    assert ps and min(ps) > 0.05  # what the warning says: no voxel can reach alpha




# ---------------------------------------------------------------- 5: bounded permutations

@pytest.mark.parametrize("argv", [["ff", "A", "B"], ["arm", "--real", "A", "--robot", "B", "-o", "R"]])
def test_a_huge_permutation_count_is_refused_with_the_limit(tmp_path, capsys, argv):
    a = _csv(tmp_path / "a.csv", np.zeros((3, 3)))
    argv = [{"A": a, "B": a, "R": str(tmp_path / "r")}.get(x, x) for x in argv]
    assert main(["compare", *argv, "--permutations", "100000000"]) == 2
    err = capsys.readouterr().err
    assert f"--permutations: must be between 0 and {ff.MAX_PERMUTATIONS}" in err and len(err.splitlines()) == 1


def test_permutations_stream_in_blocks_with_the_same_result(monkeypatch):
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(40, 3)), rng.normal(0.2, 1, (35, 3))
    blocks = (np.repeat(np.arange(4), 10), np.repeat(np.arange(5), 7))
    whole = [fasano_franceschini(a, b, permutations=50, seed=2, blocks=bl) for bl in (None, blocks)]
    real, robot = arm_recording(rng, trials=4, frames=120), arm_recording(rng, trials=4, frames=120)
    voxels = arm.voxel_analysis(real, robot, voxel=0.05, permutations=30, seed=1, correction="fwer")
    monkeypatch.setattr(ff, "PERMUTATION_BLOCK", 7)
    monkeypatch.setattr(arm, "PERMUTATION_BLOCK", 7)
    for ref, bl in zip(whole, (None, blocks)):
        r = fasano_franceschini(a, b, permutations=50, seed=2, blocks=bl)
        assert (r.n_greater, r.n_equal, r.p_value) == (ref.n_greater, ref.n_equal, ref.p_value)
    again = arm.voxel_analysis(real, robot, voxel=0.05, permutations=30, seed=1, correction="fwer")
    assert voxels.rows() == again.rows()


# ---------------------------------------------------------------- 6: plain verdicts

def test_ff_ends_with_a_quotable_sentence(tmp_path, capsys):
    rng = np.random.default_rng(4)
    pa = _csv(tmp_path / "a.csv", rng.normal(size=(60, 3)))
    pb = _csv(tmp_path / "b.csv", rng.normal(size=(60, 3)))
    out = _ff_json(capsys, pa, pb, "--permutations", "999", "--seed", "1")
    p = out["p_value"]
    assert p > 0.05 and out["verdict"] == (f"no evidence of a difference at α = 0.05 (permutation "
                                           f"p = {p:.3g}, 999 permutations)")
    assert main(["compare", "ff", pa, pb, "--permutations", "999", "--seed", "1"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"Verdict: {out['verdict']}."


def test_a_p_value_below_one_over_b_plus_one_carries_a_note(tmp_path, capsys):
    rng = np.random.default_rng(6)
    pa = _csv(tmp_path / "a.csv", rng.normal(size=(60, 3)))
    pb = _csv(tmp_path / "b.csv", rng.normal(2, 1, (60, 3)))
    seen_below = False
    for seed in range(6):
        out = _ff_json(capsys, pa, pb, "--permutations", "19", "--seed", str(seed))
        below = out["p_value"] < 1 / 20
        seen_below |= below
        assert ("below 1/(B + 1) = 0.05" in out["verdict"]) == below == ("p_value_note" in out)
        assert out["p_value_conservative"] >= 1 / 20
    assert seen_below  # the randomised exact p-value does go below 1/(B + 1)


def test_arm_report_explains_the_displacements_in_one_unit(tmp_path, capsys):
    rng = np.random.default_rng(7)
    real = arm_csv(tmp_path / "real.csv", arm_recording(rng, frames=150))
    robot = arm_csv(tmp_path / "robot.csv", arm_recording(rng, frames=150))
    assert main(["compare", "arm", "--real", real, "--robot", robot, "--voxel", "0.05",
                 "-o", str(tmp_path / "r")]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [ln.split(":")[0] for ln in lines[:4]] == ["Verdict"] * 4
    assert "H2E (hand to elbow), whole data set: " in lines[0] and "thesis table" in lines[0]
    assert lines[2].startswith("Verdict: H2E (hand to elbow): no evidence of a difference in ")
    html = (tmp_path / "r" / "report.html").read_text()
    assert "where the elbow is relative to the hand" in html and "where the shoulder is relative" in html
    assert "<th>x_mm</th>" in html and "<th>x_m</th>" not in html and "centres in mm" in html


def _label_boxes(ax, renderer):
    out = []
    for axis, lim in zip((ax.xaxis, ax.yaxis, ax.zaxis), (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
        for tick in axis.get_major_ticks():
            label = tick.label1
            if label.get_visible() and label.get_text() and min(lim) <= tick.get_loc() <= max(lim):
                out.append((label.get_text(), label.get_window_extent(renderer)))
        out.append((axis.label.get_text(), axis.label.get_window_extent(renderer)))
    return out


@pytest.mark.parametrize("wall, voxel", [((0.1, 0.1), 0.05), ((0.6, 0.6), 0.025), ((0.1, 0.6), 0.05)])
def test_voxel_map_axis_labels_do_not_overlap(wall, voxel):
    rng = np.random.default_rng(3)
    real, robot = (arm_recording(rng, trials=3, frames=300, wall=wall) for _ in range(2))
    fig = report.voxel_map_figure(arm.voxel_analysis(real, robot, voxel=voxel), "title")
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        boxes = _label_boxes(ax, renderer)
        assert {ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()} == {"x (mm)", "y (mm)", "z (mm)"}
        overlaps = [(p[0], q[0]) for i, p in enumerate(boxes) for q in boxes[i + 1:] if p[1].overlaps(q[1])]
        assert not overlaps


def test_arm_csv_header_units_are_applied(tmp_path):
    from studio.biomech import io

    rec = arm_recording(np.random.default_rng(9), trials=2, frames=30)
    plain = io.read_arm_csv(arm_csv(tmp_path / "m.csv", rec))
    text = (tmp_path / "m.csv").read_text().splitlines()
    header = ",".join(h if h == "trial" else f"{h} (mm)" for h in text[0].split(","))
    rows = [",".join(c if k == 0 else repr(1000 * float(c)) for k, c in enumerate(r.split(","))) for r in text[1:]]
    (tmp_path / "mm.csv").write_text("\n".join([header, *rows]) + "\n")
    converted = io.read_arm_csv(tmp_path / "mm.csv", unit="m")
    np.testing.assert_allclose(converted.elbow, plain.elbow, atol=1e-12)
    (tmp_path / "in.csv").write_text(header.replace("(mm)", "(in)") + "\n" + rows[0] + "\n")
    with pytest.raises(ValueError, match="unknown length unit 'in'"):
        io.read_arm_csv(tmp_path / "in.csv")


def test_no_level_outside_the_tables_is_ever_shown_as_a_number():
    """Inside the tables' Zn range the spline can still overshoot (non-monotonic critical values
    are sorted, as interp1 does): the level shown then names the critical value Zn passed."""
    from studio.biomech.significance import critical_zn

    rng = np.random.default_rng(0)
    overshoots = 0
    for _ in range(300):
        n, cc = rng.uniform(5, 800), rng.uniform(0, 0.95)
        q = critical_zn(np.clip(n, 10, 500), min(cc, 0.9))
        zn = rng.uniform(0.5 * q.min(), 1.5 * q.max())
        v = table_verdict(n, zn, cc)
        overshoots += not 30 <= thesis_table_lookup(n, zn, cc).percent <= 99
        numbers = [float(x) for x in re.findall(r"(-?[0-9.]+) %", v.level)]
        assert all(30 <= x <= 99 for x in numbers), v.level
        assert v.percent is None or 30 <= v.percent <= 99
        assert v.similar == (zn < v.critical_zn) or v.percent is not None
    assert overshoots > 30  # the raw look-up does leave 30..99 % often
