"""The typed view (`tasks.model.TaskSpec`) of the document under edit, for the page's reads.

`task.spec` validates the whole document first (tens of ms for 200 objects) and refuses an invalid
one; the page must keep showing a document while it is being fixed, and the live checks validate
it off the GUI thread anyway. So the page reads the typed sections parsed without validation, once
per document version (`Task.version`, bumped by every edit), and only when a panel asks.
"""

from __future__ import annotations

import threading

from tasks.model import TaskSpec

_lock = threading.Lock()
_last: tuple = (None, None, None)  # (document dict, version, spec)


def spec_of(task) -> TaskSpec:
    """`task`'s sections typed (not validated: the checks say what is wrong)."""
    global _last
    data, version = task.data, task.version
    with _lock:
        if _last[0] is data and _last[1] == version:
            return _last[2]
    spec = TaskSpec.from_json(data)
    with _lock:
        _last = (data, version, spec)
    return spec


def params_by_object(task) -> dict[str, dict]:
    """Every object's own parameters with the active difficulty level's on top, by id, in one pass
    (`Task.object_params` looks its object up by id: quadratic over all objects)."""
    level = task.active_overrides()
    return {o["id"]: {**o["params"], **level.get(o["id"], {})} for o in task.objects}
