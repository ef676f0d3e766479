"""The page's server side without a browser: the scene and panels follow the document."""

import pytest

import tasks

from studio.editor.server import EditorServer
from studio.editor.session import EditorSession
from studio.editor.storage import TaskFolder




def test_opening_a_template_is_not_an_edit(served):
    server = served(tasks.templates.make("painting_wall"))
    assert not server.session.editor.modified and not server.session.editor.can_undo
    assert server.app.task_panel.level_choice.value == "standard"
    assert set(server.app.nodes) == {"table", "wall"}


def test_scene_nodes_follow_edits_and_history(served):
    server = served()
    session, app = server.session, server.app
    crate = session.add_from_palette("crate")
    node = app.nodes[crate]
    assert node.state == "selected" and tuple(node.frame.position) == pytest.approx(
        session.task.object(crate)["pose"]["pos"])
    session.move(crate, (1.2, 0.4, 0.0), snap=False)
    assert tuple(node.frame.position) == pytest.approx((1.2, 0.4, 0.0))
    session.set_params(crate, {"mass_kg": 12.0})
    assert app.nodes[crate] is node  # mass does not change the geometry: same meshes kept
    session.set_params(crate, {"height_m": 0.4})
    taller = app.nodes[crate]
    assert taller is not node and taller.frame.position == pytest.approx(node.frame.position)
    node = taller
    session.delete_selected()
    assert crate not in app.nodes
    session.undo()
    assert crate in app.nodes and crate in app.scene_panel.buttons


def test_patient_and_robot_panel_follow_document(served):
    server = served()
    server.session.editor.set_patient(stance=((0.3, -0.9, 0.0), (1, 0, 0, 0)), affected_side="left")
    assert tuple(server.app.view.stance.position) == pytest.approx((0.3, -0.9, 0.0))
    assert server.app.task_panel.people["stance y"].value == pytest.approx(-0.9)
    assert server.app.task_panel.people["side"].value == "left"
    server.session.editor.set_robot_base((0.0, 0.2, 0.0))
    assert server.app.task_panel.people["base y"].value == pytest.approx(0.2)


def test_checks_mark_colliding_objects(served, tmp_path):
    from studio.editor.checks import run_checks

    server = served()
    session = server.session
    a = session.add_from_palette("crate")
    b = session.add_from_palette("crate")
    session.move(b, session.task.object(a)["pose"]["pos"], snap=False)  # two crates in one place
    report = run_checks(session.task, session.editor.counter)
    assert {a, b} <= report.problem_ids and report.collisions
    session.select(a)
    server.app._show_checks(report)
    assert f"overlaps {b}" in server.app.object_panel.problems.content  # in the inspector of the selection
    session.select(None)
    server.app._show_checks(report)
    assert server.app.nodes[a].state == "problem" and server.app.scene_panel.buttons[a].color == "red"
    assert "collision" in server.app.checks_panel.summary.content


def test_autosave_shown_in_files_tab(tmp_path):
    import json
    import time

    session = EditorSession(TaskFolder(tmp_path), None, "mine", autosave_delay_s=0.2)
    server = EditorServer(session, port=0).start()
    try:
        session.add_from_palette("table")
        deadline = time.monotonic() + 30
        while "Autosaved" not in server.app.files.autosave_info.content and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ".autosave/mine.json" in server.app.files.autosave_info.content
        assert json.loads((tmp_path / ".autosave" / "mine.json").read_text()) == session.task.data
        assert session.editor.modified  # an autosave is not a save
    finally:
        server.stop()


