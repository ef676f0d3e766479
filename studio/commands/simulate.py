"""`rehab-studio simulate FILE | --template NAME --seconds S`: a headless run of a task on the patient
session runtime (`studio.session.simulate`)."""

from __future__ import annotations

import math

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("simulate", help="run a task headless in MuJoCo",
                                   description="Simulate a task for some seconds on the session runtime: the virtual "
                                               "patient practising it through forces at the handle (default), "
                                               "or the robot with nobody at the handle (idle). "
                                               "Prints steps, simulated time, speed and goal progress.")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("file", nargs="?", help="task file (.json)")
    source.add_argument("--template", help="a built-in template instead of a file")
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds (default 2)")
    parser.add_argument("--mode", choices=("scripted", "idle"), default="scripted",
                        help="virtual patient (scripted) or an idle robot (default scripted)")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from studio.commands._input import template_task
    from studio.commands.validate import load_task
    from studio.session.simulate import simulate

    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 3600):
        raise ValueError(f"--seconds: must be between 0 and 3600 (got {args.seconds:g})")
    task = template_task(args.template) if args.template else load_task(args.file)
    summary = simulate(task, args.seconds, args.mode)
    emit(args, summary.to_json(), as_text)
    return 1 if summary.nan else 0


MODE_WORDS = {"scripted": "virtual patient practising", "idle": "idle robot"}
SOURCE_WORDS = {"document": "as the task states", "document_pose": "the task's tool pose, solved by IK",
                "derived": "derived from the goals", "default": "safe default pose"}


def as_text(d: dict) -> str:
    """The summary for a therapist: what ran, where the robot started, each goal in words and %."""
    speed = f", {d['speed']:.1f}x real time" if d["speed"] else ""
    lines = [f"{d['task']}: {MODE_WORDS.get(d['mode'], d['mode'])}, {d['simulated_s']:g} s simulated "
             f"({d['steps']} steps) in {d['wall_s']:.2f} s{speed}"]
    home = d.get("home")
    if home:
        where = SOURCE_WORDS[home["source"]] + (f" ({home['target']})" if home["target"] else "")
        lines.append(f"robot start: {where}" + ("" if home["clear"] else ", NOT clear of the objects"))
    lines.append("goals:" if d["goals"] else "goals: none")
    for goal_id, g in d["goals"].items():
        verdict = "reached" if g["done"] else "not reached yet"
        lines.append(f"  {goal_id} ({g['type']}): {100 * g['progress']:.0f}% of the goal - {g['summary']}; {verdict}")
    lines.append("state: " + ("NaN or diverged! the simulation is not trustworthy" if d["nan"] else "finite (no NaN)"))
    if d["warnings"]:
        lines.append("warnings: " + "; ".join(d["warnings"]))
    return "\n".join(lines)
