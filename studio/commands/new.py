"""`rehab-studio new TEMPLATE -o FILE`: write a new task document from a template."""

from __future__ import annotations

from studio.commands._input import output_file, template_task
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

    task = template_task(args.template)
    path = output_file("-o", args.output, f"{args.template}.json")
    if path.exists() and not args.force:
        raise FileExistsError(f"{path}: already exists (use --force to overwrite)")
    try:
        tasks.save(task, path)
    except OSError as exc:
        raise ValueError(f"-o {path}: cannot write ({exc.strerror or exc})") from None
    emit(args, {"file": str(path), "template": args.template, "objects": len(task.objects),
                "goals": len(task.goals)}, lambda d: f"wrote {d['file']} ({d['template']})")
    return 0
