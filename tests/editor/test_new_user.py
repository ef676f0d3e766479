"""What a new user hit in the editor (issue 15, items 15-17 and 21), server side: a template over a
saved task, items placed inside each other, code names in the page, a busy port."""

import math
import socket
import subprocess
import sys

import numpy as np
import pytest

import tasks

from studio.editor.checks import patient_collisions, run_checks
from studio.editor.session import OverwriteRefused
from studio.editor.storage import TaskFolder


# ---------------------------------------------------------------- 15: a template is a new task


def test_use_template_opens_a_new_unsaved_task_and_save_asks_before_replacing(served, tmp_path):
    folder = TaskFolder(tmp_path)
    tasks.save(tasks.templates.make("drawer"), folder.path("drawer"))
    drawer_bytes = folder.path("drawer").read_bytes()
    server = served(tasks.load(folder.path("drawer")), "drawer.json")
    session, app = server.session, server.app
    session.apply_template("painting_wall")
    assert session.file_name is None and session.editor.modified
    assert app.files.file_name.value == "" and "untitled" in app.status.content
    with pytest.raises(OverwriteRefused, match="drawer.json holds another task"):
        session.save("drawer")
    assert folder.path("drawer").read_bytes() == drawer_bytes  # nothing written
    app.files.file_name.value = "drawer"
    app.files.save(None)  # the page's Save: asks (no tab here), writes nothing
    assert folder.path("drawer").read_bytes() == drawer_bytes
    session.save("drawer", overwrite=True)  # "Replace the file" in the question
    assert tasks.load(folder.path("drawer")).name == session.task.name != tasks.templates.make("drawer").name
    # the task's own file is saved without a question; so is a file that holds the same task
    session.editor.set_metadata(name="Painting, edited")
    session.save()
    tasks.save(session.task, folder.path("copy"))
    session.save("copy")
    assert session.file_name == "copy.json"


# ---------------------------------------------------------------- 16: placement and collisions


def test_a_new_item_lands_free_and_reachable_near_the_view_centre(served):
    server = served(tasks.templates.make("drawer"))
    session = server.session
    drawer = session.task.object("drawer")["pose"]["pos"]
    table = session.add_from_palette("table", near=drawer[:2])  # the view looks at the drawer
    report = run_checks(session.task)
    assert not report.errors and report.collisions == []  # not through the drawer, not the patient
    pos = np.asarray(session.task.object(table)["pose"]["pos"])
    assert np.linalg.norm(pos[:2] - np.asarray(drawer[:2])) < 1.5  # near where the view looks
    # A crate asked for far away is put where the arm (on its pedestal) reaches its handles (IK
    # within joint limits), clear of the table there (the template's own crate taken away first).
    session.apply_template("crate_lift")
    session.select("crate")
    session.delete_selected()
    crate = session.add_from_palette("crate", near=(2.4, 2.4))
    report = run_checks(session.task)
    crate_targets = [r for r in report.reach if r.name.startswith(f"{crate}/")]
    assert crate_targets and any(r.reachable for r in crate_targets)  # the arm holds it by one handle
    assert report.collisions == []


def test_checks_see_object_object_and_object_patient_overlaps(served):
    server = served(tasks.templates.make("drawer"))
    session = server.session
    table = session.add_from_palette("table")
    stance = session.task.data["patient"]["stance"]["pos"]
    session.move(table, (stance[0], stance[1], 0.0), snap=False)  # the patient through the tabletop
    found = patient_collisions(session.task)
    assert [(c.a, c.b) for c in found] == [(table, "patient")] and found[0].depth_m > 0.05
    session.move(table, (0.6, 0.3, 0.0), snap=False)  # a table leg through the drawer
    report = run_checks(session.task, session.editor.counter)
    assert (("drawer", table) in {(c.a, c.b) for c in report.collisions})
    assert table in report.problem_ids and "drawer" in report.problem_ids
    server.app._show_checks(report)
    assert "collision" in server.app.checks_panel.summary.content
    # Far from everything: no overlap at all, the patient's included.
    session.move(table, (0.6, 1.2, 0.0), snap=False)
    assert patient_collisions(session.task) == [] and run_checks(session.task).collisions == []


# ---------------------------------------------------------------- 17: a therapist's words


def test_refusals_name_the_field_and_letters_in_a_number_are_refused(served):
    server = served(tasks.templates.make("drawer"))
    session, panel = server.session, server.app.object_panel
    session.select("drawer")
    before = session.task.to_json()
    panel.inputs["param:travel_m"].value = 5.0
    refused = panel.apply_params()
    assert isinstance(refused, ValueError)
    assert panel.error.visible and "travel [m]" in panel.error.content
    assert "objects[0]" not in panel.error.content and "travel_m" not in panel.error.content
    panel.inputs["pos0"].handle.value = "abc"
    refused = panel.apply_position()
    assert "x [m]: must be a number" in panel.error.content
    assert panel.inputs["pos0"].handle.value == "abc"  # kept to be corrected, not blanked
    assert session.task.to_json() == before and not session.editor.modified


