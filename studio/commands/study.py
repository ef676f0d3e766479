"""`rehab-studio study CHAPTER [--quick] [--seed S] -o DIR [--json]`: rerun a thesis chapter's
experiment in simulation (virtual therapist and patients, the real session runtime) and write a
report with the thesis's table beside ours, every number as JSON, tables as CSV, figures as SVG
and PNG, and the raw recordings."""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    from studio.study import names

    parser = subparsers.add_parser(
        "study", help="rerun a thesis chapter's experiment in simulation and compare with its table",
        description="Run a thesis chapter's protocol through the patient-session runtime with virtual humans, "
                    "learn as the thesis did, evaluate, and write DIR/report.html (the thesis's table and ours, "
                    "each difference explained), numbers.json, table.csv, figures/ (SVG, PNG) and recordings/.")
    parser.add_argument("chapter", choices=names(), help="the chapter to rerun")
    parser.add_argument("--quick", action="store_true", help="a reduced protocol (seconds, for CI)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the virtual humans (default 0)")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="folder to write the study into")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from studio.study import run_study

    result = run_study(args.chapter, args.output, quick=args.quick, seed=args.seed)
    emit(args, result, _text)
    return 0


def _text(result) -> str:
    lines = [f"{result['chapter']}: {result['title']} ({'quick' if result['quick'] else 'full'}, seed "
             f"{result['seed']}, {result['wall_s']:.1f} s)"]
    for row in result["table"]:
        lines.append("  " + "  ".join(f"{k}={v}" for k, v in row.items()))
    for f in result["findings"]:
        lines.append(f"  finding {f['name']}: {'holds' if f['holds'] else 'does NOT hold'}")
    lines.append(f"report: {result['out_dir']}/report.html")
    return "\n".join(lines)
