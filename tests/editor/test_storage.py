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
    saved = threading.Event()
    calls = []

    def save():
        calls.append(time.monotonic())
        saved.set()

    autosaver = Autosaver(save, delay_s=0.3)
    try:
        start = time.monotonic()
        for _ in range(5):  # a burst of edits
            autosaver.touch()
            time.sleep(0.05)
        assert saved.wait(3.0)
        time.sleep(0.5)
        assert len(calls) == 1  # one save for the whole burst
        assert calls[0] - start >= 0.3 + 0.2  # not before the burst went quiet
    finally:
        autosaver.stop()
