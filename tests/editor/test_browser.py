"""The editor in headless Chromium, driven through the page like a therapist would."""

import copy

import pytest

import tasks

# One worker runs every browser test (pyproject: --dist loadgroup): two Chromiums on two cores
# starve each other and the servers they talk to.
pytestmark = [pytest.mark.browser, pytest.mark.xdist_group("browser")]


def _wall(server):
    """A copy of the first wall in the server's document (a copy: the document changes under us)."""
    objects = [o for o in server.session.task.objects if o["asset"] == "wall_panel"]
    return copy.deepcopy(objects[0]) if objects else None


def test_build_painting_task_from_empty_scene(editor_server, open_page, until):
    server = editor_server()
    page = open_page(server)

    # Palette: the wall and the roller.
    page.click("Add Wall panel")
    wall = until(lambda: _wall(server), message="wall added")
    page.click("Add Paint roller")
    until(lambda: server.session.task.data["robot"]["tool"]["asset"] == "paint_roller", message="roller on flange")
    page.expect_text(f"selected {wall['id']}")

    # Move the wall (inspector position) and set a parameter.
    page.tab("Object")
    page.fill("x [m]", "0.9")
    page.click("Apply position")
    until(lambda: _wall(server)["pose"]["pos"][0] == pytest.approx(0.9), message="wall moved")
    page.fill("height [m]", "1.2")
    page.click("Apply parameters")
    until(lambda: _wall(server)["params"].get("height_m") == pytest.approx(1.2), message="parameter set")
    page.expect_text("unsaved changes")

    # Save into the server-side folder.
    page.tab("Files")
    page.fill("File name", "painting")
    page.click("Save")
    path = server.session.folder.root / "painting.json"
    until(path.exists, message="file saved")
    page.expect_text("painting.json")
    saved = tasks.load(path)  # validates
    scene = tasks.compile_task(saved)
    assert scene.model.nbody > 1
    (saved_wall,) = [o for o in saved.objects if o["asset"] == "wall_panel"]
    assert saved_wall["pose"]["pos"][0] == pytest.approx(0.9)
    assert saved_wall["params"]["height_m"] == pytest.approx(1.2)
    assert saved.data["robot"]["tool"]["asset"] == "paint_roller"
    assert not server.session.editor.modified

    # A reload shows the same scene: the same object, pose and parameter in the page.
    page.reload()
    page.expect_text("painting.json")
    page.tab("Scene")
    page.button(wall["id"]).wait_for()
    page.tab("Object")
    until(lambda: float(page.field("x [m]").input_value()) == pytest.approx(0.9), message="x after reload")
    until(lambda: float(page.field("height [m]").input_value()) == pytest.approx(1.2), message="height after reload")
    assert page.page.get_by_text(f"selected {wall['id']}").count() >= 1

    # Undo (keyboard) restores the state before the parameter change, then before the move.
    page.shortcut("Control+z")
    until(lambda: "height_m" not in _wall(server)["params"], message="undo of the parameter")
    until(lambda: page.field("height [m]").input_value() == "0.85", message="page shows the default again")
    page.expect_text("unsaved changes")
    page.click(f"Undo move {wall['id']}")
    until(lambda: _wall(server)["pose"]["pos"][0] == pytest.approx(wall["pose"]["pos"][0]), message="undo of the move")
    assert wall["pose"]["pos"][0] != pytest.approx(0.9)
    until(lambda: float(page.field("x [m]").input_value()) == pytest.approx(wall["pose"]["pos"][0]),
          message="page shows the old position")


def test_gizmo_drag_then_out_of_range_parameter_refused(editor_server, open_page, until):
    """Direct manipulation in the 3-D view (drag the gizmo's x arrow; the drop snaps to the grid),
    then an out-of-range parameter typed in the inspector: refused in the page with the rule."""
    import numpy as np

    server = editor_server()
    page = open_page(server)
    page.click("Add Wall panel")
    wall = until(lambda: _wall(server), message="wall added")
    until(lambda: server.app.view.gizmo.visible, message="gizmo on the selection")
    page.synced()  # the tab has drawn the wall and the gizmo before the pointer grabs it
    start = np.array(wall["pose"]["pos"], float)
    x_axis = np.array([-1.0, 0.0, 0.0])  # the wall faces the robot: its x points back at it
    grip = start + 0.5 * server.app.view.gizmo.scale * x_axis  # middle of the x arrow
    page.drag(page.screen_point(grip), page.screen_point(grip + 0.33 * x_axis))
    moved = until(lambda: _wall(server)["pose"]["pos"] if _wall(server)["pose"] != wall["pose"] else None,
                  message="wall dragged")
    assert moved[0] == pytest.approx(start[0] - 0.35, abs=0.051)  # ~0.33 m along the arrow
    assert moved[0] / 0.05 == pytest.approx(round(moved[0] / 0.05), abs=1e-6)  # on the 5 cm grid
    assert moved[1] == pytest.approx(0.0) and moved[2] == pytest.approx(0.0)  # still on the floor
    assert server.session.editor.undo_label() == f"move {wall['id']}"

    page.tab("Object")
    page.fill("mass [kg]", "500")
    page.click("Apply parameters")
    page.expect_text("must be between 0.5 and 100")
    assert _wall(server)["params"] == {}  # nothing changed
    until(lambda: page.field("mass [kg]").input_value() == "8", message="field back at the stored value")
    assert server.session.editor.undo_label() == f"move {wall['id']}"


