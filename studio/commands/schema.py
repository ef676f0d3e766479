"""`rehab-studio schema`: print the JSON Schema of task documents."""

from __future__ import annotations

import json
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser("schema", help="print the task document's JSON Schema",
                                   description="Print the JSON Schema (draft 2020-12) of task documents.")
    parser.add_argument("-o", "--output", help="write it to this file instead")
    parser.set_defaults(run=run)


def run(args) -> int:
    from tasks.schema import task_schema

    from studio.commands.compile import write_output

    text = json.dumps(task_schema(), indent=2) + "\n"
    if args.output:
        write_output(Path(args.output), text, "-o", "task.schema.json")
    else:
        print(text, end="")
    return 0
