"""`rehab-studio compare`: biomechanics comparisons (Fasano-Franceschini, arm posture, gait).

  compare ff A.csv B.csv [--permutations B] [--seed S] [--convention r|thesis]
             [--blocks-column COLUMN] [--json]
  compare arm --real REAL... --robot ROBOT... [--voxel 0.025] -o REPORT_DIR [--json]
  compare gait --a FILE... --b FILE... --toe MARKER (--treadmill M1,M2,M3 | --heel MARKER [--rate HZ])
               -o REPORT_DIR [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

from studio.commands._input import input_file, output_folder
from studio.commands._output import add_json_flag, emit

MAX_PERMUTATIONS = 1_000_000  # studio.biomech.ff.MAX_PERMUTATIONS (not imported: --help stays fast)

MIN_ARM_FRAMES = 20
MIN_CYCLE_SAMPLES = 10


def _check_range(option: str, value, low=None, high=None, *, open_interval=False) -> None:
    """Reject an out-of-range option with a one-line message naming it."""
    if open_interval:
        ok = low < value < high
        rule = f"> {low:g}" if high == float("inf") else f"between {low:g} and {high:g} (exclusive)"
    else:
        ok = (low is None or value >= low) and (high is None or value <= high)
        rule = f">= {low}" if high is None else f"between {low} and {high}"
    if not ok:
        raise ValueError(f"{option}: must be {rule}, got {value}")


def register(subparsers) -> None:
    parser = subparsers.add_parser("compare", help="compare movement between two conditions",
                                   description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="compare_command", metavar="KIND")
    sub.required = True
    _register_ff(sub)
    _register_arm(sub)
    _register_gait(sub)


# ---------------------------------------------------------------- ff

def _register_ff(sub) -> None:
    p = sub.add_parser("ff", help="Fasano-Franceschini test of two point samples (CSV)",
                       description="Two-sample Fasano-Franceschini test. Coordinates are the columns "
                                   "named x, y, z (or --columns); header units such as 'x (mm)' are "
                                   "converted to metres; block columns (trial, participant, ...) are "
                                   "never coordinates.")
    p.add_argument("a", help="CSV of sample A: one point per row, columns x, y, z (header units m, cm, mm)")
    p.add_argument("b", help="CSV of sample B, same columns")
    p.add_argument("--columns", metavar="A,B,C", help="coordinate columns (default: those named x, y, z)")
    p.add_argument("--permutations", type=int, default=0, metavar="B",
                   help=f"permutations for a p-value (default 0: statistic only; at most {MAX_PERMUTATIONS})")
    p.add_argument("--seed", type=int, default=None, help="seed for reproducible p-values")
    p.add_argument("--alpha", type=float, default=0.05, help="significance level of the verdict (default 0.05)")
    p.add_argument("--convention", choices=("r", "thesis"), default="r",
                   help="'r': the R package 2.2.x (integer statistic); 'thesis': Appendix E")
    p.add_argument("--blocks-column", default=None, metavar="COLUMN",
                   help="CSV column of block labels (e.g. trial or participant): permutations "
                        "relabel whole blocks, since frames of one trial are not independent; "
                        "labels are per file (trial 1 of A and trial 1 of B are two blocks)")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    add_json_flag(p)
    p.set_defaults(run=run_ff)


def run_ff(args) -> int:
    from studio.biomech import fasano_franceschini, verdict
    from studio.biomech.ff import block_counts, smallest_attainable_p
    from studio.biomech.io import read_coordinates_csv, to_jsonable
    from studio.biomech.significance import table_verdict

    _check_range("--permutations", args.permutations, 0, MAX_PERMUTATIONS)
    _check_range("--alpha", args.alpha, 0, 1, open_interval=True)
    if args.blocks_column is not None and args.permutations <= 0:
        raise ValueError("--blocks-column: block permutation needs --permutations > 0")
    columns = [c.strip() for c in args.columns.split(",") if c.strip()] if args.columns else None
    if args.columns is not None and not columns:
        raise ValueError("--columns: must name at least one column")
    a, b = (read_coordinates_csv(input_file(path), columns, args.blocks_column) for path in (args.a, args.b))
    if a.points.shape[1] != b.points.shape[1]:
        raise ValueError(f"{args.b}: has {b.points.shape[1]} columns ({', '.join(b.columns)}), "
                         f"{args.a} has {a.points.shape[1]} ({', '.join(a.columns)})")
    if a.columns != b.columns:
        raise ValueError(f"{args.b}: coordinates {', '.join(b.columns)} do not match {args.a}'s "
                         f"{', '.join(a.columns)}")
    for path, sample in ((args.a, a.points), (args.b, b.points)):
        if args.convention == "thesis" and len(sample) < 2:
            raise ValueError(f"{path}: the thesis convention needs at least 2 rows, got 1")
    blocks = None if args.blocks_column is None else (a.labels, b.labels)
    r = fasano_franceschini(a.points, b.points, permutations=args.permutations, seed=args.seed,
                            convention=args.convention, blocks=blocks, progress=args.progress)
    out = r.to_dict() | {"columns": list(a.columns), "alpha": args.alpha,
                         "units": {"a": _units(a.units), "b": _units(b.units), "used": "m"}}
    table = None
    if a.points.shape[1] == 3:
        table = table_verdict(r.n, r.Zn, r.correlation, args.alpha)
        out |= table.to_dict()
    smallest = None
    if r.p_value is not None and r.p_value < 1 / (args.permutations + 1):
        out["p_value_note"] = (f"randomised exact p-value (R package), below 1/(B + 1) = "
                               f"{1 / (args.permutations + 1):.3g}; p_value_conservative counts only")
    if args.permutations:
        k_a, k_b = block_counts(blocks, r.n1, r.n2)
        smallest = smallest_attainable_p(k_a, k_b, args.permutations)
        out |= {"smallest_attainable_p": smallest, "n_blocks_a": k_a, "n_blocks_b": k_b}
        if blocks is not None:
            out["blocks_column"] = args.blocks_column
    units = f"{out.get('n_blocks_a')} + {out.get('n_blocks_b')} blocks" if blocks is not None else ""
    out["verdict"] = verdict.whole_set_sentence(
        args.alpha, p=r.p_value, permutations=args.permutations, conservative=r.p_value_conservative,
        table=table, smallest_p=smallest, units=units)
    if _same_points(a.points, b.points):
        out["verdict"] += "; the two files hold the same points"
    elif r.D == 0:
        out["verdict"] += "; D = 0: around every point both samples hold the same share of points"
    emit(args, to_jsonable(out), _ff_text)
    return 0


def _same_points(a, b) -> bool:
    """The same multiset of rows (after unit conversion), in any order."""
    import numpy as np

    return a.shape == b.shape and np.array_equal(a[np.lexsort(a.T[::-1])], b[np.lexsort(b.T[::-1])])


def _units(units) -> str:
    """The header units of a file's coordinates, e.g. "mm" or "none (taken as m)"."""
    given = sorted(set(units) - {""})
    return ", ".join(given) + (" and none (taken as m)" if "" in units and given else "") if given \
        else "none (taken as m)"


