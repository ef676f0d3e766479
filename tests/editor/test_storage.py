"""The task folder accepts only safe names; autosave waits until edits pause."""

import threading
import time

import pytest

from studio.editor.storage import Autosaver, TaskFolder, TaskNameError, safe_name


@pytest.mark.parametrize("name", ["../x", "/etc/passwd", "a/b", ".hidden", "", "a" * 90, "x\0y", "..json"])
def test_unsafe_names_refused(name):
    with pytest.raises(TaskNameError, match="file name"):
        safe_name(name)


def test_names_stay_in_folder(tmp_path):
    folder = TaskFolder(tmp_path / "tasks")
    assert folder.path("painting").parent == folder.root
    assert folder.path("painting.json").name == "painting.json"
    folder.path("b").write_text("{}")
    folder.path("a").write_text("{}")
    assert folder.names() == ["a.json", "b.json"]
    assert folder.autosave_path("a").parent.parent == folder.root


def test_autosave_debounces():
    """A save comes only once the edits have paused for the delay: never sooner than the delay
    after the newest touch before it, and one save for a burst whose touches came closer together
    than the delay (measured, so a stalled machine cannot make the test wrong)."""
    delay = 0.3
    saved = threading.Event()
    calls, touches = [], []

    def save():
        calls.append(time.monotonic())
        saved.set()

    autosaver = Autosaver(save, delay_s=delay)
    try:
        for _ in range(5):  # a burst of edits
            touches.append(time.monotonic())
            autosaver.touch()
            time.sleep(0.05)
        assert saved.wait(30.0)
        time.sleep(2 * delay)
        for call in calls:
            assert call - max(t for t in touches if t <= call) >= delay  # not before the edits went quiet
        gaps = [b - a for a, b in zip(touches, touches[1:])]
        if max(gaps) < delay:
            assert len(calls) == 1  # one save for the whole burst
        assert calls[-1] > touches[-1]  # the last edit was saved
    finally:
        autosaver.stop()
