"""The consecutive (impedance) and SEDS modes of `rehab-studio learn` / `reproduce`, and bad input."""

import json

import numpy as np
import pytest
from scipy.stats import multivariate_normal

import lfd
from studio.cli import main

GOAL_Y = 0.2  # m, the drawer fully open
ENVIRONMENT = 100.0  # N/m, drawer spring + patient spring
HEADER = ("time (s),robot.position[0] (mm),robot.position[1] (mm),robot.position[2] (mm),"
          "sensor.force[0] (N),sensor.force[1] (N),sensor.force[2] (N)")


def therapist_stiffness(y):
    """The therapist pushes gently at first, harder past 10 cm (N/m)."""
    return np.where(y < 0.1, 300.0, 800.0)


def write_drawer(path, rng, stiffness, y_end, n=400):
    """Positions in mm and springs about the goal (eq. 5.4): f = K(x) (x_f - x) plus sensor noise."""
    t = np.linspace(0, 4, n)
    position = np.c_[0.005 * np.sin(t), y_end * (1 - np.exp(-1.5 * t)), 0.003 * np.cos(t)]
    position[:, 1] += 0.0005 * rng.standard_normal(n)
    force = stiffness(position[:, 1])[:, None] * (goal() - position) + 0.05 * rng.standard_normal(position.shape)
    rows = [",".join(f"{v:.9g}" for v in row) for row in np.c_[t, position * 1000, force]]
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    return path


def goal():
    return np.array([0.005 * np.sin(4), GOAL_Y * (1 - np.exp(-6)), 0.003 * np.cos(4)])


