import numpy as np
import pytest

import lfd


def test_resampling_is_exact_for_cubics_and_covers_the_common_span():
    t_fast = np.linspace(0.0, 2.0, 2001)
    t_slow = np.linspace(0.1, 1.9, 37)  # a slower clock, e.g. a tracker
    cubic = lambda t: 2 * t ** 3 - t ** 2 + 0.5
    demo = lfd.Demonstration({"a": lfd.Signal(t_fast, cubic(t_fast)), "b": lfd.Signal(t_slow, np.c_[t_slow, -t_slow])})
    out = demo.resample(100)
    grid = np.linspace(0.1, 1.9, 100)
    np.testing.assert_allclose(out["a"].time, grid)
    np.testing.assert_allclose(out["a"].values[:, 0], cubic(grid), atol=1e-10)
    np.testing.assert_allclose(out["b"].values, np.c_[grid, -grid], atol=1e-12)


def test_filtered_derivative_of_a_noisy_sine():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 4, 4001)  # 1 kHz
    noisy = np.sin(2 * np.pi * 0.5 * t) + 1e-3 * rng.standard_normal(t.size)
    rate = lfd.filtered_derivative(t, noisy, cutoff_hz=10.0)[:, 0]
    exact = np.pi * np.cos(2 * np.pi * 0.5 * t)
    inner = slice(200, -200)  # away from the filter's edge transients
    assert np.max(np.abs(rate[inner] - exact[inner])) < 0.02 * np.pi
    raw = np.gradient(noisy, t)
    assert np.std(raw[inner] - exact[inner]) > 10 * np.std(rate[inner] - exact[inner])


def test_mapping_expands_vector_signals_and_derivatives():
    t = np.linspace(0, 1, 50)
    demo = lfd.Demonstration.from_arrays(t, {"patient.position": np.c_[t, 2 * t, 3 * t], "therapist.position": t ** 2},
                                         units={"patient.position": "m", "therapist.position": "m"})
    X, mapping = lfd.simultaneous([demo, demo], ["patient.position[1]", "patient.position.dot[1]"],
                                  ["therapist.position"], n_samples=20)
    assert mapping.columns == ("patient.position[1]", "patient.position.dot[1]", "therapist.position")
    assert mapping.units == ("m", "m/s", "m")
    assert X.shape == (40, 3)
    np.testing.assert_allclose(X[:20, 1], 2.0, rtol=2e-3)  # derivative of 2t (filter edges)
    _, whole = lfd.simultaneous([demo], ["patient.position"], ["therapist.position"])
    assert whole.inputs == ("patient.position[0]", "patient.position[1]", "patient.position[2]")
    assert whole.output_indices == [3]


def test_csv_round_trip_and_unit_conversion(tmp_path):
    path = tmp_path / "demo.csv"
    path.write_text("time (ms),patient.position[0] (mm),patient.position[1] (mm),force (N)\n"
                    "0,10,20,1.5\n10,11,21,1.6\n20,12,22,1.7\n")
    demo = lfd.read_demonstration(path)
    np.testing.assert_allclose(demo["patient.position"].time, [0.0, 0.01, 0.02])
    np.testing.assert_allclose(demo["patient.position"].values, [[0.010, 0.020], [0.011, 0.021], [0.012, 0.022]])
    assert demo["patient.position"].unit == "m" and demo["force"].unit == "N"
    lfd.write_demonstration(tmp_path / "copy.csv", demo)
    again = lfd.read_demonstration(tmp_path / "copy.csv")
    np.testing.assert_allclose(again["patient.position"].values, demo["patient.position"].values)
    assert again["patient.position"].unit == "m"


def test_npz_reading_without_pickle(tmp_path):
    t = np.linspace(0, 1, 10)
    np.savez(tmp_path / "rec.npz", time=t, x=np.c_[t, t], **{"unit:x": np.array("mm")})
    demo = lfd.read_demonstration(tmp_path / "rec.npz")
    np.testing.assert_allclose(demo["x"].values, np.c_[t, t] * 1e-3)
    np.savez(tmp_path / "obj.npz", time=t, x=np.array([{"a": 1}] * 10, dtype=object))
    with pytest.raises(lfd.LfdInputError, match="objects"):
        lfd.read_demonstration(tmp_path / "obj.npz")


