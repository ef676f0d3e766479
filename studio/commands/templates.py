"""`rehab-studio templates`: list the built-in task templates."""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("templates", help="list the built-in task templates",
                                   description="List the task templates (thesis tasks) that `new` starts from.")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from tasks import templates

    emit(args, templates.describe(), as_text)
    return 0


def as_text(items: list[dict]) -> str:
    width = max(len(item["name"]) for item in items)
    return "\n".join(f"{item['name']:<{width}}  {item['purpose']:<5} {item['summary']}" for item in items)