def _ff_text(d: dict) -> str:
    lines = [f"Fasano-Franceschini ({d['convention']} convention) on columns {', '.join(d['columns'])} "
             f"(header units: A {d['units']['a']}, B {d['units']['b']}; compared in metres): "
             f"statistic {d['statistic']}, D {d['D']:.6g}, Zn {d['Zn']:.6g}, n1 {d['n1']}, n2 {d['n2']}"]
    if d.get("p_value") is not None:
        from studio.biomech.verdict import p_text

        blocks = (f" of whole blocks by {d['blocks_column']!r} ({d['n_blocks_a']} + "
                  f"{d['n_blocks_b']} blocks)" if d.get("blocks_column") else "")
        lines.append(f"permutation {p_text(d['p_value'], d['permutations'], d['p_value_conservative'])} "
                     f"from {d['permutations']} permutations{blocks}")
    if "table_level" in d:
        lines.append(f"thesis table significance (Appendix E): {d['table_verdict']}")
    lines.append(f"Verdict: {d['verdict']}.")
    return "\n".join(lines)


# ---------------------------------------------------------------- arm

def _register_arm(sub) -> None:
    p = sub.add_parser("arm", help="arm posture, real task vs robot-AR task (thesis ch. 7)")
    p.add_argument("--real", nargs="+", required=True, metavar="FILE",
                   help="real-world recordings: CSV (hand_x..shoulder_z, optional trial; a markers CSV's "
                        "frames with a hidden marker are left out), one TRC/C3D per trial, or a session "
                        "folder with arm markers (`rehab-studio run`)")
    p.add_argument("--robot", nargs="+", required=True, metavar="FILE",
                   help="robot-AR recordings, same formats (a session folder: one trial)")
    p.add_argument("--markers", default="hand,elbow,shoulder",
                   help="TRC/C3D marker names for hand, elbow, shoulder")
    p.add_argument("--unit", default="m", choices=("m", "cm", "mm"), help="CSV length unit")
    p.add_argument("--voxel", type=float, default=0.025, help="voxel size in m (default 0.025)")
    p.add_argument("--convention", choices=("r", "thesis"), default="thesis")
    p.add_argument("--max-points", type=int, default=1000,
                   help="whole-dataset test: robot points kept, evenly per trial")
    p.add_argument("--permutations", type=int, default=0,
                   help="voxel permutations (0: the thesis's table look-up)")
    p.add_argument("--permute-by", choices=("trial", "frame"), default="trial")
    p.add_argument("--correction", choices=("none", "fwer", "fdr"), default="none")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--progress", action="store_true")
    p.add_argument("-o", "--output", required=True, metavar="REPORT_DIR")
    add_json_flag(p)
    p.set_defaults(run=run_arm)


