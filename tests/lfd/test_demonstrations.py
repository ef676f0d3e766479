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
