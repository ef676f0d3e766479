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