def _load_arm(paths, markers: str, unit: str):
    import numpy as np

    from studio.biomech.arm import ArmRecording
    from studio.biomech.io import BiomechInputError, read_arm_csv, read_markers

    names = [m.strip() for m in markers.split(",")]
    if len(names) != 3:
        raise ValueError(f"--markers: need three names (hand,elbow,shoulder), got {markers!r}")
    parts = []
    for k, path in enumerate(paths):
        if Path(path).is_dir():
            parts.append(_session_arm(path, str(k)))
            continue
        input_file(path)
        if Path(path).suffix.lower() == ".csv" and _has_visible_columns(path):
            parts.append(_session_arm(path, str(k)))
            continue
        if Path(path).suffix.lower() == ".csv":
            rec = read_arm_csv(path, unit)
            trial = np.array([f"{k}:{t}" for t in rec.trial])
            parts.append(ArmRecording(rec.hand, rec.elbow, rec.shoulder, trial))
            continue
        data, _ = read_markers(path)
        missing = [n for n in names if n not in data]
        if missing:
            raise BiomechInputError(f"{path}: no marker(s) {', '.join(missing)} "
                                    f"(have {', '.join(data)})")
        joints = [data[n] for n in names]
        ok = np.all(np.isfinite(np.hstack(joints)), axis=1)
        parts.append(ArmRecording(*(j[ok] for j in joints), np.full(ok.sum(), str(k))))
    rec = ArmRecording(*(np.vstack([getattr(p, f) for p in parts])
                         for f in ("hand", "elbow", "shoulder")),
                       np.concatenate([p.trial for p in parts]))
    if len(rec) < MIN_ARM_FRAMES:
        raise BiomechInputError(f"{', '.join(map(str, paths))}: {len(rec)} usable frame(s) in "
                                f"all; a comparison needs at least {MIN_ARM_FRAMES} "
                                "(the thesis's smallest cluster)")
    return rec


