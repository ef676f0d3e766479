"""The learning recipe table (`studio.session.demos.RECIPES`): what each template learns, the
recipe's axes resolved from the demonstrations, and `learn --recipe` giving the model the
dashboard learns (one table for both)."""
import json

import numpy as np
import pytest

import lfd
from tasks import templates

import studio.session as session_api
from studio.cli import main
from studio.session import record
from studio.session.demos import RECIPES, learn_recipe, recipe_for, resolve_columns


@pytest.mark.parametrize("name, goal, kind", [("drawer", "drawer_open", "impedance"), ("bar_lift", "bar_hold", "gmr"),
                                              ("treadmill_gait", "gait_steps", "gmr"),
                                              ("painting_wall", "paint_coverage", "gmr"),
                                              ("crate_lift", "crate_transfer", "gmr")])
def test_every_template_has_the_recipe_of_its_goal(name, goal, kind):
    found, recipe = recipe_for(templates.make(name).to_json())
    assert found == goal and recipe is RECIPES[goal] and recipe.kind == kind


def test_a_task_without_a_recipe_is_named():
    with pytest.raises(ValueError, match=r"learn: no recipe for the goals juggle \(recipes: drawer_open"):
        recipe_for({"goals": [{"type": "juggle"}]})


def test_the_axes_are_where_the_tool_moved_most():
    t = np.linspace(0.0, 1.0, 50)
    path = np.column_stack([0.01 * t, 0.3 * t, 0.1 * np.sin(3 * t)])  # mostly y, then z
    demo = lfd.Demonstration.from_arrays(t, {"robot.tool_position": path}, {"robot.tool_position": "m"})
    assert resolve_columns(["robot.tool_position[axis]", "hand.force[axis]"], [demo]) == \
        ["robot.tool_position[1]", "hand.force[1]"]
    assert resolve_columns(["robot.tool_velocity[plane0]", "robot.tool_velocity[plane1]", "x[0]"], [demo]) == \
        ["robot.tool_velocity[1]", "robot.tool_velocity[2]", "x[0]"]


@pytest.mark.slow
def test_learn_recipe_on_the_command_line_is_the_dashboards_model(tmp_path, capsys):
    task = templates.make("bar_lift")
    session = session_api.build(task, mode="demonstrate")
    recorder = record.start(tmp_path / "demo", session, {"mode": "demonstrate"})
    session.run(4.0)
    recorder.close("completed")
    out = tmp_path / "bar.json"
    assert main(["learn", "--recipe", str(tmp_path / "demo"), "-o", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["recipe"]["goal"] == "bar_hold" and printed["kind"] == "gmr"
    assert printed["columns"] == {"inputs": ["patient.position[2]", "patient.velocity[2]"],
                                  "outputs": ["therapist.position[2]"]}
    cli = lfd.load_model(out)
    direct = learn_recipe(RECIPES["bar_hold"], [tmp_path / "demo"])
    assert cli.training["task_hash"] == direct.training["task_hash"]
    np.testing.assert_allclose(cli.mixture.means, direct.mixture.means)
    assert main(["learn", "--recipe", str(tmp_path / "demo"), "--inputs", "a", "-o", str(out)]) == 2
    assert "--inputs: not used by --recipe" in capsys.readouterr().err
