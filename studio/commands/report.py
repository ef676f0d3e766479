"""`rehab-studio report SESSION... -o DIR`: session reports from recorded session folders.

One SESSION: its report (report.html, metrics.csv, movements.csv, report.pdf) in DIR. Several:
each one's report in DIR/<folder name>/, and the progress across them in DIR/progress/.
`--fce`: the FCE report of crate-lift sessions (a PILE-style progression by load, effort
consistency, the physical demand level) in DIR; it needs --sex, --body-mass-kg and --age.
"""

from __future__ import annotations

from pathlib import Path

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "report", help="session, progress and FCE reports (HTML, CSV, PDF) from recorded sessions",
        description="Write self-contained HTML reports with plots, the metrics as CSV and a PDF (files 0600: "
                    "patient data). Several sessions also give the progress across them; --fce scores crate-lift "
                    "sessions as a PILE-style lift progression.")
    parser.add_argument("sessions", nargs="+", metavar="SESSION", help="recorded session folders")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="report folder to write")
    parser.add_argument("--patient", help="the patient's label for the progress table")
    parser.add_argument("--no-pdf", action="store_true", help="skip the PDF")
    parser.add_argument("--fce", action="store_true", help="an FCE report of crate-lift sessions (one per load)")
    parser.add_argument("--sex", choices=("male", "female"), help="--fce: sets the PILE load increment")
    parser.add_argument("--body-mass-kg", type=float, help="--fce: body mass (the safety endpoint, 55 %%)")
    parser.add_argument("--age", type=float, help="--fce: age in years (the aerobic endpoint)")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from studio.dashboard import reports
    from studio.dashboard.progress import json_safe, progress

    out = Path(args.output)
    pdf = not args.no_pdf
    if args.fce:
        for name in ("sex", "body_mass_kg", "age"):
            if getattr(args, name) is None:
                raise ValueError(f"--{name.replace('_', '-')}: required with --fce")
        assessment = reports.fce_assessment(args.sessions, args.sex, args.body_mass_kg, args.age)
        files = reports.fce_report(assessment, out, pdf=pdf)
        emit(args, {"fce": assessment.to_json(), "files": _paths(files)}, _fce_text)
        return 0
    patients = {s: args.patient for s in args.sessions} if args.patient else None
    table = progress(args.sessions, patients)
    written = []
    if len(table.sessions) == 1:
        written.append(reports.session_report(table.sessions[0], out, pdf=pdf))
    else:
        _check_output(out)
        names = [Path(m.folder).resolve().name for m in table.sessions]
        if len(set(names)) < len(names):
            raise ValueError("SESSION: two session folders share a name; report them separately")
        for m, name in zip(table.sessions, names):
            written.append(reports.session_report(m, out / name, pdf=pdf))
        written.append(reports.progress_report(table, out / "progress", pdf=pdf))
    emit(args, {"sessions": [json_safe(m.row()) for m in table.sessions], "files": [_paths(f) for f in written]}, _text)
    return 0


def _check_output(out: Path) -> None:
    from studio.private_files import make_private_folder

    if out.exists() and not out.is_dir():
        raise ValueError(f"-o: {out} exists and is not a folder")
    if not out.parent.is_dir():
        raise ValueError(f"-o: the folder {out.parent} does not exist")
    make_private_folder(out)


def _paths(files) -> dict:
    return {"folder": str(files.folder), "html": str(files.html), "csv": str(files.csv),
            "pdf": str(files.pdf) if files.pdf else None, "extra": [str(p) for p in files.extra]}


def _text(d: dict) -> str:
    lines = []
    for row in d["sessions"]:
        sparc = "n/a" if row["sparc"] is None else f"{row['sparc']:.2f}"
        lines.append(f"{row['task']} ({row['started_at'][:16]}): goals {100 * row['goal_completion']:.0f}%, "
                     f"{row['movements']} movements, SPARC {sparc}, peak force {row['peak_force_n']:.1f} N")
    lines += [f"wrote {f['html']}" for f in d["files"]]
    return "\n".join(lines)


def _fce_text(d: dict) -> str:
    pile = d["fce"]["pile"]
    lines = [f"heaviest safe lift {pile['heaviest_safe_lift_kg']:.2f} kg: {pile['demand_level']} (DOT); "
             f"endpoint {pile['endpoint'] or 'none'}"]
    for s in d["fce"]["stages"]:
        cv = "" if s["cv_percent"] is None else f", CV {s['cv_percent']:.1f}%{' FLAGGED' if s['cv_flagged'] else ''}"
        lines.append(f"  stage {s['stage']}: {s['load_kg']:g} kg, {s['lifts_completed']}/{s['lifts_required']} lifts"
                     f"{' completed' if s['completed'] else ''}{cv}")
    lines += [f"  left out {folder}: {why}" for folder, why in d["fce"]["excluded"]]
    lines.append(f"wrote {d['files']['html']}")
    return "\n".join(lines)