def _has_visible_columns(path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as f:
        return "hand_visible" in f.readline()


def _session_arm(path, trial: str):
    """A session folder's arm markers (studio.ar.markers.session_markers) or a markers CSV
    (write_marker_csv), frames where every marker was seen."""
    import numpy as np

    from studio.ar.markers import read_marker_csv, session_markers
    from studio.biomech.arm import ArmRecording

    _, pos, vis = session_markers(path) if Path(path).is_dir() else read_marker_csv(path)
    ok = vis.all(axis=1) & np.isfinite(pos).all(axis=(1, 2))
    return ArmRecording(pos[ok, 0], pos[ok, 1], pos[ok, 2], np.full(int(ok.sum()), trial))


def run_arm(args) -> int:
    from studio.biomech import arm, io, report, verdict

    _check_range("--voxel", args.voxel, 0, float("inf"), open_interval=True)
    _check_range("--max-points", args.max_points, 2 * MIN_ARM_FRAMES)
    _check_range("--permutations", args.permutations, 0, MAX_PERMUTATIONS)
    if args.correction != "none" and args.permutations == 0:
        raise ValueError(f"--correction {args.correction}: needs --permutations > 0")
    out_dir = output_folder("-o", args.output)
    real = _load_arm(args.real, args.markers, args.unit)
    robot = _load_arm(args.robot, args.markers, args.unit)
    whole = arm.whole_dataset_test(real, robot, max_points=args.max_points, convention=args.convention,
                                   permutations=args.permutations, seed=args.seed)
    voxels = arm.voxel_analysis(real, robot, voxel=args.voxel, convention=args.convention,
                                permutations=args.permutations, permute_by=args.permute_by,
                                correction=args.correction, seed=args.seed,
                                progress=args.progress)
    s = voxels.summary()
    settings = s["settings"]
    alpha = settings["alpha"]
    inference = ("thesis table look-up, similar below 95 %" if not args.permutations
                 else f"{args.permutations} permutations by {args.permute_by}, correction "
                      f"{args.correction}, similar when the adjusted p > {alpha:g}")
    units = settings.get("exchangeable_units")
    units_text = f"{units['robot']} robot + {units['real']} real {units['kind']}" if units else ""
    sentences = {f"whole_{w}": f"{verdict.DISPLACEMENT_SHORT[w]}, whole data set: " + verdict.whole_set_sentence(
        alpha, p=whole[w].get("p_value"), permutations=args.permutations,
        conservative=whole[w].get("p_value_conservative"), table=_table_of(whole[w], alpha))
        for w in arm.DISPLACEMENTS}
    sentences |= {f"voxels_{w}": verdict.voxel_sentence(
        w, sum(v.results[w]["similar"] for v in voxels.measurable), s["n_measurable"], alpha, inference,
        settings.get("smallest_attainable_p"), units_text) for w in arm.DISPLACEMENTS}
    warnings = [verdict.unreachable_note(settings.get("smallest_attainable_p"), alpha, units_text)]
    warnings = [w for w in warnings if w]
    summary = {"whole_dataset": whole, "voxels": s, "verdicts": sentences, "warnings": warnings,
               "displacements": verdict.DISPLACEMENT_WORDS}
    with report.staged_directory(out_dir) as stage:
        io.write_json(stage / "summary.json", summary)
        io.write_json(stage / "voxels.json", voxels.to_dict())
        io.write_rows_csv(stage / "voxels.csv", voxels.rows())
        png = report.write_figure(stage, "voxel_map", report.voxel_map_figure(
            voxels, f"Voxel-wise 3-D Fasano-Franceschini, {1000 * args.voxel:g} mm voxels; {inference}"))
        whole_rows = [{"displacement": verdict.DISPLACEMENT_SHORT[w], "n_real": whole["n_real"],
                       "n_robot": whole["n_robot"], "Zn": whole[w]["Zn"], "D": whole[w]["D"],
                       "correlation": whole[w]["correlation"], "table_significance": whole[w]["table_level"],
                       "p_value": whole[w].get("p_value"), "similar": whole[w]["similar"]}
                      for w in arm.DISPLACEMENTS]
        measurable_rows = [_voxel_row_text(r) for r in voxels.rows() if r["measurable"]]
        io.write_rows_csv(stage / "whole_dataset.csv", whole_rows)
        io.write_rows_csv(stage / "measurable_voxels_mm.csv", measurable_rows)
        report.write_report(stage, "Arm posture: real task vs robot-AR task", [
            ("Verdicts", [*sentences.values(), *(f"Warning: {w}" for w in warnings)]),
            ("What is compared", ["For the same hand position, the arm's posture is compared between the "
                                  "two conditions through two displacements: "
                                  + "; ".join(verdict.DISPLACEMENT_WORDS.values()) + ". "
                                  "Lengths are in millimetres in this report; voxels.csv and the JSON "
                                  "files hold metres."]),
            ("Inputs", [f"real: {', '.join(map(str, args.real))} ({len(real)} frames); "
                        f"robot-AR: {', '.join(map(str, args.robot))} ({len(robot)} frames)"]),
            ("Whole dataset (nearest-neighbour matched)", [whole_rows]),
            ("Voxel analysis", [f"{s['n_measurable']} of {s['n_voxels']} clusters measurable; "
                                f"similar: H2E {_pct(s['percent_similar_h2e'])}, "
                                f"E2S {_pct(s['percent_similar_e2s'])}; {inference}. "
                                "Measurable clusters below (voxel centres in mm); "
                                "every cluster is in voxels.csv.", png, measurable_rows]),
            ("Files", ["Tables as CSV: whole_dataset.csv, measurable_voxels_mm.csv, voxels.csv (metres); "
                       "the figure as voxel_map.svg and voxel_map.png."]),
        ])
    for w in warnings:
        print(f"rehab-studio compare: warning: {w}", file=sys.stderr)
    emit(args, io.to_jsonable(summary | {"report": str(out_dir / "report.html")}),
         lambda d: "\n".join([*(f"Verdict: {t}." for t in sentences.values()),
                              f"report: {out_dir / 'report.html'}"]))
    return 0


def _table_of(entry: dict, alpha: float):
    """The whole-dataset entry's thesis-table verdict as a TableVerdict."""
    from studio.biomech.significance import TableVerdict

    return TableVerdict(entry["table_similar"], entry["table_level"], entry["significance_percent"],
                        entry["table_critical_zn"], alpha, tuple(entry["table_notes"]))


def _voxel_row_text(row: dict) -> dict:
    """A measurable voxel's row for the report: centre in mm, no raw percent columns."""
    out = {k: v for k, v in row.items()
           if not k.endswith("significance_percent") and k not in ("x_m", "y_m", "z_m")}
    centre = {f"{a}_mm": 1000 * row[f"{a}_m"] for a in "xyz"}
    return {**{k: out.pop(k) for k in ("i", "j", "k")}, **centre, **out}


def _pct(value) -> str:
    return "n/a (no measurable cluster)" if value is None else f"{value:.2f} %"


# ---------------------------------------------------------------- gait

def _register_gait(sub) -> None:
    p = sub.add_parser("gait", help="toe-clearance curves of two conditions (thesis ch. 4)",
                       description="Toe-clearance curves of two conditions. On a treadmill (--treadmill) the "
                                   "clearance is over the plane of the treadmill markers and cycles start at "
                                   "toe-off; overground (--heel instead) it is over the floor found from the "
                                   "heel marker and cycles run heel strike to heel strike.")
    p.add_argument("--a", nargs="+", required=True, metavar="FILE", help="condition A recordings")
    p.add_argument("--b", nargs="+", required=True, metavar="FILE", help="condition B recordings")
    p.add_argument("--label-a", default="A")
    p.add_argument("--label-b", default="B")
    p.add_argument("--toe", required=True, help="toe marker name")
    p.add_argument("--treadmill", default=None, metavar="M1,M2,M3",
                   help="treadmill marker names, comma separated (treadmill walking)")
    p.add_argument("--heel", default=None, metavar="MARKER",
                   help="heel marker name of the same foot: overground walking, without treadmill markers")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="frame rate for files that do not state one (CSV); overground only")
    p.add_argument("--samples", type=int, default=5000, help="samples per normalised cycle")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--spm-permutations", type=int, default=0,
                   help="SPM{t} permutation inference (0: random field theory)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("-o", "--output", required=True, metavar="REPORT_DIR")
    add_json_flag(p)
    p.set_defaults(run=run_gait)


