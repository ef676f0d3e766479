import json

import numpy as np
import pytest

import lfd


@pytest.fixture
def model(random_mixture):
    mixture = random_mixture(np.random.default_rng(0), 3, 3)
    mapping = lfd.SignalMapping(("patient.position", "patient.velocity"), ("therapist.position",), ("m", "m/s", "m"))
    return lfd.LearntModel(mixture, mapping, {"demonstrations": ["a.csv"], "n_components": 3, "reg": 1e-4})


def test_round_trip(tmp_path, model):
    path = tmp_path / "model.json"
    lfd.save_model(path, model)
    loaded = lfd.load_model(path)
    for name in ("priors", "means", "covariances"):
        np.testing.assert_array_equal(getattr(loaded.mixture, name), getattr(model.mixture, name))
    assert loaded.mapping == model.mapping
    assert loaded.training["demonstrations"] == ["a.csv"] and "created" in loaded.training
    x = np.array([0.1, -0.2])
    np.testing.assert_array_equal(loaded.gmr().predict(x)[0], model.gmr().predict(x)[0])


def _break(document, path, value):
    target = document
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value


@pytest.mark.parametrize("path, value, message", [
    (("format",), "something.else", "format: must be"),
    (("version",), 3, "version: 3 is not supported"),
    (("version",), "1", "version: must be an integer"),
    (("mixture",), KeyError, "mixture: is missing"),
    (("mixture", "priors"), KeyError, "mixture.priors: is missing"),
    (("mixture", "priors"), [0.5, 0.5, 0.5], "mixture.priors: must be positive and sum to 1"),
    (("mixture", "means"), [[0, 0, "x"]] * 3, "mixture.means: must be a regular"),
    (("mixture", "means"), [[0, 0]] * 3, r"mixture.means: must have shape|mixture.covariances: must have shape"),
    (("mixture", "covariances", 1), [[1, 0, 0], [0, -1, 0], [0, 0, 1]], r"mixture.covariances\[1\]"),
    (("signals", "inputs"), [], "signals.inputs: must be a non-empty list"),
    (("signals", "outputs", 0, "name"), "", r"signals.outputs\[0\].name"),
    (("signals", "outputs"), [{"name": "a", "unit": "m"}, {"name": "b", "unit": "m"}], "columns but the mixture has"),
    (("training",), [], "training: must be an object"),
])
def test_malformed_files_name_the_field(tmp_path, model, path, value, message):
    document = json.loads(json.dumps(model.to_dict()))
    _break(document, path, value)
    file = tmp_path / "bad.json"
    file.write_text(json.dumps(document))
    with pytest.raises(lfd.LfdInputError, match=message) as info:
        lfd.load_model(file)
    assert str(file) in str(info.value)


def test_not_json(tmp_path):
    file = tmp_path / "bad.json"
    file.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        lfd.load_model(file)


def test_version_1_files_are_still_read_as_gmr(tmp_path, model):
    document = json.loads(json.dumps(model.to_dict()))
    document["version"] = 1
    del document["kind"]
    file = tmp_path / "v1.json"
    file.write_text(json.dumps(document))
    loaded = lfd.load_model(file)
    assert loaded.kind == "gmr" and lfd.VERSION == 2 and loaded.to_dict()["version"] == 2
    np.testing.assert_array_equal(loaded.mixture.means, model.mixture.means)


@pytest.fixture
def impedance_model(random_mixture):
    rng = np.random.default_rng(1)
    mixture = random_mixture(rng, 4, 3)
    X = rng.standard_normal((200, 3))
    F = rng.standard_normal((200, 3))
    behaviour = lfd.ImpedanceModel.fit(mixture, [0.1, 0.2, 0.3], assisted=(X, 3 * F), unassisted=(X, F))
    mapping = lfd.SignalMapping(("robot.position[0]", "robot.position[1]", "robot.position[2]"),
                                ("sensor.force[0]", "sensor.force[1]", "sensor.force[2]"), ("m",) * 3 + ("N",) * 3)
    return lfd.LearntModel(behaviour, mapping, {"mode": "consecutive"})


@pytest.fixture(scope="module")
def seds_model():
    t = np.linspace(0, 3, 60)[:, None]
    positions = [np.array([1.0, 2.0]) + np.exp(-t) * start for start in ([1.0, 0.5], [-0.5, 1.0])]
    velocities = [-np.exp(-t) * start for start in ([1.0, 0.5], [-0.5, 1.0])]
    behaviour = lfd.fit_seds(positions, velocities, 2, target=[1.0, 2.0], max_iter=50)
    mapping = lfd.SignalMapping(("hand[0]", "hand[1]"), ("hand.dot[0]", "hand.dot[1]"), ("m", "m", "m/s", "m/s"))
    return lfd.LearntModel(behaviour, mapping, {"mode": "seds"})


