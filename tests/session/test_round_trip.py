"""Round trips through recordings: demonstrate, learn from the session folders by signal name,
assist; the learnt assistance helps the patient against an unassisted session of the same length.

Drawer (ch. 5, kinesthetic): the therapist pulls with the spring-like patient; an impedance model
(K_T = K_A - K_NA) learnt from the assisted and unassisted sessions pulls in their place and the
drawer opens further. Bar (ch. 3, telerobotic): the therapist lowers their end of the bar while
the patient is slow; GMR of the therapist's height on the patient's height and velocity does it
in their place and the patient gets the bar level sooner."""
import json

import numpy as np
import pytest

from tasks import templates

import studio.session as session_api
from studio.cli import main
from studio.session import record
from studio.session.assist import load_checked_model

SECONDS = 25.0


def _recorded(task, folder, mode, model=None, callback=None):
    session = session_api.build(task, mode=mode, model=model)
    recorder = record.start(folder, session, {"mode": mode})
    session.run(SECONDS, callback=callback, every_s=0.1)
    recorder.close("completed")
    return session


@pytest.mark.slow
def test_drawer_demonstrate_learn_assist_opens_it_further_than_unassisted(tmp_path, capsys):
    task = templates.make("drawer")
    assisted = _recorded(task, tmp_path / "a1", "demonstrate")
    unassisted = _recorded(task, tmp_path / "u1", "unassisted")
    assert assisted.primary.opening() > unassisted.primary.opening() + 0.02  # the therapist did help
    model_path = tmp_path / "drawer.json"
    code = main(["learn", "--mode", "consecutive", "--assisted", str(tmp_path / "a1"), "--unassisted",
                 str(tmp_path / "u1"), "--position", "robot.tool_position[0]", "--force", "hand.force[0]",
                 "-k", "3", "-o", str(model_path), "--json"])
    assert code == 0
    document = json.loads(model_path.read_text())
    assert document["kind"] == "impedance" and document["training"]["task_hash"].startswith("sha256:")
    assert [s["name"] for s in document["signals"]["inputs"]] == ["robot.tool_position[0]"]
    model = load_checked_model(model_path, task)
    helped = session_api.build(task, mode="assist", model=model)
    helped.run(SECONDS)
    # the ch. 5 drawer is heavily damped (5 N s/mm): in 25 s the help shows as a tenth further open
    assert helped.primary.opening() > 1.1 * unassisted.primary.opening()
    assert np.max(np.abs(helped.loop.renderer.elements[-1].force)) > 1.0  # the learnt force did the pulling
    capsys.readouterr()


@pytest.mark.slow
def test_bar_demonstrate_learn_assist_gets_the_bar_level_sooner(tmp_path, capsys):
    task = templates.make("bar_lift")

    def first_level(times):
        def note(s):
            if not times and abs(s.primary.bar.angle) <= s.primary.goal["tolerance_rad"]:
                times.append(s.time)
        return note

    demo_level, unassisted_level, assisted_level = [], [], []
    demo = _recorded(task, tmp_path / "a1", "demonstrate", callback=first_level(demo_level))
    assert demo.primary.bar.pivot[2] < demo.primary.pivot_z0 - 0.05  # the therapist lowered their end
    _recorded(task, tmp_path / "u1", "unassisted", callback=first_level(unassisted_level))
    model_path = tmp_path / "bar.json"
    assert main(["learn", str(tmp_path / "a1"), "--inputs", "patient.position[2],patient.velocity[2]",
                 "--outputs", "therapist.position[2]", "-k", "12", "-o", str(model_path)]) == 0
    model = load_checked_model(model_path, task)
    helped = session_api.build(task, mode="assist", model=model)
    helped.run(SECONDS, callback=first_level(assisted_level), every_s=0.1)
    assert helped.primary.bar.pivot[2] < helped.primary.pivot_z0 - 0.01  # the model lowered the far end
    assert assisted_level and unassisted_level and assisted_level[0] < unassisted_level[0] - 0.3
    capsys.readouterr()


def test_a_model_learnt_on_another_task_is_refused_saying_what_differs(tmp_path):
    import lfd

    mixture = lfd.fit_gmm(np.random.default_rng(0).normal(size=(60, 2)), 2)
    mapping = lfd.SignalMapping(("patient.position[2]",), ("therapist.position[2]",), ("m", "m"))
    lfd.save_model(tmp_path / "m.json", lfd.LearntModel(mixture, mapping, {"task_hash": "sha256:" + "0" * 64}))
    with pytest.raises(ValueError, match="learnt on another task"):
        load_checked_model(tmp_path / "m.json", templates.make("bar_lift"))
    mapping = lfd.SignalMapping(("elbow.angle",), ("therapist.position[2]",), ("rad", "m"))
    lfd.save_model(tmp_path / "n.json", lfd.LearntModel(mixture, mapping, {}))
    with pytest.raises(ValueError, match="elbow.angle"):
        load_checked_model(tmp_path / "n.json", templates.make("bar_lift"))