TREADMILL_CYCLES = {
    "surface": "the least-squares plane through the treadmill markers",
    "rule": "toe-off: the toe's clearance rises through 20 % of the way from its 5th to its 95th percentile",
    "convention": "each cycle runs toe-off to toe-off: swing first, then stance (thesis Fig. 4.4)",
}
OVERGROUND_CYCLES = {
    "surface": "the floor line fitted to the heel's lowest 30 % of heights against its progress (stance)",
    "rule": "heel strike: the heel's height above the floor falls through 20 % of the way from its 5th to its "
            "95th percentile; the strike is the first frame within 0.2 s after that where the heel has stopped "
            "descending (downward speed below 0.05 m/s), else the crossing; a fall within 0.4 s of the last "
            "strike is a bounce and is dropped",
    "convention": "each cycle runs heel strike to heel strike: stance first, then swing (the clinical "
                  "convention; the treadmill pipeline starts at toe-off)",
}


def _clearance_curves(paths, toe: str, treadmill: list[str] | None, samples: int, heel: str | None = None,
                      rate: float | None = None):
    """(n_cycles, samples) clearance curves of every file: over the treadmill plane, or overground
    over the heel's floor, cut at its heel strikes."""
    import numpy as np

    from studio.biomech import gait
    from studio.biomech.io import BiomechInputError, read_markers

    curves = []
    for path in paths:
        data, file_rate = read_markers(input_file(path))
        missing = [n for n in [toe, *(treadmill or [heel])] if n not in data]
        if missing:
            raise BiomechInputError(f"{path}: no marker(s) {', '.join(missing)} "
                                    f"(have {', '.join(data)})")
        try:
            if treadmill:
                tm = np.stack([data[n] for n in treadmill], axis=1)
                ok = np.all(np.isfinite(data[toe]), axis=1)
                curves.append(gait.clearance_curves(data[toe][ok], tm, n_samples=samples))
                continue
            hz = file_rate or rate
            if not hz:
                raise BiomechInputError(f"{path}: states no frame rate; give --rate HZ")
            ok = np.all(np.isfinite(data[toe]), axis=1) & np.all(np.isfinite(data[heel]), axis=1)
            if not ok.all():  # heel strikes need evenly spaced frames: fill short gaps in time
                frames = np.arange(len(ok))
                if ok.sum() < 4:
                    raise BiomechInputError(f"{path}: fewer than 4 frames with both {toe} and {heel}")
                data = {n: np.column_stack([np.interp(frames, frames[ok], data[n][ok, j]) for j in range(3)])
                        for n in (toe, heel)}
            curves.append(gait.overground_clearance_curves(data[toe], data[heel], hz, n_samples=samples))
        except ValueError as exc:
            raise BiomechInputError(f"{path}: {exc}") from None
    curves = np.concatenate(curves)
    if len(curves) < 2:
        raise BiomechInputError(f"{', '.join(map(str, paths))}: {len(curves)} gait cycle(s) "
                                "found; a comparison needs at least 2 per condition")
    return curves


