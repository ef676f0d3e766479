"""Marker files in (CSV, TRC, C3D) and clear errors for malformed ones."""

import numpy as np
import pytest

from studio.biomech import io


def _markers(rng, frames=50):
    return {"toe": rng.normal(size=(frames, 3)), "tm0": rng.normal(size=(frames, 3))}


def test_trc_round_trip_converts_mm_to_m(tmp_path):
    rng = np.random.default_rng(0)
    m = _markers(rng)
    io.write_trc(tmp_path / "a.trc", m, 100.0, unit="mm")
    text = (tmp_path / "a.trc").read_text()
    assert "\tmm\t" in text
    back, rate = io.read_trc(tmp_path / "a.trc")
    assert rate == 100.0 and list(back) == ["toe", "tm0"]
    np.testing.assert_allclose(back["toe"], m["toe"], atol=1e-9)


def test_c3d_round_trip(tmp_path):
    rng = np.random.default_rng(1)
    m = _markers(rng)
    io.write_c3d(tmp_path / "a.c3d", m, 120.0)
    back, rate = io.read_markers(tmp_path / "a.c3d")
    assert rate == 120.0
    np.testing.assert_allclose(back["tm0"], m["tm0"], atol=1e-6)


def test_csv_errors_name_file_row_and_column(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("x,y,z\n1,2,3\n4,five,6\n")
    with pytest.raises(io.BiomechInputError, match=r"s.csv: row 3, column 'y': not a number"):
        io.read_points_csv(p)
    p.write_text("1,2,3\n4,5\n")
    with pytest.raises(ValueError, match=r"row 2: has 2 columns, expected 3"):
        io.read_points_csv(p)
    p.write_text("x,y\n1,inf\n")
    with pytest.raises(ValueError, match="must be finite"):
        io.read_points_csv(p)
    p.write_text("trial,hand_x\n1,2\n")
    with pytest.raises(ValueError, match="missing column 'hand_y'"):
        io.read_arm_csv(p)
    np.testing.assert_array_equal(io.read_points_csv(_write(tmp_path, "1,2\n3,4\n")), [[1, 2], [3, 4]])


def _write(tmp_path, text):
    p = tmp_path / "ok.csv"
    p.write_text(text)
    return p


def test_trc_errors(tmp_path):
    p = tmp_path / "bad.trc"
    p.write_text("hello\n" * 6)
    with pytest.raises(ValueError, match="row 1: not a TRC file"):
        io.read_trc(p)


def test_csv_table_converts_every_header_unit_and_refuses_unknown_ones(tmp_path):
    # recordings exported as CSV carry time and force columns next to positions
    path = tmp_path / "t.csv"
    path.write_text("time (ms),hand_x (mm),force (kN),angle (deg)\n0,1000,0.5,180\n10,2000,1.5,90\n")
    table = io.read_csv_table(path)
    np.testing.assert_allclose(table["time"], [0.0, 0.01])
    np.testing.assert_allclose(table["hand_x"], [1.0, 2.0])
    np.testing.assert_allclose(table["force"], [500.0, 1500.0])
    np.testing.assert_allclose(table["angle"], [np.pi, np.pi / 2])
    path.write_text("time (fortnight),x (m)\n0,1\n")
    with pytest.raises(io.BiomechInputError, match="column 'time'.*'fortnight'"):
        io.read_csv_table(path)
    path.write_text("time (s),hand_x (N)\n0,1\n")
    with pytest.raises(io.BiomechInputError, match="column 'hand_x'.*unknown length unit 'N'"):
        io.read_csv_table(path)
