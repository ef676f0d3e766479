"""The task document in memory, and reading/writing it.

A `Task` is a thin wrapper around the plain JSON dict (`task.data`), so the editor can deep-copy,
diff and serialise it cheaply and the file format *is* the in-memory format. Treat `task.data` as
read-only outside `tasks.editing` (which records every change for undo).

Files are UTF-8 JSON with a stable layout (fixed key order, 2-space indent, trailing newline) and are
written atomically (temporary file in the same folder, then rename). Older versions are upgraded on
load by the functions registered in `MIGRATIONS`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterator

from tasks.goals.registry import generation as goal_generation
from tasks.schema import SCHEMA_ID, VERSION
from tasks.validation import TaskValidationError, validate

MAX_FILE_BYTES = 20 * 1024 * 1024

# version N -> function turning a version-N document into a version-(N+1) one (pure: returns a dict).
MIGRATIONS: dict[int, Callable[[dict], dict]] = {}


def migration(from_version: int):
    """Decorator registering `migrate_vN_to_vN+1` for documents of `from_version`."""
    def register(func: Callable[[dict], dict]) -> Callable[[dict], dict]:
        if from_version in MIGRATIONS:
            raise ValueError(f"a migration from version {from_version} is already registered")
        MIGRATIONS[from_version] = func
        return func
    return register


def migrate(data: dict) -> dict:
    """Apply the registered migrations until `data` has the current VERSION."""
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool):
        return data  # validation reports the bad version
    if version > VERSION:
        raise TaskValidationError([("version", f"{version} is newer than this studio reads ({VERSION})")])
    while version < VERSION:
        step = MIGRATIONS.get(version)
        if step is None:
            raise TaskValidationError([("version", f"no migration from version {version} (current {VERSION})")])
        data = step(copy_json(data))
        if data.get("version") != version + 1:
            raise RuntimeError(f"migration from version {version} did not produce version {version + 1}")
        version += 1
    return data


class Task:
    """A task document: `data` is the plain JSON dict (see `tasks.schema`); `spec` is its typed view.

        task.spec                 # tasks.model.TaskSpec: frozen dataclasses, parsed once per version
        task.spec.robot.base.pos  # read typed fields, not task.data[...]
        task.resolved             # tasks.resolved.ResolvedTask: assets resolved, difficulty applied
        task.spec.goals[0]        # the goal type's dataclass (tasks.goals), e.g. .min_fraction

    `spec` and `resolved` are built on first use and kept while the document stays the same: a
    change through `tasks.editing.TaskEditor` bumps `version` (`touch()`), and a document changed in
    place any other way is noticed by comparing it with the copy the view was built from. Building
    `spec` validates the document (raises `TaskValidationError`), so `validate()` of an unchanged
    document costs nothing. Treat `data` as read-only outside `tasks.editing`."""

    __slots__ = ("data", "version", "_views")

    def __init__(self, data: dict):
        self.data = data
        self.version = 0
        self._views = None  # [data it was built from, its copy, (version, goal registry), spec, resolved or None]

    def touch(self) -> None:
        """The document changed (called by `TaskEditor` on every primitive edit)."""
        self.version += 1

    def _fresh_views(self):
        views = self._views
        if (views is not None and views[0] is self.data and views[2] == (self.version, goal_generation())
                and views[1] == self.data):
            return views
        return None

    @property
    def spec(self):
        """The typed document (`tasks.model.TaskSpec`), validated and parsed once per version."""
        views = self._fresh_views()
        if views is None:
            from tasks.model import TaskSpec

            validate(self.data)
            key = (self.version, goal_generation())  # a goal type (un)registered changes what is valid
            views = self._views = [self.data, copy_json(self.data), key, TaskSpec.from_json(self.data), None]
        return views[3]

    @property
    def resolved(self):
        """The spec resolved against the asset library (`tasks.resolved.ResolvedTask`), once per version."""
        spec = self.spec
        views = self._views
        if views[4] is None:
            from tasks.resolved import resolve

            views[4] = resolve(spec)
        return views[4]

    @classmethod
    def from_json(cls, data: Any) -> "Task":
        """Migrate and validate a parsed JSON value (raises `TaskValidationError`)."""
        if isinstance(data, dict):
            data = migrate(data)
        return cls(validate(data))

    def to_json(self) -> dict:
        """A deep copy of the document as plain JSON values."""
        return copy_json(self.data)

    def copy(self) -> "Task":
        twin = Task(copy_json(self.data))
        if self._fresh_views() is not None:  # the same document: share its (immutable) views
            twin._views = [twin.data, self._views[1], (0, self._views[2][1]), self._views[3], self._views[4]]
        return twin

    def dumps(self) -> str:
        return dumps(self)

    def validate(self) -> "Task":
        """Raise `TaskValidationError` unless the document is valid (free when already checked)."""
        self.spec
        return self

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Task) and self.data == other.data

    def __repr__(self) -> str:
        return f"Task({self.name!r}, {len(self.objects)} objects, {len(self.goals)} goals)"

    # read-only conveniences
    @property
    def name(self) -> str:
        return self.data.get("metadata", {}).get("name", "")

    @property
    def objects(self) -> list[dict]:
        return self.data.get("objects", [])

    @property
    def goals(self) -> list[dict]:
        return self.data.get("goals", [])

    def object_ids(self) -> list[str]:
        return [o["id"] for o in self.objects]

    def object(self, object_id: str) -> dict:
        return self.objects[self.object_index(object_id)]

    def object_index(self, object_id: str) -> int:
        for i, obj in enumerate(self.objects):
            if obj.get("id") == object_id:
                return i
        raise KeyError(f"no object with id {object_id!r}")

    def goal(self, goal_id: str) -> dict:
        for goal in self.goals:
            if goal.get("id") == goal_id:
                return goal
        raise KeyError(f"no goal with id {goal_id!r}")

    def active_overrides(self) -> dict[str, dict]:
        """Parameter overrides of the active difficulty level, by object id."""
        difficulty = self.data.get("difficulty", {})
        level = difficulty.get("levels", {}).get(difficulty.get("active"), {})
        return level.get("overrides", {})

    def object_params(self, object_id: str) -> dict:
        """The object's own overrides with the active difficulty level's on top (not yet resolved)."""
        return {**self.object(object_id).get("params", {}), **self.active_overrides().get(object_id, {})}


def copy_json(value: Any) -> Any:
    """Deep copy of plain JSON values (several times faster than `copy.deepcopy`)."""
    if isinstance(value, dict):
        return {k: copy_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [copy_json(v) for v in value]
    return value


def diff(a: Any, b: Any, path: tuple = ()) -> Iterator[tuple]:
    """Paths (tuples of keys/indices) where two JSON values differ, outermost first."""
    if isinstance(a, Task):
        a = a.data
    if isinstance(b, Task):
        b = b.data
    if isinstance(a, dict) and isinstance(b, dict):
        for key in list(a) + [k for k in b if k not in a]:
            if key not in a or key not in b:
                yield path + (key,)
            else:
                yield from diff(a[key], b[key], path + (key,))
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            yield from diff(x, y, path + (i,))
    elif a != b or type(a) is not type(b):
        yield path


# ---------------------------------------------------------------- text <-> Task

_KEY_ORDER = ["schema", "version", "metadata", "robot", "patient", "objects", "goals", "difficulty", "ar",
              "id", "type", "name", "author", "purpose", "notes", "model", "asset", "base", "pose", "pos",
              "quat", "tool", "admittance", "home", "joints_rad", "tool_pose", "stance", "affected_side", "handedness", "object", "face",
              "active", "levels", "description", "params", "overrides"]
_RANK = {k: i for i, k in enumerate(_KEY_ORDER)}


def canonical(value: Any) -> Any:
    """The same JSON value with keys in a fixed order (known keys first, the rest alphabetical)."""
    if isinstance(value, dict):
        keys = sorted(value, key=lambda k: (_RANK.get(k, len(_RANK)), k))
        return {k: canonical(value[k]) for k in keys}
    if isinstance(value, list):
        return [canonical(v) for v in value]
    return value


def dumps(task: Task | dict) -> str:
    """The stable text layout: canonical key order, 2-space indent, lists of plain values on one line."""
    data = task.data if isinstance(task, Task) else task
    return _emit(canonical(data), "") + "\n"


def _emit(value: Any, indent: str) -> str:
    inner = indent + "  "
    if isinstance(value, dict):
        if not value:
            return "{}"
        items = [f"{inner}{json.dumps(k, ensure_ascii=False)}: {_emit(v, inner)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"
    if isinstance(value, list):
        if all(not isinstance(v, (dict, list)) for v in value):
            return "[" + ", ".join(_scalar(v) for v in value) + "]"
        return "[\n" + ",\n".join(inner + _emit(v, inner) for v in value) + "\n" + indent + "]"
    return _scalar(value)


def _scalar(value: Any) -> str:
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def _reject_constant(name: str):
    raise ValueError(f"not valid JSON: {name} is not a JSON number")


def parse(text: str | bytes) -> Any:
    """Parse JSON text (or UTF-8 bytes) with one-line errors; NaN/Infinity are refused."""
    if isinstance(text, (bytes, bytearray)):
        if len(text) > MAX_FILE_BYTES:
            raise ValueError(f"task document is larger than {MAX_FILE_BYTES // 2**20} MB")
        try:
            text = bytes(text).decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise ValueError(f"not a UTF-8 text file (bad byte at offset {exc.start})") from None
    if "\x00" in text:
        raise ValueError("not a JSON text file (contains NUL bytes)")
    if not text.strip():
        raise ValueError("not valid JSON: the document is empty")
    try:
        return json.loads(text, parse_constant=_reject_constant, parse_int=_bounded_int)
    except json.JSONDecodeError as exc:
        raise ValueError(f"not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:
        raise ValueError("not valid JSON: nested too deeply") from None


MAX_INT_DIGITS = 30  # far beyond any count or id a task holds; Python refuses very long ones itself


def _bounded_int(digits: str) -> int:
    if len(digits.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"not valid JSON: a whole number with {len(digits.lstrip('-'))} digits "
                         f"(at most {MAX_INT_DIGITS})")
    return int(digits)


def loads(text: str | bytes) -> Task:
    """Parse, migrate and validate a task document (raises ValueError subclasses, one line each)."""
    return Task.from_json(parse(text))


def load(path: str | os.PathLike) -> Task:
    """Read a task file. Raises OSError for unreadable files, ValueError for bad content."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder, not a task file")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ValueError(f"{path}: task document is larger than {MAX_FILE_BYTES // 2**20} MB")
        text = path.read_bytes()
    except OSError as exc:  # one line naming the file: "paint.json: no such file"
        reason = "no such file" if isinstance(exc, FileNotFoundError) else (exc.strerror or str(exc)).lower()
        raise type(exc)(f"{path}: {reason}") from None
    return loads(text)


