"""Checking a command's input the same way everywhere: names chosen from a list (with a "did you
mean" for typos), input files, and output paths.

Outputs go into folders that exist: a command never creates a folder you named for a file (a typo
in a path would scatter files), it refuses with one line. A report folder (`-o REPORT_DIR`) is
itself the output and is created, but its parent folder must exist.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Iterable


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """"; did you mean X?" for the closest of `choices` to `word` (case-insensitive), else ""."""
    choices = list(choices)
    by_lower = {c.lower(): c for c in choices}
    close = difflib.get_close_matches(str(word).lower(), list(by_lower), n=1, cutoff=0.6)
    return f"; did you mean {by_lower[close[0]]}?" if close else ""


def choose(option: str, value: str, choices: Iterable[str]) -> str:
    """The entry of `choices` equal to `value` ignoring case; else ValueError naming the option,
    the choices and the closest one."""
    choices = list(choices)
    for choice in choices:
        if choice.lower() == str(value).lower():
            return choice
    raise ValueError(f"{option}: must be one of {', '.join(choices)} (got {value!r})"
                     f"{did_you_mean(value, choices)}")


def template_task(name: str):
    """A new task from the template `name` (any case), with a suggestion for a mistyped name."""
    from tasks import templates

    known = {n.lower(): n for n in templates.names()}
    if str(name).lower() in known:
        return templates.make(known[str(name).lower()])
    try:
        return templates.make(name)
    except ValueError as exc:
        raise ValueError(f"{exc}{did_you_mean(name, known.values())}") from None


def input_file(path) -> Path:
    """`path` if it is an existing file; else OSError with our one-line message naming it."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a folder, not a file")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    return path


def output_file(option: str, path, example: str = "out") -> Path:
    """`path` for a file to write: not a folder, and in a folder that exists."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder, give a file name (e.g. {path / example})")
    folder = path.parent
    if not folder.is_dir():
        raise ValueError(f"{option} {path}: the folder {folder} does not exist")
    return path


def output_folder(option: str, path) -> Path:
    """`path` for a report folder: created by the command, inside a folder that exists."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {path}: exists and is not a folder")
    if not path.parent.is_dir():
        raise ValueError(f"{option} {path}: the folder {path.parent} does not exist")
    return path
