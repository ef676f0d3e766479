"""`rehab-studio validate FILE`: check a task document against the schema and the asset library."""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("validate", help="check a task file",
                                   description="Validate a task document: JSON Schema, asset parameters "
                                               "within their ranges, references between objects and goals. "
                                               "Exit code 2 when invalid; --json lists every error.")
    parser.add_argument("file", help="task file (.json)")
    add_json_flag(parser)
    parser.set_defaults(run=run)


class InvalidTaskFile(ValueError):
    """A task file that cannot be used; the message starts with the file name."""


def load_task(path: str):
    """tasks.load with the file name in front of any error message (raises ValueError / OSError)."""
    import tasks

    try:
        return tasks.load(path)
    except ValueError as exc:
        raise InvalidTaskFile(f"{path}: {exc}") from exc


def run(args) -> int:
    import tasks

    try:
        task = tasks.load(args.file)
    except tasks.TaskValidationError as exc:
        if args.json:
            emit(args, {"file": args.file, "valid": False,
                        "errors": [{"path": p, "rule": r} for p, r in exc.errors]})
        else:  # every error on stdout; the one-line message on stderr
            for path, rule in exc.errors:
                print(f"{path}: {rule}" if path else rule)
        raise InvalidTaskFile(f"{args.file}: {exc}") from exc
    except ValueError as exc:
        if args.json:
            emit(args, {"file": args.file, "valid": False, "errors": [{"path": "", "rule": str(exc)}]})
        raise InvalidTaskFile(f"{args.file}: {exc}") from exc
    emit(args, {"file": args.file, "valid": True, "errors": [], "name": task.name,
                "objects": len(task.objects), "goals": len(task.goals)},
         lambda d: f"{d['file']}: valid ({d['objects']} objects, {d['goals']} goals)")
    return 0
