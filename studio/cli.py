"""The `rehab-studio` command.

Each subcommand lives in its own module under `studio.commands` and exposes
`register(subparsers)`, which adds a parser whose default `run(args) -> int` does the work.
Command modules import heavy libraries (mujoco, viser) inside `run`, so `--help` stays fast.
Exit codes: 0 ok, 2 invalid input (one line, no traceback), 1 internal error.

Invalid input is signalled by raising `ValueError` (or a subclass, such as a package's own
validation error) or `OSError` for unreadable files; the message names the field and the rule.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import json
import os
import pkgutil
import re
import sys
import traceback

import studio.commands
from studio.commands._input import did_you_mean

EXIT_OK, EXIT_INTERNAL, EXIT_INVALID = 0, 1, 2


_INVALID_CHOICE = re.compile(r"invalid choice: '(?P<word>[^']*)' \(choose from (?P<choices>.*)\)$")


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line naming the problem (exit 2), like every other input error; a
    mistyped choice gets the closest one; with --json the error is also printed as JSON."""

    json_errors = False  # set by `main` when --json is among the arguments

    def error(self, message: str):
        match = _INVALID_CHOICE.search(message)
        if match:
            choices = re.findall(r"'([^']*)'", match["choices"])
            message += did_you_mean(match["word"], choices)
        line = f"{self.prog}: error: {message} (see {self.prog} --help)"
        if _OneLineParser.json_errors:
            _print_json_error(line, EXIT_INVALID)
        self.exit(EXIT_INVALID, line + "\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="rehab-studio",
        description="Author, run and analyse AR/haptic rehabilitation tasks for a robot arm.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(studio.commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"studio.commands.{info.name}")
        module.register(subparsers)
    return parser


@functools.lru_cache(maxsize=1)
def _parser() -> argparse.ArgumentParser:
    """`build_parser()`, once per process: building every command's arguments takes about 0.1 s
    (argparse looks up a translation for each help text), and the tests call `main` in-process
    thousands of times. Parsing leaves a parser as it was."""
    return build_parser()


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = _parser()
    _OneLineParser.json_errors = "--json" in (sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    if not getattr(args, "run", None):
        parser.print_help()
        return EXIT_OK
    try:
        return int(args.run(args) or EXIT_OK)
    except BrokenPipeError:  # output piped into `head` and closed early: not an error of ours
        sys.stderr.close()
        return EXIT_OK
    except (ValueError, OSError, UnicodeDecodeError) as exc:
        return _fail(args, f"rehab-studio {args.command}: error: {_one_line(exc)}", EXIT_INVALID, exc)
    except KeyboardInterrupt:
        return EXIT_OK
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if args.debug:
            traceback.print_exc()
        return _fail(args, f"rehab-studio {args.command}: internal error: {type(exc).__name__}: "
                           f"{_one_line(exc)}", EXIT_INTERNAL, exc)


def _fail(args, line: str, code: int, exc: BaseException) -> int:
    """The one error line on stderr; with --json also a JSON object on stdout, unless the command
    already printed its own JSON result for this error (`exc.reported_as_json`)."""
    if getattr(args, "json", False) and not getattr(exc, "reported_as_json", False):
        _print_json_error(line, code)
    print(line, file=sys.stderr)
    return code


def _print_json_error(line: str, code: int) -> None:
    json.dump({"ok": False, "error": line, "exit_code": code}, sys.stdout, indent=2, sort_keys=True)
    sys.stdout.write("\n")
    sys.stdout.flush()


def _one_line(exc: BaseException) -> str:
    """The message on one line; an OS error as "PATH: reason", never a raw "[Errno 2] ..."."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        reason = "no such file or folder" if isinstance(exc, FileNotFoundError) else exc.strerror.lower()
        text = f"{exc.filename}: {reason}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())
