"""`rehab-studio new TEMPLATE -o FILE`: write a new task document from a template."""

from __future__ import annotations

from pathlib import Path

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("new", help="create a task file from a template",
                                   description="Write a new task document (JSON) from a built-in template "
                                               "(see `rehab-studio templates`).")
    parser.add_argument("template", help="template name, e.g. painting_wall")
    parser.add_argument("-o", "--output", required=True, help="task file to write (.json)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    import tasks
    from tasks import templates

    task = templates.make(args.template)
    path = Path(args.output)
    if path.is_dir():
        raise ValueError(f"-o {path}: is a folder, give a file name (e.g. {path / (args.template + '.json')})")
    if path.exists() and not args.force:
        raise FileExistsError(f"{path}: already exists (use --force to overwrite)")
    if not path.parent.is_dir():
        raise ValueError(f"-o {path}: the folder {path.parent} does not exist")
    try:
        tasks.save(task, path)
    except OSError as exc:
        raise ValueError(f"-o {path}: cannot write ({exc.strerror or exc})") from None
    emit(args, {"file": str(path), "template": args.template, "objects": len(task.objects),
                "goals": len(task.goals)}, lambda d: f"wrote {d['file']} ({d['template']})")
    return 0