@pytest.mark.parametrize("text, message", [
    ("", "empty file"),
    ("a,b\n1,2\n2,3\n", "needs a 'time' column"),
    ("time,a\n0,1\n1,x\n", r"line 3, column 'a': 'x' is not a number"),
    ("time,a\n0,1\n1,2,3\n", "line 3: has 3 fields"),
    ("time,a\n0,1\n0,2\n", "strictly increasing"),
    ("time,a\n0,1\n", "at least 2 samples"),
    ("time,a[0],a[2]\n0,1,2\n1,2,3\n", "signal 'a': columns must be"),
    ("time,a,a\n0,1,2\n1,2,3\n", "distinct"),
    ("time (kg),a\n0,1\n1,2\n", "unit must be s or ms"),
    ("time,a\n0,nan\n1,2\n", "finite"),
])
def test_malformed_csv_is_rejected(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(lfd.LfdInputError, match=message):
        lfd.read_demonstration(path)


def test_unknown_signal_and_file_type(tmp_path):
    demo = lfd.Demonstration.from_arrays([0.0, 1.0], {"a": [0.0, 1.0]})
    with pytest.raises(lfd.LfdInputError, match="signal 'b'"):
        demo.resolve("b")
    with pytest.raises(lfd.LfdInputError, match="out of range"):
        demo.resolve("a[3]")
    with pytest.raises(lfd.LfdInputError, match="unsupported file type"):
        lfd.read_demonstration(tmp_path / "x.txt")


@pytest.mark.parametrize("text, message", [
    ("time,a (furlong)\n0,1\n1,2\n", "column 'a': unit 'furlong': not known"),
    ("time (h),a\n0,1\n1,2\n", "column 'time': unit 'h': not known"),
    ("time,a]b\n0,1\n1,2\n", "header column 2 'a]b'"),
    ("time,a,b\n0,1,2\n1,2,inf\n", "sample 2, column 'b': must be finite"),
])
def test_unknown_units_broken_headers_and_non_finite_cells_are_named(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(lfd.LfdInputError, match=message):
        lfd.read_demonstration(path)


def test_si_units_and_their_compounds_are_kept(tmp_path):
    path = tmp_path / "demo.csv"
    path.write_text("time (s),k (N/m),a (m/s^2),d (N*s/m),w (rad/s),r\n0,1,2,3,4,5\n1,1,2,3,4,5\n")
    demo = lfd.read_demonstration(path)
    assert [demo[n].unit for n in "kadwr"] == ["N/m", "m/s^2", "N*s/m", "rad/s", ""]


def test_binary_garbage_and_spreadsheet_bom(tmp_path):
    garbage = tmp_path / "garbage.csv"
    garbage.write_bytes(bytes(range(128, 256)) * 20)
    with pytest.raises(lfd.LfdInputError, match="garbage.csv: not a UTF-8 text CSV"):
        lfd.read_demonstration(garbage)
    with pytest.raises(lfd.LfdInputError, match="garbage.npz: not a readable npz"):
        (tmp_path / "garbage.npz").write_bytes(bytes(range(256)) * 20)
        lfd.read_demonstration(tmp_path / "garbage.npz")
    bom = tmp_path / "excel.csv"
    bom.write_bytes(b"\xef\xbb\xbftime (s),a (mm)\n0,1\n1,2\n")  # what spreadsheets save as "CSV UTF-8"
    np.testing.assert_allclose(lfd.read_demonstration(bom)["a"].values[:, 0], [0.001, 0.002])


def test_demonstrations_must_agree_on_units():
    t = np.linspace(0, 1, 30)
    metres = lfd.Demonstration.from_arrays(t, {"x": t, "f": t}, units={"x": "m", "f": "N"}, source="one.csv")
    other = lfd.Demonstration.from_arrays(t, {"x": t, "f": t}, units={"x": "m", "f": "N/m"}, source="two.csv")
    with pytest.raises(lfd.LfdInputError, match="two.csv: signal 'f': unit 'N/m' differs .* 'N'"):
        lfd.simultaneous([metres, other], ["x"], ["f"])
    with pytest.raises(lfd.LfdInputError, match="two.csv: signal 'f'"):
        lfd.consecutive([metres], [other], position="x", force="f")


def test_consecutive_uses_the_mapping_and_the_resampled_signals():
    t = np.linspace(0, 2, 50)
    demos = [lfd.Demonstration.from_arrays(t, {"x": np.c_[t, s * t], "f": np.c_[-t, t]}, units={"x": "m", "f": "N"})
             for s in (1.0, 2.0)]
    diff = lfd.consecutive(demos, demos[:1], position="x", force="f", n_samples=20)
    assert diff.mapping.inputs == ("x[0]", "x[1]") and diff.mapping.outputs == ("f[0]", "f[1]")
    assert diff.mapping.units == ("m", "m", "N", "N")
    grid = np.linspace(0, 2, 20)
    np.testing.assert_allclose(diff.assisted[0], np.vstack([np.c_[grid, grid], np.c_[grid, 2 * grid]]), atol=1e-12)
    np.testing.assert_allclose(diff.assisted[1], np.vstack([np.c_[-grid, grid]] * 2), atol=1e-12)
    np.testing.assert_allclose(diff.goal, [2.0, 3.0])  # mean of the assisted endpoints (2, 2) and (2, 4)
    with pytest.raises(lfd.LfdInputError, match="same width"):
        lfd.consecutive(demos, demos, position="x", force="f[0]")
