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
import importlib
import os
import pkgutil
import sys
import traceback

import studio.commands

EXIT_OK, EXIT_INTERNAL, EXIT_INVALID = 0, 1, 2


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line naming the problem (exit 2), like every other input error."""

    def error(self, message: str):
        self.exit(EXIT_INVALID, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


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


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = build_parser()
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
        print(f"rehab-studio {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        return EXIT_OK
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if args.debug:
            traceback.print_exc()
        print(f"rehab-studio {args.command}: internal error: {type(exc).__name__}: {_one_line(exc)}",
              file=sys.stderr)
        return EXIT_INTERNAL


def _one_line(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())


if __name__ == "__main__":
    sys.exit(main())
