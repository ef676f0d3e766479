"""The editing API: operations, refusals, undo/redo, listeners."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tasks.editing import EditError, TaskEditor
from tasks.templates import make


@pytest.fixture
def editor():
    return TaskEditor(make("crate_lift"))


def test_add_gives_auto_ids_and_a_valid_document(editor):
    a = editor.add_object("crate")
    b = editor.add_object("crate", pose=([1.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]), params={"mass_kg": 12.0})
    assert (a, b) == ("crate_1", "crate_2")
    assert editor.task.object(b)["pose"]["quat"] == [1.0, 0.0, 0.0, 0.0]  # normalised
    assert editor.validate() == []
    assert editor.add_object("table", id="side_table") == "side_table"


def test_refused_edits_leave_document_and_history_unchanged(editor):
    before, counter = editor.task.to_json(), editor.counter
    with pytest.raises(EditError) as info:
        editor.set_param("crate", "mass_kg", 40.0)
    assert str(info.value) == "objects[0].params.mass_kg: must be between 0.5 and 25"
    assert info.value.path == "objects[0].params.mass_kg" and isinstance(info.value, ValueError)
    for bad in (lambda: editor.add_object("piano"), lambda: editor.add_object("paint_roller"),
                lambda: editor.add_object("crate", id="crate"), lambda: editor.move_object("crate", [0, 0, float("nan")]),
                lambda: editor.move_object("ghost", [0, 0, 0]), lambda: editor.set_param("crate", "colour", 1),
                lambda: editor.set_metadata(purpose="fun"), lambda: editor.set_goal({"id": "g", "type": "drawer_open",
                                                                                  "object": "ghost", "min_distance_m": 0.1}),
                lambda: editor.set_difficulty("x", {"crate": {"mass_kg": 0.1}}),
                lambda: editor.move_object("crate", [0, 0, 0], [0, 0, 0, 0])):
        with pytest.raises(EditError):
            bad()
    assert editor.task.data == before
    assert editor.counter == counter and not editor.can_undo


def test_move_duplicate_remove_and_undo(editor):
    editor.move_object("crate", [0.5, -0.3, 0.0])
    copy_id = editor.duplicate_object("crate")
    dup = editor.task.object(copy_id)
    assert dup["pose"]["pos"] == pytest.approx([0.6, -0.2, 0.0]) and dup["params"] == {"mass_kg": 5.0}
    editor.remove_object("crate")  # also removes the goal on it
    assert editor.task.goals == [] and editor.task.object_ids() == ["table", copy_id]
    assert all("crate" not in level["overrides"] for level in editor.task.data["difficulty"]["levels"].values())
    assert editor.validate() == []
    editor.undo()
    assert editor.task.object_ids() == ["crate", "table", copy_id] and len(editor.task.goals) == 1
    assert editor.validate() == []


def test_set_param_none_resets_to_default(editor):
    editor.set_param("crate", "mass_kg", None)
    assert editor.task.object("crate")["params"] == {}
    editor.undo()
    assert editor.task.object("crate")["params"] == {"mass_kg": 5.0}


def test_rename_updates_references(editor):
    editor.rename_object("table", "bench")
    assert editor.task.goals[0]["to_level"] == "bench/top"
    assert editor.validate() == []


def test_apply_template_is_one_undo_step(editor):
    editor.apply_template("painting_wall")
    assert editor.task.name == "Painting wall"
    assert editor.undo() and editor.task == make("crate_lift")
    assert editor.redo() and editor.task == make("painting_wall")


def test_listeners_modified_flag_and_batches(editor):
    changes = []
    unsubscribe = editor.subscribe(changes.append)
    assert not editor.modified
    with editor.batch("drag crate"):
        for x in (0.1, 0.2, 0.3):
            editor.move_object("crate", [x, 0.0, 0.0])
    assert [c.kind for c in changes] == ["do"] * 4 and changes[-1].label == "drag crate"
    assert changes[-1].object_ids == {"crate"} and changes[-1].sections == {"objects"}
    assert editor.modified and editor.undo_label() == "drag crate"
    editor.mark_saved()
    assert not editor.modified
    editor.undo()  # the whole drag at once
    assert editor.task.object("crate")["pose"]["pos"] == [0.35, -0.25, 0.0] and editor.modified
    editor.redo()
    assert not editor.modified and editor.task.object("crate")["pose"]["pos"] == [0.3, 0.0, 0.0]
    unsubscribe()
    editor.set_metadata(notes="x")
    assert changes[-1].kind == "redo"


def test_a_failing_batch_is_rolled_back(editor):
    before = editor.task.to_json()
    with pytest.raises(EditError):
        with editor.batch("bad"):
            editor.move_object("crate", [1.0, 0.0, 0.0])
            editor.set_param("crate", "mass_kg", 100.0)
    assert editor.task.data == before and not editor.can_undo


def test_goal_and_difficulty_edits(editor):
    editor.set_goal({"id": "lift", "type": "crate_transfer", "object": "crate", "from_level": "floor",
                     "to_level": "table", "repetitions": 10})
    assert len(editor.task.goals) == 1 and editor.task.goals[0]["repetitions"] == 10
    editor.set_difficulty("stage_7", {"crate": {"mass_kg": 25.0}}, description="heaviest", activate=True)
    assert editor.task.active_overrides() == {"crate": {"mass_kg": 25.0}}
    assert editor.task.object_params("crate") == {"mass_kg": 25.0}
    assert editor.validate() == []
    editor.remove_goal("lift")
    assert editor.task.goals == []
    for _ in range(3):
        editor.undo()
    assert editor.task == make("crate_lift")


def test_two_hundred_objects_stay_cheap():
    """Each edit touches only what it changes: editing among 200 objects does not copy the document."""
    editor = TaskEditor(make("painting_wall"))
    ids = [editor.add_object("crate", pose=([0.01 * i, 2.0, 0.0], [1, 0, 0, 0])) for i in range(200)]
    assert editor.validate() == []
    objects_list = editor.task.data["objects"]
    editor.move_object(ids[150], [3.0, 3.0, 0.0])
    editor.undo()
    assert editor.task.data["objects"] is objects_list  # edited in place, not replaced
    assert len(editor.task.objects) == 202


OPS = st.lists(st.tuples(st.sampled_from(["add", "move", "dup", "remove", "param", "meta", "undo", "redo"]),
                         st.integers(0, 50), st.floats(0.5, 25.0)), max_size=25)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(OPS)
def test_undo_all_restores_the_start_and_redo_all_the_end(ops):
    editor = TaskEditor(make("crate_lift"))
    start = editor.task.to_json()
    for op, k, value in ops:
        ids = editor.task.object_ids()
        target = ids[k % len(ids)] if ids else None
        try:
            if op == "add":
                editor.add_object("crate", params={"mass_kg": value})
            elif op == "move" and target:
                editor.move_object(target, [value / 10, -value / 10, 0.0], [1, 0, 0, value / 25])
            elif op == "dup" and target:
                editor.duplicate_object(target)
            elif op == "remove" and target:
                editor.remove_object(target)
            elif op == "param" and target and editor.task.object(target)["asset"] == "crate":
                editor.set_param(target, "mass_kg", value)
            elif op == "meta":
                editor.set_metadata(notes=f"n{k}")
            elif op == "undo":
                editor.undo()
            elif op == "redo":
                editor.redo()
        except EditError:
            pass
    assert editor.validate() == []
    while editor.redo():  # the tip of the history
        pass
    end = editor.task.to_json()
    while editor.undo():
        pass
    assert editor.task.data == start and not editor.modified
    while editor.redo():
        pass
    assert editor.task.data == end