def test_angles_in_degrees_and_the_active_level_marked(served):
    server = served(tasks.templates.make("crate_lift"))
    session, panel = server.session, server.app.object_panel
    door = session.add_from_palette("self_closing_door")
    session.select(door)
    field = panel.inputs["param:max_open_rad"]
    assert field.label == "max open [deg]" and field.value == pytest.approx(100.0)
    assert "range 5.7" in field.hint and "deg" in field.hint and "rad" not in field.hint
    field.value = 90
    assert panel.apply_params() == ["max_open_rad"]
    assert session.task.object(door)["params"]["max_open_rad"] == pytest.approx(math.pi / 2)
    field.value = 200
    panel.apply_params()
    assert "max open [deg]: must be between 5.7" in panel.error.content
    # The active level (stage_1: a 2.5 kg crate) is what the inspector shows, marked as the level's.
    session.select("crate")
    assert panel.inputs["param:mass_kg"].value == pytest.approx(2.5)
    assert panel.overrides_note.visible and "stage_1" in panel.overrides_note.content
    assert "mass [kg]" in panel.overrides_note.content
    panel.inputs["param:mass_kg"].value = 3.0
    panel.apply_params()
    assert session.task.active_overrides()["crate"]["mass_kg"] == pytest.approx(3.0)  # changed in the level
    assert session.task.object("crate")["params"]["mass_kg"] == pytest.approx(5.0)  # the crate's own: kept


def test_template_list_status_and_title_name_the_task(served, tmp_path):
    server = served(tasks.templates.make("crate_lift"))
    session, app = server.session, server.app
    assert app.library.template_choice.value == "crate_lift"
    session.apply_template("bar_lift")
    assert app.library.template_choice.value == "bar_lift"
    assert session.task.name in app.title.content and "Rehab Studio" in app.title.content
    session.new_empty()
    session.add_from_palette("crate")
    assert "1 object" in app.status.content and "1 objects" not in app.status.content
    session.add_from_palette("crate")
    assert "2 objects" in app.status.content


def test_no_thesis_chapters_in_what_the_page_shows(served):
    import re

    server = served(tasks.templates.make("painting_wall"))
    gui = server.viser.gui
    texts = []
    for handle in gui._gui_input_handle_from_uuid.values():
        texts += [str(getattr(handle, "label", "") or ""), str(getattr(handle, "hint", "") or "")]
    assert texts and not [t for t in texts if re.search(r"\bch\. ?\d|thesis", t, re.I)]


# ---------------------------------------------------------------- 21: a busy port


def test_a_busy_port_is_an_error_that_names_it(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = subprocess.run([sys.executable, "-m", "studio", "edit", "--port", str(port), "--tasks-dir",
                                 str(tmp_path), "--no-autosave"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(port) in lines[0] and "in use" in lines[0]
    assert "Rehab Studio editor:" not in result.stdout  # no URL on another port


def test_goals_in_words_and_degrees_with_a_type_that_fits(served):
    import re

    from tasks import goals as goal_registry

    server = served(tasks.templates.make("bar_lift"))
    session, panel = server.session, server.app.goals
    titles = panel.kind.handle.options
    assert set(titles) == {goal_registry.goal_type(k).title for k in goal_registry.names()}
    assert not [t for t in titles if "_" in t]  # words, not type names
    assert panel.kind.value == "bar_hold"  # the task's bar: not a painting goal
    session.add_from_palette("drawer_cabinet")
    assert panel.kind.value == "drawer_open"  # the new drawer is selected: a drawer goal fits
    session.select("bar")
    assert panel.kind.value == "bar_hold"
    form = panel.forms["level"]["inputs"]
    angle, tolerance = form["angle_rad"], form["tolerance_rad"]
    assert angle.label == "angle [deg]" and tolerance.label == "tolerance [deg]"
    assert tolerance.value == pytest.approx(math.degrees(0.087), abs=1e-3)
    assert "at most 57.3" in tolerance.hint  # the schema's 1 rad, in degrees
    angle.value = 30
    assert not isinstance(panel.apply("level"), Exception)
    goal = session.task.goals[0]
    assert goal["angle_rad"] == pytest.approx(math.radians(30)) and goal["tolerance_rad"] == 0.087  # kept exactly
    before = session.task.to_json()
    form = panel.forms["level"]["inputs"]
    form["seconds"].handle.value = "abc"
    panel.apply("level")
    error = panel.forms["level"]["error"]
    assert error.visible and re.search(r"hold for \[s\]: must be a number", error.content)
    assert session.task.to_json() == before
    form["seconds"].value = 900
    panel.apply("level")
    assert panel.forms["level"]["error"].content.startswith("**Refused:** hold for [s]: must be <= 600")