def _gait_mode(args) -> tuple[list[str] | None, dict]:
    """The treadmill markers (or None overground) and the cycle definition the report states."""
    if args.treadmill is not None and args.heel is not None:
        raise ValueError("--heel: give either --treadmill (treadmill walking) or --heel (overground), not both")
    if args.treadmill is None:
        if not args.heel or not args.heel.strip():
            raise ValueError("--heel: needed without --treadmill (overground walking: cycles from heel strikes)")
        if args.rate is not None:
            _check_range("--rate", args.rate, 0, float("inf"), open_interval=True)
        args.heel = args.heel.strip()
        return None, {"walking": "overground", "heel_marker": args.heel, **OVERGROUND_CYCLES}
    if args.rate is not None:
        raise ValueError("--rate: only for overground walking (--heel)")
    treadmill = [m.strip() for m in args.treadmill.split(",") if m.strip()]
    if not treadmill:
        raise ValueError("--treadmill: needs at least one marker name")
    return treadmill, {"walking": "treadmill", "treadmill_markers": treadmill, **TREADMILL_CYCLES}


def run_gait(args) -> int:
    from studio.biomech import gait, io, report, stats

    _check_range("--samples", args.samples, MIN_CYCLE_SAMPLES)
    _check_range("--alpha", args.alpha, 0, 1, open_interval=True)
    _check_range("--spm-permutations", args.spm_permutations, 0)
    treadmill, cycles = _gait_mode(args)
    output_folder("-o", args.output)
    curves = {label: _clearance_curves(paths, args.toe, treadmill, args.samples, args.heel, args.rate)
              for label, paths in ((args.label_a, args.a), (args.label_b, args.b))}
    a, b = curves[args.label_a], curves[args.label_b]
    table = gait.max_clearance_table(curves)
    ks = stats.per_index_ks(a, b, alpha=args.alpha)
    spm = stats.spm_two_sample(a, b, alpha=args.alpha, permutations=args.spm_permutations,
                               seed=args.seed)
    out_dir = Path(args.output)
    summary = {"max_clearance": table, "ks_similar_fraction": ks.similar_fraction(),
               "spm": {"name": spm.name, "critical": spm.critical, "p_value": spm.p_value,
                       "inference": spm.inference,
                       "fraction_suprathreshold": float(spm.h.mean())},
               "n_samples": args.samples, "cycles": cycles}
    rows = []
    ma, mb = gait.mean_sd(a), gait.mean_sd(b)
    for k in range(a.shape[1]):
        rows.append({"percent": 100 * k / (a.shape[1] - 1),
                     f"{args.label_a}_mean_m": ma.mean[k], f"{args.label_a}_sd_m": ma.sd[k],
                     f"{args.label_b}_mean_m": mb.mean[k], f"{args.label_b}_sd_m": mb.sd[k],
                     "ks_statistic": ks.statistic[k], "ks_p": ks.p_value[k], "ks_h": ks.h[k],
                     "spm_z": spm.z[k], "spm_h": spm.h[k]})
    order = "swing first" if treadmill else "stance first"
    with report.staged_directory(out_dir) as stage:
        io.write_json(stage / "summary.json", summary)
        io.write_rows_csv(stage / "curves.csv", rows)
        io.write_rows_csv(stage / "max_clearance.csv", table)
        fig1 = report.write_figure(stage, "mean_sd", report.mean_sd_figure(
            curves, f"Toe clearance, mean +- 1 SD over normalised gait cycles "
                    f"({args.samples} samples, {order})"))
        fig2 = report.write_figure(stage, "per_index", report.ks_map_figure(
            {f"KS {args.label_a} vs {args.label_b}": ks.h, f"{spm.name}": spm.h},
            f"Per-index tests, alpha = {args.alpha:g} ({spm.name}: {spm.inference})"))
        report.write_report(stage, "Gait: toe clearance", [
            ("Inputs", [f"{args.label_a}: {', '.join(map(str, args.a))} ({len(a)} cycles); "
                        f"{args.label_b}: {', '.join(map(str, args.b))} ({len(b)} cycles)"]),
            ("Gait cycles", [f"Walking: {cycles['walking']}. Clearance over {cycles['surface']}.",
                             f"Cycle start rule: {cycles['rule']}.", f"Cycle convention: {cycles['convention']}."]),
            ("Maximum toe clearance (Table 4.1 style, mm)", [table]),
            ("Mean +- SD (Fig. 4.4 style)", [fig1]),
            ("Per-index Kolmogorov-Smirnov and SPM (Fig. 4.5 style)", [
                f"KS similar (h = 0) at {100 * ks.similar_fraction():.1f} % of the cycle; "
                f"{spm.name} ({spm.inference}) p = {spm.p_value:.4g}", fig2]),
            ("Files", ["Tables as CSV: max_clearance.csv, curves.csv (metres); figures as mean_sd.svg/png "
                       "and per_index.svg/png."]),
        ])
    emit(args, io.to_jsonable(summary | {"report": str(out_dir / "report.html")}),
         lambda d: "\n".join(f"{r['condition']}: max clearance {r['mean_mm']:.2f} +- "
                             f"{r['sd_mm']:.2f} mm ({r['n_cycles']} cycles)" for r in table)
         + f"\n{cycles['walking']} cycles: {cycles['convention']}"
         + f"\nreport: {out_dir / 'report.html'}")
    return 0
