"""`rehab-studio export SESSION --to csv|rrd|lerobot [-o OUT]`: a recorded session in another format."""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "export", help="export a recorded session (CSV for learn/compare, Rerun .rrd, LeRobot v3)",
        description="Write a session folder's signals as CSV (what `learn` and `compare` read), a Rerun "
                    "recording (.rrd, with the task's scene) or a LeRobot v3.0 dataset. The session is only "
                    "read; an existing target is never overwritten.")
    parser.add_argument("session", metavar="SESSION", help="session folder (made by `rehab-studio run`)")
    parser.add_argument("--to", required=True, choices=("csv", "rrd", "lerobot"), help="the format")
    parser.add_argument("-o", "--output", metavar="OUT",
                        help="file (csv, rrd) or folder (lerobot) to write; default SESSION/exports/"
                             "signals.csv, session.rrd or lerobot/")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from studio.recording.exports import export

    result = export(args.session, args.to, args.output)
    emit(args, result.to_json(), _text)
    return 0


def _text(d: dict) -> str:
    lines = [f"wrote {d['path']} ({d['format']}, {d['ticks']} ticks)"]
    lines += [f"  note: {n}" for n in d["notes"]]
    return "\n".join(lines)
