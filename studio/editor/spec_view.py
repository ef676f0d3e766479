"""The typed view (`tasks.model`) of the document under edit, for the page's reads.

`task.spec` validates the whole document first (tens of ms for 200 objects) and refuses an invalid
one; the page must keep showing a document while it is being fixed, and the live checks validate
it off the GUI thread anyway. So the page reads typed sections parsed without validation, each
once per document version (`Task.version`, bumped by every edit) and only when a panel asks for
it: placing a new item reads the robot and the patient, not the 200 objects.

This module is the editor's one reader of the raw document; everything else reads the types.
"""

from __future__ import annotations

import threading
import typing

from tasks.model import TaskSpec

_HINTS = typing.get_type_hints(TaskSpec)


class SpecView:
    """`view.robot`, `view.patient`, `view.metadata`, `view.difficulty`: the sections as
    `tasks.model` dataclasses; `view.spec` the whole `TaskSpec`."""

    def __init__(self, data: dict):
        self._data = data
        self._sections: dict[str, object] = {}

    def _section(self, name: str):
        if name not in self._sections:
            self._sections[name] = _HINTS[name].from_json(self._data.get(name))
        return self._sections[name]

    robot = property(lambda self: self._section("robot"))
    patient = property(lambda self: self._section("patient"))
    metadata = property(lambda self: self._section("metadata"))
    difficulty = property(lambda self: self._section("difficulty"))

    @property
    def spec(self) -> TaskSpec:
        if "*" not in self._sections:
            self._sections["*"] = TaskSpec.from_json(self._data)
        return self._sections["*"]


_lock = threading.Lock()
_last: tuple = (None, None, None)  # (document dict, version, view)


def spec_of(task) -> SpecView:
    """`task`'s sections typed (not validated: the checks say what is wrong)."""
    global _last
    data, version = task.data, task.version
    with _lock:
        if _last[0] is data and _last[1] == version:
            return _last[2]
        _last = (data, version, SpecView(data))
        return _last[2]


def params_by_object(task) -> dict[str, dict]:
    """Every object's own parameters with the active difficulty level's on top, by id, in one pass
    (`Task.object_params` looks its object up by id: quadratic over all objects)."""
    level = task.active_overrides()
    return {o["id"]: {**o["params"], **level.get(o["id"], {})} for o in task.objects}
