"""The server-side folder of task files, and autosave.

File names come from the browser, so they are reduced to one safe component: letters, digits,
`-`, `_`, `.` (not leading), at most 80 characters, always ending in `.json`. Nothing outside the
folder is ever read or written.
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path
from typing import Callable

_SAFE_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,75}$")
AUTOSAVE_DIR = ".autosave"


class TaskNameError(ValueError):
    pass


def safe_name(name: str) -> str:
    """`name` as a file name inside the folder (`.json` added), or `TaskNameError` naming the rule."""
    name = name.strip()
    if name.lower().endswith(".json"):
        name = name[:-5]
    if not _SAFE_NAME.match(name) or ".." in name:
        raise TaskNameError(
            f"file name {name!r}: must be 1-76 letters, digits, '-', '_' or '.', not starting with '.'")
    return name + ".json"


class TaskFolder:
    """Task files (`*.json`) in one folder on the server."""

    def __init__(self, root: str | Path):
        self.root = Path(root).expanduser().resolve()
        self.root.mkdir(parents=True, exist_ok=True)

    def names(self) -> list[str]:
        return sorted(p.name for p in self.root.glob("*.json") if p.is_file())

    def path(self, name: str) -> Path:
        return self.root / safe_name(name)

    def autosave_path(self, name: str) -> Path:
        folder = self.root / AUTOSAVE_DIR
        folder.mkdir(exist_ok=True)
        return folder / safe_name(name)


class Autosaver:
    """Calls `save()` once the document has been quiet for `delay_s` after a change (debounced),
    from a background thread. `touch()` reports a change; `stop()` ends the thread."""

    def __init__(self, save: Callable[[], None], delay_s: float = 2.0):
        self._save, self.delay_s = save, delay_s
        self._changed_at: float | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stopped = False
        self.last_error: str | None = None
        self.saves = 0
        self._thread = threading.Thread(target=self._run, name="editor-autosave", daemon=True)
        self._thread.start()

    def touch(self) -> None:
        with self._lock:
            self._changed_at = time.monotonic()
        self._wake.set()

    def stop(self) -> None:
        self._stopped = True
        self._wake.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stopped:
            with self._lock:
                changed_at = self._changed_at
            if changed_at is None:
                self._wake.wait()
                self._wake.clear()
                continue
            remaining = changed_at + self.delay_s - time.monotonic()
            if remaining > 0:
                self._wake.wait(remaining)
                self._wake.clear()
                continue
            with self._lock:
                if self._changed_at != changed_at:
                    continue
                self._changed_at = None
            try:
                self._save()
                self.saves += 1
                self.last_error = None
            except (OSError, ValueError) as exc:
                self.last_error = str(exc)