def test_template_then_preview_shows_coverage_growing(editor_server, open_page, until):
    import re

    server = editor_server()
    page = open_page(server)
    page.click("Use template")  # the picker starts on painting_wall
    until(lambda: server.session.task.name == "Painting wall", message="template applied")
    page.tab("Preview")
    page.fill("Seconds", "3")
    page.click("Run preview")
    seen = []
    pattern = re.compile(r"paint \(paint_coverage\): (\d+) %")

    def ended():
        text = page.page.locator("body").inner_text()
        match = pattern.search(text)
        if match:
            seen.append(int(match.group(1)))
        return next((word for word in ("Finished", "Cannot preview", "Preview stopped") if word in text), None)

    assert until(ended, timeout_s=90, message="preview ended") == "Finished", page.page.locator("body").inner_text()
    assert seen[-1] > 0 and len(set(seen)) >= 2  # coverage grew while we watched
    assert server.app.preview.last_frame.scores["paint"].progress == pytest.approx(seen[-1] / 100, abs=0.01)
    page.click("Back to editing")
    until(lambda: not server.app.preview.back_button.visible, message="back to editing")


def test_two_tabs_share_state_and_shortcuts(editor_server, open_page, until):
    server = editor_server()
    first, second = open_page(server), open_page(server)
    first.click("Add Table")
    table = until(lambda: server.session.task.object_ids(), message="table added")[0]
    second.tab("Scene")
    second.button(table).wait_for()  # the other tab's outliner shows it (and its scene has it)
    first.shortcut("Escape")
    until(lambda: server.session.selection is None, message="deselected")
    # Click the table top in the 3-D view of the other tab, once it has drawn the table: it is
    # selected (and highlighted) in both tabs.
    top = server.session.surfaces()[0].center
    second.synced()
    second.page.mouse.click(*second.screen_point(top))
    until(lambda: server.session.selection == table, message="clicked in the scene")
    first.expect_text(f"selected {table}")
    second.expect_text(f"selected {table}")
    assert server.app.nodes[table].state == "selected" and server.app.nodes[table].outline is not None
    second.shortcut("Control+d")  # duplicate the selection
    until(lambda: len(server.session.task.objects) == 2, message="duplicated")
    # The copy is the new object, and it becomes the selection (the selection may follow a moment
    # after the object appears, so wait for it rather than read it).
    duplicate = next(i for i in server.session.task.object_ids() if i != table)
    until(lambda: server.session.selection == duplicate, message="the copy selected")
    first.tab("Scene")
    first.button(duplicate).wait_for()
    first.shortcut("Delete")
    until(lambda: server.session.task.object_ids() == [table], message="deleted")
    second.page.get_by_role("button", name=duplicate, exact=True).wait_for(state="detached")
    second.shortcut("Control+z")
    until(lambda: len(server.session.task.objects) == 2, message="delete undone")


def test_remote_binding_requires_token(editor_server, open_page, until, chromium):
    server = editor_server(host="0.0.0.0")
    assert server.gated and server.token and "token=" in server.url
    local = f"http://127.0.0.1:{server.port}/"
    context = chromium.new_context()
    refused = context.new_page()
    response = refused.goto(local)
    assert response.status == 401 and "token" in refused.locator("body").inner_text()
    context.close()
    page = open_page(server, url=local + f"?token={server.token}")
    page.click("Add Table")
    until(lambda: server.session.task.objects, message="edit through the gate")


def test_download_upload_open(editor_server, open_page, until, tmp_path):
    server = editor_server(task=tasks.templates.make("drawer"))
    page = open_page(server)
    original = server.session.task.to_json()
    page.tab("Files")
    page.click("Download")  # viser offers the file as a link in a notification
    with page.page.expect_download() as download:
        page.page.get_by_text("task.json").click()
    downloaded = tmp_path / "downloaded.json"
    download.value.save_as(downloaded)
    assert tasks.load(downloaded).to_json() == original
    page.fill("File name", "drawer_copy")
    page.click("Save")
    until((server.session.folder.root / "drawer_copy.json").exists, message="saved")
    page.click("New empty task")
    until(lambda: not server.session.task.objects, message="empty task")
    page.page.locator("input[type=file]").set_input_files(str(downloaded))
    until(lambda: server.session.task.to_json() == original, message="uploaded")
    page.click("New empty task")
    until(lambda: not server.session.task.objects, message="empty again")
    page.click("Open")  # the folder's first file is chosen: drawer_copy
    until(lambda: server.session.task.to_json() == original, message="opened from the task folder")
    page.expect_text("drawer_copy.json")