def test_robot_view_is_the_compiled_robot(served):
    """The editor's robot (raised on a pedestal, with the template's roller) is geom for geom the
    robot of the compiled scene at zero joint angles: same names, places and sizes."""
    import mujoco
    import numpy as np

    server = served(tasks.templates.make("painting_wall"))
    server.session.editor.set_robot_base((0.0, 0.1, 0.3))
    shown = server.app.view.robot.model
    compiled = tasks.compile_task(server.session.task).model
    shown_data, compiled_data = mujoco.MjData(shown), mujoco.MjData(compiled)  # qpos0: joints at zero
    mujoco.mj_forward(shown, shown_data)
    mujoco.mj_forward(compiled, compiled_data)
    names = [shown.geom(i).name for i in range(shown.ngeom)]
    assert "robot/pedestal" in names and any(n.startswith("tool/") for n in names)
    robot_in_compiled = [compiled.geom(i).name for i in range(compiled.ngeom)
                         if compiled.geom(i).name.startswith(("robot/", "tool/"))]
    assert sorted(names) == sorted(robot_in_compiled)
    for name in names:
        a, b = shown.geom(name).id, compiled.geom(name).id
        assert shown_data.geom_xpos[a] == pytest.approx(compiled_data.geom_xpos[b], abs=1e-9)
        assert shown.geom_size[a] == pytest.approx(compiled.geom_size[b])
        assert np.array_equal(shown.geom_type[a], compiled.geom_type[b])


def test_goal_forms_follow_the_schema_for_every_type(served):
    """Every goal type of the schema can be added from the picker and gets one input per schema
    field (with the schema's range as the hint); each added goal validates against the schema."""
    import jsonschema

    from studio.editor.goal_panel import goal_fields
    from tasks.schema import GOAL_SCHEMAS

    assets_for = {"paint_coverage": "wall_panel", "drawer_open": "drawer_cabinet", "crate_transfer": "crate",
                  "bar_hold": "cooperative_bar", "gait_steps": "treadmill_harness"}
    assert set(assets_for) == set(GOAL_SCHEMAS)
    server = served()
    session, panel = server.session, server.app.goals
    table = session.add_from_palette("table")  # somewhere to put the crate
    for kind, asset_id in assets_for.items():
        object_id = session.add_from_palette(asset_id)
        panel.add(kind)
        goal = session.task.goals[-1]
        assert goal["type"] == kind and goal["object"] == object_id
        if kind == "crate_transfer":
            assert goal["to_level"] == table
        jsonschema.validate(goal, GOAL_SCHEMAS[kind])
        form = panel.forms[goal["id"]]["inputs"]
        assert set(form) == {name for name, _, _ in goal_fields(kind)}
        for name, sub, _ in goal_fields(kind):
            if "maximum" in sub:
                assert f"at most {sub['maximum']:g}" in form[name].hint
    assert [g["type"] for g in session.task.goals] == list(assets_for)


def test_goal_refused_with_the_rule_and_applied(served):
    server = served(tasks.templates.make("painting_wall"))
    session, panel = server.session, server.app.goals
    before = session.task.to_json()
    panel.forms["paint"]["inputs"]["min_fraction"].value = 1.5
    panel.apply("paint")
    error = panel.forms["paint"]["error"]
    assert error.visible and "goals[0].min_fraction: must be <= 1" in error.content
    assert session.task.to_json() == before and not session.editor.modified
    panel.forms["paint"]["inputs"]["min_fraction"].value = 0.6
    panel.apply("paint")
    assert session.task.goals[0]["min_fraction"] == pytest.approx(0.6)
    assert not panel.forms["paint"]["error"].visible
    session.select(None)
    with pytest.raises(ValueError, match="select the object"):
        panel.add("drawer_open")
    session.select("table")
    refused = server.app._guarded(None, lambda: panel.add("drawer_open"))
    assert "has no joint for drawer_open" in str(refused)  # a table is not a drawer
    assert len(session.task.goals) == 1


