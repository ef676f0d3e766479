"""The page's panels and their refresh table: what an edit changed comes from the change record
(its actions and ids), every edit from a panel runs under the session lock."""

import threading

import pytest

import tasks
from tasks.editing import ACTIONS, TaskEditor

from studio.editor.app import REFRESH, parts_for




def test_change_actions_name_what_each_edit_did():
    editor = TaskEditor(tasks.templates.make("painting_wall"))
    seen = []
    editor.subscribe(seen.append)
    crate = editor.add_object("crate", pose=([0.5, 0.5, 0.0], [1, 0, 0, 0]))
    editor.move_object(crate, [0.6, 0.5, 0.0])
    editor.set_param(crate, "mass_kg", 3.0)
    editor.rename_object(crate, "box")
    editor.set_metadata(name="Renamed")
    editor.set_patient(affected_side="left")
    editor.set_robot_base((0.0, 0.1, 0.0))
    editor.set_tool("paint_roller")
    editor.set_difficulty("harder", {"box": {"mass_kg": 5.0}}, activate=True)
    editor.remove_object("box")  # also drops its override in "harder"
    editor.apply_template("drawer")
    assert [c.action for c in seen] == ["add", "move", "param", "rename", "metadata", "patient", "robot", "tool",
                                        "difficulty", "remove", "replace"]
    assert seen[-2].actions == {"remove", "difficulty"} and seen[-2].object_ids == {"box"}
    assert seen[0].object_ids == {crate}
    editor.undo()
    editor.undo()
    assert seen[-1].kind == "undo" and seen[-1].action == "remove"  # the command's own action
    editor.redo()
    assert seen[-1].kind == "redo" and seen[-1].action == "remove"
    assert set(REFRESH) == set(ACTIONS) and all(c.action in ACTIONS for c in seen)


def test_refresh_follows_the_change_record_not_its_label(served):
    """A batch of moves labelled "add remove rename" does not rebuild the list of objects; a whole
    document replaced under the label "move" refreshes every part."""
    server = served(tasks.templates.make("painting_wall"))
    session, app = server.session, server.app
    calls = []
    for name, part in list(app._parts.items()):
        app._parts[name] = (lambda n, p: lambda change: (calls.append(n), p(change)))(name, part)
    seen = []
    session.editor.subscribe(seen.append)
    with session.lock, session.editor.batch("add remove rename"):
        session.editor.move_object("wall", [1.1, 0.0, 0.0])
    assert seen[-1].label == "add remove rename" and seen[-1].actions == {"move"}
    assert set(calls) == REFRESH["move"] == parts_for(seen[-1])
    assert "outliner" not in calls
    assert tuple(app.nodes["wall"].frame.position) == pytest.approx((1.1, 0.0, 0.0))
    calls.clear()
    with session.lock:
        session.editor.replace(tasks.templates.make("drawer"), "move")
    assert set(calls) == set(app._parts)
    assert set(app.scene_panel.buttons) == set(session.task.object_ids())


@pytest.mark.slow
def test_two_threads_hammering_edits_undo_and_redo_leave_one_whole_history(served):
    """One thread edits through the panels (metadata, patient, robot base, palette, moves), the other
    undoes and redoes through the page's buttons. Afterwards the scene shows the document, the
    document is valid, and its history is whole: undoing everything gives the start, redoing
    everything gives the end."""
    server = served(tasks.templates.make("painting_wall"))
    session, app = server.session, server.app
    panel = app.task_panel
    start = session.task.to_json()
    errors = []
    stop = threading.Event()

    def editing():
        try:
            for i in range(20):
                panel.task_name.value = f"Task {i}"
                app._guarded(None, panel.apply_metadata)
                panel.people["stance x"].value = -0.3 - 0.01 * (i % 5)
                app._guarded(None, panel.apply_patient)
                panel.people["base y"].value = 0.01 * (i % 7)
                app._guarded(None, panel.apply_robot_base)
                crate = app._guarded(None, lambda: session.add_from_palette("crate"))
                if isinstance(crate, str):
                    app._guarded(None, lambda: session.move(crate, (0.5 + 0.01 * i, 0.8, 0.0), snap=False))
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)
        finally:
            stop.set()

    def history():
        try:
            for _ in range(60):
                if stop.is_set():
                    break
                app._guarded(None, session.undo)
                app._guarded(None, session.redo)
                app._guarded(None, session.redo)
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=editing), threading.Thread(target=history)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=300)
    assert not errors and not any(t.is_alive() for t in threads)
    with session.lock:
        end = session.task.to_json()
        assert tasks.validation_errors(session.task.data) == []
        assert set(app.nodes) == set(session.task.object_ids()) == set(app.scene_panel.buttons)
        for obj in session.task.objects:
            assert tuple(app.nodes[obj["id"]].frame.position) == pytest.approx(obj["pose"]["pos"])
        steps = 0
        while session.undo():
            steps += 1
        assert session.task.to_json() == start and steps > 0
        while session.redo():
            steps -= 1
        assert session.task.to_json() == end and steps == 0
