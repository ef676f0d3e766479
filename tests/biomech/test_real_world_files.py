"""Motion-capture files as common tools write them: the readers take them without hand edits."""
import ezc3d
import numpy as np
import pytest

from studio.biomech import io

NAMES = ["R.Toe", "L.Heel", "Sacrum"]


def _truth(frames: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (frames, len(NAMES), 3))  # metres


def _trc(truth, *, rate, unit, sep_pad="\t", value_pad=None, eol="\n", first_line_path="walk.trc", missing=(),
         trailing="", cut_after_visible=False, nan_word=""):
    scale = {"mm": 1000.0, "m": 1.0, "millimeters": 1000.0, "cm": 100.0}[unit]
    frames = len(truth)
    rows = [f"PathFileType\t4\t(X/Y/Z)\t{first_line_path}",
            sep_pad.join(["DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
                          "OrigDataStartFrame", "OrigNumFrames"]),
            (value_pad or sep_pad).join([f"{rate:g}", f"{rate:g}", str(frames), str(len(NAMES)), unit, f"{rate:g}", "1",
                          str(frames)]),
            "Frame#\tTime\t" + "\t\t\t".join(NAMES) + "\t\t" + trailing,
            "\t\t" + "\t".join(f"{a}{k + 1}" for k in range(len(NAMES)) for a in "XYZ") + trailing, ""]
    for f in range(frames):
        cells = [str(f + 1), f"{f / rate:.5f}"]
        for m in range(len(NAMES)):
            if (f, m) in missing:
                cells += [nan_word] * 3
            else:
                cells += [f"{v * scale:.6f}" for v in truth[f, m]]
        if cut_after_visible:
            while cells and cells[-1] == "":
                cells.pop()
        rows.append("\t".join(cells) + trailing)
    return eol.join(rows) + eol


def _expected(truth, missing):
    out = truth.copy()
    for f, m in missing:
        out[f, m] = np.nan
    return out


def _check(markers, rate, truth, missing, expected_rate):
    assert rate == expected_rate
    assert list(markers) == NAMES
    want = _expected(truth, missing)
    for m, name in enumerate(NAMES):
        np.testing.assert_allclose(markers[name], want[:, m], atol=2e-6, equal_nan=True)


@pytest.mark.parametrize("style", [
    dict(rate=100, unit="mm", eol="\r\n", first_line_path=r"C:\Users\lab\Vicon\Session 1\walk01.trc",
         sep_pad="\t\t", trailing="\t", missing={(3, 1), (4, 1)}),
    dict(rate=60, unit="mm", sep_pad="   ", missing={(0, 2)}, nan_word="NaN"),
    dict(rate=200, unit="m", sep_pad=" \t ", trailing="\t\t", missing={(7, 0)}),
    dict(rate=120, unit="millimeters", missing={(2, 2), (5, 2)}, cut_after_visible=True),
    dict(rate=150, unit="cm", sep_pad="\t \t"),
    dict(rate=90, unit="mm", sep_pad="\t\t\t", value_pad="\t"),  # keys padded, values not
])
def test_trc_quirks_of_common_tools(tmp_path, style):
    truth = _truth(12)
    missing = style.get("missing", set())
    path = tmp_path / "quirky.trc"
    path.write_text(_trc(truth, **style), encoding="utf-8", newline="")
    markers, rate = io.read_trc(path)
    _check(markers, rate, truth, missing, style["rate"])


def test_trc_with_a_byte_order_mark_and_a_latin1_path(tmp_path):
    truth = _truth(6, seed=1)
    text = _trc(truth, rate=100, unit="mm", first_line_path=r"D:\Données\marche.trc")
    (tmp_path / "bom.trc").write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    (tmp_path / "latin1.trc").write_bytes(text.encode("latin-1"))
    for name in ("bom.trc", "latin1.trc"):
        markers, rate = io.read_trc(tmp_path / name)
        _check(markers, rate, truth, set(), 100)


def test_trc_names_the_row_and_column_of_a_bad_cell(tmp_path):
    lines = _trc(_truth(4), rate=100, unit="mm").splitlines()
    cells = lines[7].split("\t")
    cells[5] = "1.2.3"
    lines[7] = "\t".join(cells)
    path = tmp_path / "bad.trc"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(io.BiomechInputError, match=r"row 8, column 'L.Heel.X'"):
        io.read_trc(path)


@pytest.mark.parametrize("rate, unit, scale", [(60.0, "mm", 1000.0), (200.0, "m", 1.0)])
def test_c3d_occluded_markers_dotted_names_and_units(tmp_path, rate, unit, scale):
    truth = _truth(10, seed=2)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(n + "  " for n in NAMES)  # space-padded labels
    c["parameters"]["POINT"]["UNITS"]["value"] = (unit,)
    points = np.ones((4, len(NAMES), len(truth)))
    points[:3] = truth.transpose(2, 1, 0) * scale
    points[:3, 1, 4] = np.nan
    c["data"]["points"] = points
    path = tmp_path / "trial.c3d"
    c.write(str(path))
    markers, got_rate = io.read_c3d(path)
    _check(markers, got_rate, truth, {(4, 1)}, rate)
