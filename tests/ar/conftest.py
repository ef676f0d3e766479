"""Shared fixtures of the AR tests."""
import pytest

import tasks
from tasks.templates import make

SMALL = [320, 200]  # px: a small projector, for fast renders


@pytest.fixture(scope="session")
def small_task(tmp_path_factory):
    """The painting wall with a small projector above the screen, covering it."""
    data = make("painting_wall").to_json()
    data["ar"]["projector"].update(resolution=SMALL, throw_ratio=0.9,
                                   pose={"pos": [0.55, 0.0, 2.6], "quat": [0.0, 1.0, 0.0, 0.0]})
    path = tmp_path_factory.mktemp("task") / "wall.json"
    tasks.save(tasks.Task.from_json(data), path)
    return path
