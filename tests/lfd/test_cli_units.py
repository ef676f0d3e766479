"""Issue 15, items 8 and 10: `learn --help`'s own example works; every number printed has its unit."""

import json
import re
from pathlib import Path

import pytest

from studio.cli import main
from studio.commands.learn import derivative_of

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "learn"
DEMOS = sorted(map(str, EXAMPLES.glob("demo*.csv")))
NUMBER = r"-?[0-9.]+(?:e[-+]?[0-9]+)?"


def test_the_derivative_of_one_component_is_that_component_of_the_derivative():
    assert derivative_of("robot.position") == "robot.position.dot"
    assert derivative_of("robot.position[1]") == "robot.position.dot[1]"


def test_seds_on_one_axis_as_help_suggests(tmp_path, capsys):
    code = main(["learn", "--mode", "seds", *DEMOS, "--position", "patient.position[0]", "-k", "2",
                 "-o", str(tmp_path / "s.json"), "--json"])
    out, err = capsys.readouterr()
    assert "must look like" not in err
    assert code == 0, err
    result = json.loads(out)
    assert result["columns"] == {"inputs": ["patient.position[0]"], "outputs": ["patient.position.dot[0]"]}
    assert result["units"] == {"patient.position[0]": "m", "patient.position.dot[0]": "m/s"}


def test_learn_and_reproduce_print_units(tmp_path, capsys):
    model = tmp_path / "m.json"
    assert main(["learn", *DEMOS, "--inputs", "patient.position", "--outputs", "therapist.position", "-k", "3",
                 "--cross-validate", "-o", str(model)]) == 0
    learnt = capsys.readouterr().out
    maes = re.findall(rf"therapist\.position\[\d\] ({NUMBER})( m\b)?", learnt.split("leave-one-out", 1)[1])
    assert len(maes) == 6 and all(unit for _, unit in maes)
    assert main(["reproduce", str(model), DEMOS[0]]) == 0
    text = capsys.readouterr().out
    assert len(re.findall(rf"MAE {NUMBER} m\b", text)) == 2 and len(re.findall(rf"max error {NUMBER} m\b", text)) == 2
    assert len(re.findall(rf"variance mean {NUMBER} m\^2, max {NUMBER} m\^2, min {NUMBER} m\^2", text)) == 2


def test_an_impedance_error_says_which_force_it_compares(tmp_path, capsys):
    model = tmp_path / "k.json"
    assert main(["learn", "--mode", "consecutive", "--assisted", *map(str, sorted(EXAMPLES.glob("assisted*.csv"))),
                 "--unassisted", *map(str, sorted(EXAMPLES.glob("unassisted*.csv"))), "--position", "robot.position",
                 "--force", "sensor.force", "-k", "2", "-o", str(model)]) == 0
    learnt = capsys.readouterr().out
    assert re.search(rf"goal \[{NUMBER}, {NUMBER}, {NUMBER}\] m;", learnt) and "N/m" in learnt
    assert main(["reproduce", str(model), str(EXAMPLES / "assisted1.csv")]) == 0
    lines = capsys.readouterr().out.splitlines()[1:]
    assert len(lines) == 3
    for k, line in enumerate(lines):
        assert f"modelled sensed force f_T + f_NA vs the recorded sensor.force[{k}]: MAE " in line
        assert re.search(rf"MAE {NUMBER} N, max error {NUMBER} N", line) and re.search(rf"max \|f_T\| {NUMBER} N", line)


@pytest.mark.parametrize("argv", [["learn", "DEMO", "--inputs", "a", "--outputs", "b"],
                                  ["reproduce", "MODEL", "DEMO"]])
def test_missing_files_are_named_plainly(tmp_path, capsys, argv):
    argv = [str(tmp_path / f"no_{a.lower()}.csv") if a in ("DEMO", "MODEL") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Errno" not in err and re.search(r"no_\w+\.csv: no such file( or folder)?$", err.strip())