def test_newer_autosave_offered_at_start_and_restored(tmp_path):
    import os

    folder = TaskFolder(tmp_path)
    saved = tasks.templates.make("drawer")
    tasks.save(saved, folder.path("drawer"))
    first = EditorSession(folder, tasks.load(folder.path("drawer")), "drawer.json", autosave_delay_s=None)
    first.editor.set_metadata(name="Drawer, edited")
    autosave = first.autosave()
    first.close()
    stamp = folder.path("drawer").stat().st_mtime
    os.utime(autosave, (stamp + 60, stamp + 60))  # written after the file

    server = EditorServer(EditorSession(folder, tasks.load(folder.path("drawer")), "drawer.json",
                                        autosave_delay_s=None), port=0).start()
    try:
        session, app = server.session, server.app
        assert session.pending_autosave == autosave and app.restore_prompt.visible
        assert session.autosave() is None and tasks.load(autosave).name == "Drawer, edited"  # not overwritten
        session.restore_autosave()
        assert session.task.name == "Drawer, edited" and session.editor.modified
        assert not app.restore_prompt.visible and session.file_name == "drawer.json"
        session.undo()  # the saved file's state is one undo away
        assert session.task.to_json() == tasks.load(folder.path("drawer")).to_json()
    finally:
        server.stop()
    # An autosave older than the file (saved since) is not offered; neither is one equal to the file.
    os.utime(autosave, (stamp - 60, stamp - 60))
    assert EditorSession(folder, tasks.load(folder.path("drawer")), "drawer.json",
                         autosave_delay_s=None).pending_autosave is None


def test_discarding_the_autosave_keeps_the_file(tmp_path):
    folder = TaskFolder(tmp_path)
    untitled = folder.autosave_path("untitled")
    untitled.write_text(tasks.dumps(tasks.templates.make("bar_lift")), encoding="utf-8")
    session = EditorSession(folder, autosave_delay_s=None)
    assert session.pending_autosave == untitled  # no file yet: any autosave is newer
    session.discard_autosave()
    assert not untitled.exists() and session.pending_autosave is None and not session.task.objects
    with pytest.raises(ValueError, match="autosave"):
        session.restore_autosave()


def _wait(predicate, timeout_s=60.0):
    import time

    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_an_edit_stops_and_clears_the_preview(served):
    server = served(tasks.templates.make("painting_wall"))
    session, app, preview = server.session, server.app, server.app.preview
    preview.seconds.value = 30.0
    preview.start()
    _wait(lambda: preview._view is not None)  # running, edit scene hidden
    assert not app.nodes["wall"].frame.visible and preview.running
    session.move("wall", (1.0, 0.0, 0.0), snap=False)  # e.g. another tab moves the wall
    assert preview._view is None and not preview._paint  # gone at once
    assert app.nodes["wall"].frame.visible and app.view.robot.view is not None
    assert "scene was edited" in preview.report.content
    _wait(lambda: not preview.running)  # the run ends by itself
    assert preview._view is None
    assert app.nodes["wall"].frame.visible and not preview.back_button.visible
    assert not preview.run_button.disabled  # ready for a new run of the edited task
    # After a finished run too: an edit takes the finished picture away.
    preview.seconds.value = 0.5
    preview.start()
    _wait(lambda: not preview.running and preview.back_button.visible)
    assert preview._view is not None and not app.nodes["wall"].frame.visible
    session.undo()
    assert preview._view is None and app.nodes["wall"].frame.visible and not preview.back_button.visible


def test_checks_mark_unreachable_targets(served):
    """A wall moved out of the arm's reach: its paint targets are listed as unreachable, the wall is
    marked in the scene, the outliner and its inspector, and red markers sit at the targets."""
    from studio.editor.checks import run_checks

    server = served(tasks.templates.make("painting_wall"))
    session, app = server.session, server.app
    session.move("wall", (2.2, 1.5, 0.0), snap=False)  # beyond the SIA5's reach (~0.56 m per link pair)
    report = run_checks(session.task, session.editor.counter)
    assert report.unreachable and all(r.name.startswith("wall/") for r in report.unreachable)
    assert "wall" in report.problem_ids and "out of reach" in report.summary_markdown()
    session.select("wall")
    app._show_checks(report)
    assert "robot cannot reach" in app.object_panel.problems.content
    assert server.viser.scene.get_handle_by_name("/checks/unreachable") is not None
    session.select(None)
    app._show_checks(report)
    assert app.nodes["wall"].state == "problem" and app.scene_panel.buttons["wall"].color == "red"


