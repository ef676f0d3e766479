"""The study folder: every number in numbers.json (stable bytes), tables as CSV, figures as SVG/PNG."""
import csv
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from studio.study import Chapter, Finding, StudyResult, child_seed, names, write_study  # noqa: E402


def _result():
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    return StudyResult(ours={"mae_n": np.float64(1.234567890123), "bad": float("nan")}, thesis={"mae_n": 1.8763},
                       rows=[{"quantity": "MAE (N)", "thesis": 1.8763, "ours": 1.2345678}],
                       figures={"fig": fig}, differences=["no real tremor"],
                       findings=[Finding("rho > 0", True, "0.5")], tables={"folds": [{"fold": 1, "mae": 2.0}]},
                       protocol={"demonstrations": 3})


def test_the_folder_holds_json_csv_svg_and_the_same_bytes_twice(tmp_path):
    chapter = Chapter("ch0", "test", lambda out, quick, seed: _result())
    write_study(tmp_path / "a", chapter, _result(), quick=True, seed=1)
    write_study(tmp_path / "b", chapter, _result(), quick=True, seed=1, wall_s=3.0)
    a, b = (tmp_path / "a" / "numbers.json").read_bytes(), (tmp_path / "b" / "numbers.json").read_bytes()
    assert a == b
    doc = json.loads(a)
    assert doc["ours"] == {"mae_n": 1.23456789, "bad": None} and doc["findings"][0]["holds"] is True
    with open(tmp_path / "a" / "table.csv") as fh:
        assert list(csv.DictReader(fh)) == [{"quantity": "MAE (N)", "thesis": "1.8763", "ours": "1.23457"}]
    assert (tmp_path / "a" / "tables" / "folds.csv").is_file()
    svg = (tmp_path / "a" / "figures" / "fig.svg").read_text()
    assert svg.startswith("<?xml") and svg == (tmp_path / "b" / "figures" / "fig.svg").read_text()
    assert (tmp_path / "a" / "figures" / "fig.png").stat().st_size > 0
    report = (tmp_path / "a" / "report.html").read_text()
    assert "no real tremor" in report and "1.8763" in report and "figures/fig.svg" in report


def test_child_seeds_are_stable_and_independent():
    assert child_seed(3, "demo", 1) == child_seed(3, "demo", 1)
    assert len({child_seed(3, "demo", i) for i in range(20)} | {child_seed(4, "demo", 1)}) == 21


def test_chapters_are_found_by_module_name():
    assert all(n.startswith("ch") for n in names())