@pytest.fixture(scope="module")
def drawer(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drawer")
    rng = np.random.default_rng(3)
    assisted = [write_drawer(folder / f"A{i}.csv", rng, lambda y: ENVIRONMENT + therapist_stiffness(y), GOAL_Y)
                for i in range(3)]
    unassisted = [write_drawer(folder / f"U{i}.csv", rng, lambda y: np.full_like(y, ENVIRONMENT), 0.15)
                  for i in range(3)]
    return folder, assisted, unassisted


def consecutive_args(drawer, *extra, position="robot.position", force="sensor.force"):
    folder, assisted, unassisted = drawer
    return ["learn", "--mode", "consecutive", "--assisted", *map(str, assisted), "--unassisted",
            *map(str, unassisted), "--position", position, "--force", force, *extra]


def expected_wls_stiffness(mixture, X, true_stiffness_y):
    """Appendix D.2's per-component WLS on noise-free springs, from scipy densities: independent of lfd."""
    density = np.array([p * multivariate_normal(m, c).pdf(X)
                        for p, m, c in zip(mixture.priors, mixture.means, mixture.covariances)]).T
    w = density / density.sum(axis=1, keepdims=True)
    dy = goal()[1] - X[:, 1]
    return (w.T @ (true_stiffness_y * dy * dy)) / (w.T @ (dy * dy))


def test_consecutive_mode_learns_the_therapist_stiffness(drawer, tmp_path, capsys):
    model_path = tmp_path / "impedance.json"
    assert main(consecutive_args(drawer, "-k", "6", "-o", str(model_path), "--json")) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["kind"] == "impedance" and result["n_components"] == 6
    assert result["n_demonstrations"] == {"assisted": 3, "unassisted": 3}
    assert result["stiffness_unit"] == "N/m" and result["n_samples"] == 600
    np.testing.assert_allclose(result["goal"], goal(), atol=1e-3)  # mean of the assisted endpoints

    model = lfd.load_model(model_path)
    assert model.kind == "impedance" and model.mapping.units == ("m",) * 3 + ("N",) * 3
    assert model.training["demonstrations"]["unassisted"] == [str(p) for p in drawer[2]]
    impedance = model.behaviour
    assisted = np.vstack([lfd.read_demonstration(p).resample(100)["robot.position"].values for p in drawer[1]])
    unassisted = np.vstack([lfd.read_demonstration(p).resample(100)["robot.position"].values for p in drawer[2]])
    k_a = expected_wls_stiffness(impedance.mixture, assisted, ENVIRONMENT + therapist_stiffness(assisted[:, 1]))
    k_na = expected_wls_stiffness(impedance.mixture, unassisted, np.full(len(unassisted), ENVIRONMENT))
    np.testing.assert_allclose(impedance.stiffness[:, 1], k_a - k_na, rtol=0.05)
    assert impedance.stiffness[:, 1].min() < 350 and impedance.stiffness[:, 1].max() > 750  # both regions found


def test_reproduce_an_impedance_model_over_a_recorded_position(drawer, tmp_path, capsys):
    model_path, out_csv = tmp_path / "impedance.json", tmp_path / "force.csv"
    assert main(consecutive_args(drawer, "-k", "6", "-o", str(model_path))) == 0
    assert "impedance model" in capsys.readouterr().out
    assert main(["reproduce", str(model_path), str(drawer[1][0]), "--output", str(out_csv), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["kind"] == "impedance" and result["n_samples"] == 400
    along_y = result["outputs"][1]
    assert along_y["name"] == "sensor.force[1]" and along_y["unit"] == "N"
    # the modelled net force f_T + f_NA follows the assisted demonstration's sensed force (Fig. 5.8)
    assert along_y["comparison"]["correlation"] > 0.95

    written = lfd.read_demonstration(out_csv)
    position = lfd.read_demonstration(drawer[1][0])["robot.position"].values
    impedance = lfd.load_model(model_path).behaviour
    np.testing.assert_allclose(written["therapist_force"].values, impedance.force(position), rtol=1e-9, atol=1e-9)
    w = impedance.weights(position)  # eq. 5.6 by hand
    np.testing.assert_allclose(written["therapist_force"].values,
                               (w @ impedance.stiffness) * (impedance.goal - position), rtol=1e-9, atol=1e-9)
    assert along_y["max_abs"] == pytest.approx(np.abs(written["therapist_force"].values[:, 1]).max())

    assert main(["reproduce", str(model_path), str(drawer[2][0])]) == 0
    assert "therapist force f_T" in capsys.readouterr().out


def test_consecutive_mode_on_one_axis_with_auto_k(drawer, tmp_path, capsys):
    model_path = tmp_path / "y.json"
    args = consecutive_args(drawer, "-k", "auto", "-o", str(model_path), "--json",
                            position="robot.position[1]", force="sensor.force[1]")
    assert main(args) == 0
    result = json.loads(capsys.readouterr().out)
    best = min(result["sweep"], key=lambda row: row["bic"])
    assert result["n_components"] == best["n_components"]
    assert lfd.load_model(model_path).behaviour.stiffness.shape == (best["n_components"], 1)


def write_spiral(path, start, n=300):
    target = np.array([0.4, 0.3])
    t = np.linspace(0, 4, n)
    x, rows = np.array(start, dtype=float), []
    for _ in t:
        rows.append(x.copy())
        r = x - target
        x = x + t[1] * np.array([-1.5 * r[0] - r[1], r[0] - 1.5 * r[1]])
    lines = [",".join(f"{v:.10g}" for v in row) for row in np.c_[t, np.array(rows)]]
    path.write_text("\n".join(["time (s),hand[0] (m),hand[1] (m)", *lines]) + "\n")
    return path


def test_seds_mode_learns_a_stable_motion_and_reproduces_it(tmp_path, capsys):
    demos = [write_spiral(tmp_path / f"S{i}.csv", s) for i, s in enumerate(([0.1, 0.5], [0.0, 0.1], [0.6, 0.0]))]
    model_path = tmp_path / "seds.json"
    assert main(["learn", "--mode", "seds", *map(str, demos), "--position", "hand", "-k", "3",
                 "-o", str(model_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["kind"] == "seds" and result["stability"]["n_converged"] == 100
    np.testing.assert_allclose(result["target"], [0.4, 0.3], atol=2e-3)
    model = lfd.load_model(model_path)
    assert model.mapping.outputs == ("hand.dot[0]", "hand.dot[1]") and model.mapping.units[2:] == ("m/s", "m/s")
    assert lfd.check_stability(model.behaviour, n_starts=20).stable

    assert main(["reproduce", str(model_path), str(demos[1]), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["rollout"]["final_distance_to_target"] < 0.01
    for out in result["outputs"]:
        assert out["comparison"]["correlation"] > 0.99


# --- bad input: exit 2, one line on stderr naming the file or field -------------------------------

BAD_FILES = {
    "nan.csv": "time,hand[0] (m),hand[1] (m)\n0,1,1\n1,nan,2\n2,3,3\n",
    "units.csv": "time,hand[0] (furlong),hand[1] (furlong)\n0,1,1\n1,2,2\n2,3,3\n",
    "empty.csv": "",
    "header.csv": "time,hand]0\n0,1\n1,2\n",
    "nohand.csv": "time,foot (m)\n0,1\n1,2\n2,3\n",
    "short.csv": "time,hand[0] (m),hand[1] (m)\n0,1,1\n1,2,2\n2,3,3\n",
    "still.csv": "time,hand[0] (m),hand[1] (m)\n0,1,1\n1,1,1\n2,1,1\n3,1,1\n",
    "model.json": '{"format": "rehab-studio.lfd-model", "version": 2, "kind": "spline"}',
}


@pytest.fixture
def files(tmp_path):
    for name, text in BAD_FILES.items():
        (tmp_path / name).write_text(text)
    rng = np.random.default_rng(0)
    (tmp_path / "garbage.csv").write_bytes(rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    (tmp_path / "garbage.json").write_bytes(rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    (tmp_path / "garbage.npz").write_bytes(rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
    write_spiral(tmp_path / "S0.csv", [0.1, 0.5])
    force_csv = "time,robot.position (m),sensor.force (N)\n" + "\n".join(f"{t},{t},{1 - t}" for t in range(5))
    (tmp_path / "A.csv").write_text(force_csv + "\n")
    (tmp_path / "U.csv").write_text(force_csv.replace("sensor.force (N)", "sensor.force (N/m)") + "\n")
    return tmp_path


SEDS = ["learn", "--mode", "seds", "--position", "hand"]
GMR = ["--inputs", "hand[0]", "--outputs", "hand[1]"]


@pytest.mark.parametrize("args, names", [
    (["learn", "{d}/nan.csv", *GMR], ["nan.csv", "hand[0]", "finite"]),
    (["learn", "{d}/units.csv", *GMR], ["units.csv", "'hand'", "furlong"]),
    (["learn", "{d}/empty.csv", *GMR], ["empty.csv", "empty file"]),
    (["learn", "{d}/garbage.csv", *GMR], ["garbage.csv", "UTF-8"]),
    (["learn", "{d}/garbage.npz", *GMR], ["garbage.npz", "npz"]),
    (["learn", "{d}/header.csv", *GMR], ["header.csv", "header column 2"]),
    (["learn", "{d}/nohand.csv", *GMR], ["nohand.csv", "'hand[0]'"]),
    (["learn", "{d}/short.csv", *GMR, "-k", "12", "--samples", "5"], ["-k", "12 Gaussians", "5"]),
    (["learn", "{d}/S0.csv", *GMR, "-k", "2", "--cross-validate"], ["--cross-validate", "2 DEMO"]),
    (["learn", "{d}/S0.csv", *GMR, "--reg", "0"], ["reg"]),
    (["learn", "{d}/S0.csv", *GMR, "--seed", "-3"], ["seed"]),
    (["learn", "{d}/S0.csv", "--inputs", "hand[0]"], ["--outputs"]),
    (["learn", "{d}/S0.csv", *GMR, "--force", "f"], ["--force", "--mode simultaneous"]),
    ([*SEDS, "{d}/S0.csv", "-k", "500"], ["-k", "500"]),
    ([*SEDS, "{d}/still.csv", "-k", "2", "-o", "{d}/never.json"], ["DEMO", "0 of 100 random starts"]),
    ([*SEDS[:3], "{d}/S0.csv"], ["--position"]),
    ([*SEDS, "{d}/S0.csv", "--velocity", "hand[0]"], ["distinct"]),
    (["learn", "--mode", "consecutive", "--assisted", "{d}/A.csv", "--position", "robot.position",
      "--force", "sensor.force"], ["--unassisted"]),
    (["learn", "--mode", "consecutive", "--assisted", "{d}/A.csv", "--unassisted", "{d}/U.csv", "--position",
      "robot.position", "--force", "sensor.force", "-k", "1"], ["U.csv", "sensor.force", "'N/m'", "'N'"]),
    (["learn", "--mode", "consecutive", "--assisted", "{d}/A.csv", "--unassisted", "{d}/A.csv", "--position",
      "robot.position"], ["--force"]),
    (["reproduce", "{d}/model.json", "{d}/S0.csv"], ["model.json", "kind"]),
    (["reproduce", "{d}/garbage.json", "{d}/S0.csv"], ["garbage.json", "UTF-8"]),
    (["reproduce", "{d}/empty.csv", "{d}/S0.csv"], ["empty.csv", "JSON"]),
    (["reproduce", "{d}/missing.json", "{d}/S0.csv"], ["missing.json"]),
])
def test_bad_input_exits_2_with_one_line(files, capsys, args, names):
    assert main([a.format(d=files) for a in args]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rehab-studio ") and "error:" in lines[0], captured.err
    assert "internal error" not in lines[0] and "Traceback" not in captured.err
    for name in names:
        assert name in lines[0]
    assert not (files / "never.json").exists()  # nothing written for a rejected model


@pytest.fixture(scope="module")
def gmr_model(tmp_path_factory):
    folder = tmp_path_factory.mktemp("gmr")
    write_spiral(folder / "S0.csv", [0.1, 0.5])
    write_spiral(folder / "S1.csv", [0.0, 0.1])
    model = folder / "gmr.json"
    assert main(["learn", str(folder / "S0.csv"), str(folder / "S1.csv"), *GMR, "-k", "3", "-o", str(model)]) == 0
    return model


@pytest.mark.parametrize("recording, names", [
    ("nan.csv", ["nan.csv", "finite"]),
    ("units.csv", ["units.csv", "furlong"]),
    ("empty.csv", ["empty.csv"]),
    ("garbage.csv", ["garbage.csv"]),
    ("nohand.csv", ["nohand.csv", "hand[0]"]),
    ("A.csv", ["A.csv", "hand[0]"]),
])
def test_reproduce_rejects_bad_recordings(files, gmr_model, capsys, recording, names):
    capsys.readouterr()
    assert main(["reproduce", str(gmr_model), str(files / recording)]) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and "internal error" not in line
    for name in names:
        assert name in line


def test_one_demonstration_is_enough_to_learn(files, tmp_path, capsys):
    model = tmp_path / "one.json"
    assert main(["learn", str(files / "S0.csv"), *GMR, "-k", "2", "-o", str(model), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_demonstrations"] == 1
    assert main(["reproduce", str(model), str(files / "S0.csv")]) == 0


def test_help_documents_the_modes_and_the_regularisation_units(capsys):
    with pytest.raises(SystemExit):
        main(["learn", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for phrase in ("--mode {simultaneous,consecutive,seds}", "--assisted", "--unassisted", "--position",
                   "--force", "--reg", "1 cm", "mm"):
        assert phrase in text