def save(task: Task, path: str | os.PathLike, validate_first: bool = True) -> Path:
    """Write `task` to `path` atomically in the stable layout; validates first unless told not to."""
    if validate_first:
        task.validate()
    text = dumps(task)
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a task file is not private
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def _umask() -> int:
    mask = os.umask(0o022)  # reading the umask means setting it; put it straight back
    os.umask(mask)
    return mask


def new_task_data(name: str = "Untitled task", purpose: str = "ADL", author: str = "") -> dict:
    """A minimal valid document (no objects, no goals) to start from; the tool is the default handle."""
    return {
        "schema": SCHEMA_ID,
        "version": VERSION,
        "metadata": {"name": name, "author": author, "purpose": purpose, "notes": ""},
        "robot": {
            "model": "sia5",
            "base": {"pos": [0.0, 0.0, 0.0], "quat": [1.0, 0.0, 0.0, 0.0]},
            "tool": {"asset": DEFAULT_TOOL, "params": {}},
            "admittance": default_admittance(),
        },
        "patient": {"stance": {"pos": [0.0, -0.8, 0.0], "quat": [0.7071068, 0.0, 0.0, 0.7071068]},
                    "affected_side": "none", "handedness": "right"},
        "objects": [],
        "goals": [],
        "difficulty": {"active": "default", "levels": {"default": {"description": "", "overrides": {}}}},
    }


DEFAULT_TOOL = "handle_grip"


def default_admittance() -> dict:
    """Ch. 7-like admittance: light virtual mass and moderate damping, no stiffness in free space."""
    return {
        "mass_kg": [2.0, 2.0, 2.0],
        "damping_n_s_per_m": [40.0, 40.0, 40.0],
        "stiffness_n_per_m": [0.0, 0.0, 0.0],
        "inertia_kg_m2": [0.05, 0.05, 0.05],
        "rot_damping_n_m_s_per_rad": [2.0, 2.0, 2.0],
        "rot_stiffness_n_m_per_rad": [0.0, 0.0, 0.0],
    }


def is_finite_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
