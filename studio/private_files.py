"""Files that hold patient data (recordings, reproductions over a recording, biomechanics reports,
clinic exports) are private to the user who wrote them: mode 0600 for files, 0700 for folders,
whatever the umask. Task documents are not patient data and follow the umask (`tasks.save`).

    with open_private(path, "w", newline="") as f: ...
    write_private_bytes(path, data)
    make_private_folder(path)
"""

from __future__ import annotations

import os
from pathlib import Path

FILE_MODE = 0o600
FOLDER_MODE = 0o700


def open_private(path, mode: str = "w", **kwargs):
    """`open(path, mode, ...)` for writing a file readable and writable by its owner only.

    An existing file is truncated (or appended to, mode "a") and its mode set to 0600 too."""
    if not any(flag in mode for flag in "wax"):
        raise ValueError(f"mode: open_private is for writing, got {mode!r}")
    flags = os.O_WRONLY | os.O_CREAT
    flags |= os.O_APPEND if "a" in mode else (os.O_EXCL if "x" in mode else os.O_TRUNC)
    fd = os.open(path, flags, FILE_MODE)
    try:
        os.fchmod(fd, FILE_MODE)  # an existing file keeps its old mode through os.open
        return os.fdopen(fd, mode, **kwargs)
    except BaseException:
        os.close(fd)
        raise


def write_private_bytes(path, data: bytes) -> Path:
    with open_private(path, "wb") as f:
        f.write(data)
    return Path(path)


def write_private_text(path, text: str) -> Path:
    with open_private(path, "w", encoding="utf-8", newline="") as f:
        f.write(text)
    return Path(path)


def make_private_folder(path) -> Path:
    """Create `path` with mode 0700 (its parent must exist); an existing folder is left as it is."""
    path = Path(path)
    if not path.is_dir():
        path.mkdir(mode=FOLDER_MODE)
        os.chmod(path, FOLDER_MODE)  # mkdir's mode is masked by the umask
    return path
