"""Printing a command's result: JSON for machines (`--json`), short text for people."""

from __future__ import annotations

import json
import sys
from typing import Any, Callable


def add_json_flag(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def emit(args, data: Any, text: Callable[[Any], str] | None = None) -> None:
    """Print `data` as JSON when `--json` was given, else `text(data)` (or pretty JSON)."""
    if getattr(args, "json", False) or text is None:
        json.dump(data, sys.stdout, indent=2, sort_keys=True, allow_nan=False)
        sys.stdout.write("\n")
    else:
        print(text(data))
