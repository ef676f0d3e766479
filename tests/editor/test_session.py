"""The editor session without a browser: palette, snapping onto surfaces, refused edits, history, files."""

import json

import pytest

import tasks
from tasks.editing import EditError

from studio.editor.session import EditorSession
from studio.editor.storage import TaskFolder


@pytest.fixture
def session(tmp_path):
    s = EditorSession(TaskFolder(tmp_path), autosave_delay_s=None)
    yield s
    s.close()


def test_palette_adds_on_floor_and_selects(session):
    wall = session.add_from_palette("wall_panel")
    assert session.selection == wall
    assert session.task.object(wall)["pose"]["pos"][2] == 0.0
    second = session.add_from_palette("wall_panel")
    p1, p2 = (session.task.object(i)["pose"]["pos"] for i in (wall, second))
    assert p1 != p2  # a free spot, not on top of the first one


def test_tool_goes_on_flange(session):
    assert session.add_from_palette("paint_roller") is None
    assert session.task.data["robot"]["tool"]["asset"] == "paint_roller"
    assert session.task.objects == []


def test_move_snaps_onto_table_top(session):
    table = session.add_from_palette("table")
    wall = session.add_from_palette("wall_panel")
    table_pos = session.task.object(table)["pose"]["pos"]
    pose = session.move(wall, (table_pos[0] + 0.13, table_pos[1] - 0.02, 0.9))
    height = 0.75  # the table's default height_m: its `top` support surface
    assert pose["pos"] == pytest.approx([round((table_pos[0] + 0.13) / 0.05) * 0.05,
                                         round((table_pos[1] - 0.02) / 0.05) * 0.05, height])
    pose = session.move(wall, (5.0, 5.0, 0.9))  # nothing under it: the floor
    assert pose["pos"][2] == 0.0


def test_refused_parameter_changes_nothing(session):
    wall = session.add_from_palette("wall_panel")
    before = session.task.to_json()
    history = session.editor.undo_label()
    with pytest.raises(EditError) as refused:
        session.set_params(wall, {"height_m": 1.0, "mass_kg": 500.0})
    assert refused.value.path.endswith("params.mass_kg") and "between 0.5 and 100" in refused.value.rule
    assert session.task.to_json() == before and session.editor.undo_label() == history


def test_params_one_undo_step(session):
    wall = session.add_from_palette("wall_panel")
    assert session.set_params(wall, {"height_m": 1.2, "width_m": 0.56}) == ["height_m"]  # width is default
    assert session.task.object(wall)["params"] == {"height_m": 1.2}
    session.undo()
    assert session.task.object(wall)["params"] == {}
    session.redo()
    assert session.task.object(wall)["params"] == {"height_m": 1.2}


def test_delete_duplicate_and_selection(session):
    wall = session.add_from_palette("wall_panel")
    copy = session.duplicate_selected()
    assert copy != wall and session.selection == copy
    assert session.task.object(copy)["asset"] == "wall_panel"
    assert session.delete_selected() == copy
    assert session.selection is None and session.task.object_ids() == [wall]
    session.undo()
    assert set(session.task.object_ids()) == {wall, copy}


def test_save_load_roundtrip_and_modified(session, tmp_path):
    wall = session.add_from_palette("wall_panel")
    session.add_from_palette("paint_roller")
    assert session.editor.modified
    with pytest.raises(EditError, match="file name"):
        session.save()
    path = session.save("painting")
    assert not session.editor.modified and session.file_name == "painting.json"
    assert tasks.load(path).object(wall)["asset"] == "wall_panel"
    session.new_empty()
    assert session.task.objects == []
    session.load("painting")
    assert session.task.object_ids() == [wall] and session.file_name == "painting.json"


def test_upload_garbage_refused(session):
    session.add_from_palette("table")
    session.add_from_palette("paint_roller")
    before = session.task.to_json()
    for content in (b"\x00\xff garbage", b"{}", json.dumps({"schema": "x"}).encode()):
        with pytest.raises(ValueError):
            session.upload("bad.json", content)
        assert session.task.to_json() == before
    name, content = session.download()
    session.new_empty()
    session.upload(name, content)
    assert session.task.to_json() == before


def test_autosave_writes_aside(session):
    session.add_from_palette("table")
    path = session.autosave()
    assert path.parent.name == ".autosave"
    assert json.loads(path.read_text()) == session.task.data  # saved even when not yet valid