def test_impedance_model_round_trip(tmp_path, impedance_model):
    path = tmp_path / "impedance.json"
    lfd.save_model(path, impedance_model)
    assert json.loads(path.read_text())["kind"] == "impedance"
    loaded = lfd.load_model(path)
    assert loaded.kind == "impedance" and isinstance(loaded.behaviour, lfd.ImpedanceModel)
    original = impedance_model.behaviour
    for name in ("goal", "stiffness", "assisted_stiffness", "unassisted_stiffness"):
        np.testing.assert_array_equal(getattr(loaded.behaviour, name), getattr(original, name))
    x = np.array([[0.3, -0.1, 0.2], [1.0, 2.0, -1.0]])
    np.testing.assert_array_equal(loaded.behaviour.force(x), original.force(x))
    assert loaded.mapping == impedance_model.mapping and loaded.training["mode"] == "consecutive"
    with pytest.raises(lfd.LfdInputError, match="no GMR"):
        loaded.gmr()


def test_seds_model_round_trip(tmp_path, seds_model):
    path = tmp_path / "seds.json"
    lfd.save_model(path, seds_model)
    loaded = lfd.load_model(path)
    assert loaded.kind == "seds" and isinstance(loaded.behaviour, lfd.SEDS)
    np.testing.assert_array_equal(loaded.behaviour.A, seds_model.behaviour.A)
    np.testing.assert_array_equal(loaded.behaviour.target, seds_model.behaviour.target)
    x = np.array([[0.0, 0.0], [3.0, 1.0]])
    np.testing.assert_array_equal(loaded.behaviour.velocity(x), seds_model.behaviour.velocity(x))


@pytest.mark.parametrize("path, value, message", [
    (("kind",), KeyError, "kind: is missing"),
    (("kind",), "spline", "kind: must be one of gmr, impedance, seds"),
    (("impedance",), KeyError, "impedance: is missing"),
    (("impedance",), [1, 2], "impedance: must be an object"),
    (("impedance", "goal"), [0.0, 0.0], r"impedance.goal: must have shape \(3,\)"),
    (("impedance", "goal"), [0.0, "x", 0.0], "impedance.goal: must be an array of numbers"),
    (("impedance", "stiffness"), KeyError, "impedance.stiffness: is missing"),
    (("impedance", "stiffness"), [[1.0, 2.0, 3.0]], r"impedance.stiffness: must have shape \(4, 3\)"),
    (("impedance", "assisted_stiffness", 0, 0), 1e300, r"impedance.stiffness: must equal assisted_stiffness - unassisted"),
    (("impedance", "unassisted_stiffness", 2, 1), 123.0, "K_T = K_A - K_NA"),
    (("impedance", "goal", 1), 1e200, "impedance.goal: must be below"),
    (("signals", "outputs"), [{"name": "f", "unit": "N"}], "3 inputs and 1 outputs"),
    (("mixture", "means"), [[0.0, 0.0, 1e300]] * 4, "mixture.means: must be below"),
])
def test_malformed_impedance_files_name_the_field(tmp_path, impedance_model, path, value, message):
    document = json.loads(json.dumps(impedance_model.to_dict()))
    _break(document, path, value)
    file = tmp_path / "bad.json"
    file.write_text(json.dumps(document))
    with pytest.raises(lfd.LfdInputError, match=message) as info:
        lfd.load_model(file)
    assert str(file) in str(info.value)


@pytest.mark.parametrize("path, value, message", [
    (("seds",), KeyError, "seds: is missing"),
    (("seds", "A"), KeyError, "seds.A: is missing"),
    (("seds", "A"), [[[-1.0, 0.0], [0.0, -1.0]]], r"seds.A: must have shape \(2, 2, 2\)"),
    (("seds", "A", 1), [[0.5, 0.0], [0.0, -1.0]], r"seds.A\[1\]: A \+ A\^T must be negative definite"),
    (("seds", "target"), [1.0], r"seds.target: must have shape \(2,\)"),
    (("seds", "target"), None, "seds.target"),
])
def test_malformed_seds_files_name_the_field(tmp_path, seds_model, path, value, message):
    document = json.loads(json.dumps(seds_model.to_dict()))
    _break(document, path, value)
    file = tmp_path / "bad.json"
    file.write_text(json.dumps(document))
    with pytest.raises(lfd.LfdInputError, match=message) as info:
        lfd.load_model(file)
    assert str(file) in str(info.value)


def test_learnt_model_checks_the_mapping_against_the_behaviour(impedance_model, model):
    with pytest.raises(lfd.LfdInputError, match="1 outputs"):
        lfd.LearntModel(impedance_model.behaviour, lfd.SignalMapping(("a", "b", "c"), ("f",), ("m",) * 3 + ("N",)))
    with pytest.raises(lfd.LfdInputError, match="behaviour"):
        lfd.LearntModel("not a model", model.mapping)
