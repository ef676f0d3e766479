"""`rehab-studio validate FILE`: check a task document against the schema and the asset library,
then run the editor's checks (collisions, the robot's reach) and whether each goal can be met."""

from __future__ import annotations

import sys

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("validate", help="check a task file",
                                   description="Validate a task document: JSON Schema, asset parameters "
                                               "within their ranges, references between objects and goals; "
                                               "then the editor's checks: objects that overlap, targets the "
                                               "robot cannot reach, goals the objects cannot meet. Exit code "
                                               "2 when invalid; --json lists every error.")
    parser.add_argument("file", help="task file (.json)")
    parser.add_argument("--schema-only", action="store_true",
                        help="only the document checks (skip collisions, reach and goal feasibility)")
    add_json_flag(parser)
    parser.set_defaults(run=run)


class InvalidTaskFile(ValueError):
    """A task file that cannot be used; the message starts with the file name."""

    reported_as_json = False  # True once `validate --json` printed the errors as its result


def load_task(path: str):
    """tasks.load with the file name in front of any error message (raises ValueError / OSError)."""
    import tasks

    try:
        return tasks.load(path)
    except ValueError as exc:
        raise InvalidTaskFile(f"{path}: {exc}") from exc


def task_problems(task) -> list[dict]:
    """What the editor's Checks tab finds, and unreachable goals: [{path, rule, check}], each once."""
    from tasks.feasibility import goal_problems

    from studio.editor.checks import run_checks

    report = run_checks(task)
    ids = task.object_ids()
    problems = [{"path": f"objects[{ids.index(c.a)}]" if c.a in ids else "objects", "check": "collision",
                 "rule": f"{c.a} overlaps {c.b} by {c.depth_m * 1000:.0f} mm"} for c in report.collisions]
    for r in report.unreachable:
        owner = r.name.split("/")[0]
        where = f"objects[{ids.index(owner)}]" if owner in ids else "robot"
        problems.append({"path": where, "check": "reach", "rule": f"the robot cannot reach {r.name}: {r.reason}"})
    if report.skipped:
        problems.append({"path": "", "check": "collision and reach", "rule": f"not checked: {report.skipped}"})
    problems += [{"path": p, "check": "goal", "rule": rule} for p, rule in goal_problems(task)]
    return problems


def run(args) -> int:
    import tasks

    try:
        task = tasks.load(args.file)
    except tasks.TaskValidationError as exc:
        _invalid(args, [{"path": p, "rule": r, "check": "document"} for p, r in dict.fromkeys(exc.errors)])
    except ValueError as exc:
        _invalid(args, [{"path": "", "rule": str(exc), "check": "document"}])
    problems = [] if args.schema_only else task_problems(task)
    if problems:
        _invalid(args, problems)
    checks = "the document" if args.schema_only else "the document, collisions, reach, goals"
    emit(args, {"file": args.file, "valid": True, "errors": [], "name": task.name, "checked": checks,
                "objects": len(task.objects), "goals": len(task.goals)},
         lambda d: f"{d['file']}: valid ({_count(d['objects'], 'object')}, {_count(d['goals'], 'goal')}; "
                   f"checked {d['checked']})")
    return 0


def _invalid(args, errors: list[dict]):
    """Print every error once and raise the one-line InvalidTaskFile: with --json the list is the
    JSON result; else errors after the first go to stdout and the first is the stderr line."""
    if args.json:
        emit(args, {"file": args.file, "valid": False, "errors": errors})
    else:
        for e in errors[1:]:
            print(_line(e))
        sys.stdout.flush()
    more = len(errors) - 1
    exc = InvalidTaskFile(f"{args.file}: {_line(errors[0])}"
                          + (f" (and {_count(more, 'more error')}, listed above)" if more and not args.json
                             else f" (and {_count(more, 'more error')})" if more else ""))
    exc.reported_as_json = bool(args.json)
    raise exc


def _line(error: dict) -> str:
    check = "" if error["check"] == "document" else f"[{error['check']}] "
    return f"{error['path']}: {check}{error['rule']}" if error["path"] else f"{check}{error['rule']}"


def _count(n: int, word: str) -> str:
    return f"{n} {word}{'s' * (n != 1)}"
