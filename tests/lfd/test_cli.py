import json

import numpy as np
import pytest

import lfd
from studio.cli import main


def write_demo(path, rng, speed, n=300):
    """Patient lifts; the therapist's height is a known function of patient position and velocity."""
    t = np.linspace(0, 3, n)
    patient = 0.2 * np.sin(speed * t)
    velocity = 0.2 * speed * np.cos(speed * t)
    therapist = 0.5 * patient - 0.1 * velocity + 0.002 * rng.standard_normal(n)
    demo = lfd.Demonstration.from_arrays(t, {"patient.position": patient * 1000, "therapist.position": therapist * 1000})
    lfd.write_demonstration(path, demo)
    text = path.read_text().splitlines()
    text[0] = "time (s),patient.position (mm),therapist.position (mm)"  # the thesis's units, converted on read
    path.write_text("\n".join(text) + "\n")
    return path


@pytest.fixture
def demos(tmp_path):
    rng = np.random.default_rng(0)
    return [write_demo(tmp_path / f"demo{i}.csv", rng, speed) for i, speed in enumerate((1.0, 1.5, 2.0))]


def test_learn_then_reproduce(tmp_path, demos, capsys):
    model = tmp_path / "model.json"
    code = main(["learn", *map(str, demos), "--inputs", "patient.position,patient.position.dot",
                 "--outputs", "therapist.position", "-k", "6", "-o", str(model), "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_components"] == 6 and result["n_samples"] == 300
    loaded = lfd.load_model(model)
    assert loaded.mapping.units == ("m", "m/s", "m")

    out_csv = tmp_path / "out.csv"
    code = main(["reproduce", str(model), str(demos[1]), "--output", str(out_csv), "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    comparison = result["outputs"][0]["comparison"]
    assert comparison["mae"] < 0.005 and comparison["correlation"] > 0.99  # metres
    reproduced = lfd.read_demonstration(out_csv)
    assert reproduced["therapist.position"].values.shape == (300, 1)

    assert main(["reproduce", str(model), str(demos[0])]) == 0
    assert "variance mean" in capsys.readouterr().out


def test_learn_with_cross_validation(tmp_path, demos, capsys):
    args = ["learn", *map(str, demos), "--inputs", "patient.position,patient.position.dot", "--outputs",
            "therapist.position", "-k", "6", "-o", str(tmp_path / "m.json"), "--cross-validate"]
    assert main(args + ["--labels", "slow,mid,fast", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)["cross_validation"]
    assert [f["label"] for f in result["folds"]] == ["slow", "mid", "fast"]
    assert 0 < result["by_label"]["mid"]["therapist.position"] < 0.02  # interpolating between speeds
    assert main(args) == 0
    assert "leave-one-out MAE" in capsys.readouterr().out
    assert main(args + ["--labels", "a,b"]) == 2


def test_learn_auto_k(tmp_path, demos, capsys):
    model = tmp_path / "m.json"
    assert main(["learn", *map(str, demos), "--inputs", "patient.position", "--outputs", "therapist.position",
                 "-k", "auto", "-o", str(model), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert [row["n_components"] for row in result["sweep"]] == list(range(1, 16))
    best = min(result["sweep"], key=lambda row: row["bic"])
    assert result["n_components"] == best["n_components"]


@pytest.mark.parametrize("make_args, message", [
    (lambda d, t: ["learn", str(d[0]), "--inputs", "nope", "--outputs", "therapist.position", "-o", str(t / "m.json")],
     "signal 'nope'"),
    (lambda d, t: ["learn", str(d[0]), "--inputs", "patient.position", "--outputs", "therapist.position", "-k", "x"],
     "-k"),
    (lambda d, t: ["learn", str(t / "missing.csv"), "--inputs", "a", "--outputs", "b"], "missing.csv"),
    (lambda d, t: ["reproduce", str(d[0]), str(d[0])], "not valid JSON"),
])
def test_invalid_input_exits_2(tmp_path, demos, capsys, make_args, message):
    assert main(make_args(demos, tmp_path)) == 2
    assert message in capsys.readouterr().err


def test_reproduce_rejects_mismatched_units(tmp_path, demos, capsys):
    model = tmp_path / "model.json"
    assert main(["learn", *map(str, demos), "--inputs", "patient.position", "--outputs", "therapist.position",
                 "-k", "3", "-o", str(model)]) == 0
    bad = tmp_path / "bad.csv"
    bad.write_text("time,patient.position (N)\n0,1\n1,2\n")
    capsys.readouterr()
    assert main(["reproduce", str(model), str(bad)]) == 2
    assert "does not match the model's 'm'" in capsys.readouterr().err