def test_palette_thumbnails_by_category(served):
    """Every library item has an Add button under its category's folder, with a PNG thumbnail."""
    import base64
    import io
    import re

    import assets
    import numpy as np
    from PIL import Image

    from studio.editor.library_panel import CATEGORY_TITLES, thumbnail_html

    server = served()
    gui = server.viser.gui
    buttons = {h.label for h in gui._gui_input_handle_from_uuid.values() if getattr(h, "label", "").startswith("Add ")}
    folders = {getattr(c, "label", None) for c in gui._container_handle_from_uuid.values()}
    for item in assets.all_assets():
        assert f"Add {item.display_name}" in buttons
        assert CATEGORY_TITLES.get(item.category, item.category) in folders
        png = base64.b64decode(re.search(r"base64,([^\"]+)", thumbnail_html(item)).group(1))
        image = Image.open(io.BytesIO(png))
        assert image.size == (96, 96) and len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0)) > 2  # not blank


def test_difficulty_panel_levels_and_overrides(served):
    server = served(tasks.templates.make("painting_wall"))
    session, app = server.session, server.app
    app.task_panel.level_name.value = "harder"
    session.editor.set_difficulty("harder", {}, activate=True)  # what "Add level" does
    assert "harder" in app.task_panel.level_choice.options and app.task_panel.level_choice.value == "harder"
    session.select("wall")
    session.set_params("wall", {"height_m": 1.2})
    app.task_panel.store_level_overrides()
    level = session.task.data["difficulty"]["levels"]["harder"]
    assert level["overrides"]["wall"]["height_m"] == pytest.approx(1.2)
    assert "**harder** (active): wall:" in app.task_panel.level_info.content and "height_m=1.2" in app.task_panel.level_info.content
    session.editor.set_active_difficulty("standard")
    assert app.task_panel.level_choice.value == "standard"


def test_two_hundred_objects_open_and_a_move_touches_one_node(served, tmp_path):
    """A 200-object task opens with a scene node and an outliner entry per object; moving one object
    updates only its node (the others keep their handles and poses)."""
    editor = tasks.TaskEditor(tasks.Task(tasks.new_task_data()))
    for i in range(200):
        editor.add_object(("crate", "table", "shelf", "wall_panel")[i % 4],
                          pose=([1.5 + 1.2 * (i // 15), -9 + 1.2 * (i % 15), 0.0], [1, 0, 0, 0]))
    tasks.save(editor.task, tmp_path / "many.json")
    server = served()
    session, app = server.session, server.app
    session.folder = TaskFolder(tmp_path)
    session.load("many")
    ids = session.task.object_ids()
    assert len(ids) == 200 and set(app.nodes) == set(ids) and set(app.scene_panel.buttons) == set(ids)
    before = {oid: (node, tuple(node.frame.position)) for oid, node in app.nodes.items()}
    session.move(ids[7], (0.9, 0.3, 0.0), snap=False)
    assert tuple(app.nodes[ids[7]].frame.position) == pytest.approx((0.9, 0.3, 0.0))
    for oid in ids:
        if oid != ids[7]:
            assert app.nodes[oid] is before[oid][0] and tuple(app.nodes[oid].frame.position) == before[oid][1]


def test_checks_show_validation_errors_on_the_object(served):
    """A document with a rule broken (as a hand-edited file could be): the rule is in the summary,
    the Checks tab and the object's inspector, and the object is marked."""
    from studio.editor.checks import run_checks

    server = served(tasks.templates.make("painting_wall"))
    session, app = server.session, server.app
    broken = session.task.copy()
    broken.data["objects"][1]["params"]["mass_kg"] = 500  # the wall: 0.5..100 kg
    report = run_checks(broken, session.editor.counter)
    assert report.errors and report.errors[0][0] == "objects[1].params.mass_kg"
    assert "wall" in report.problem_ids and "validation error" in report.summary_markdown()
    assert "objects[1].params.mass_kg" in report.details_markdown()
    session.select("wall")
    app._show_checks(report)
    assert "mass_kg" in app.object_panel.problems.content and app.object_panel.problems.visible
