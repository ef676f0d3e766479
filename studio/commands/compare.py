"""`rehab-studio compare`: biomechanics comparisons (Fasano-Franceschini, arm posture, gait).

  compare ff A.csv B.csv [--permutations B] [--seed S] [--convention r|thesis]
             [--blocks-column COLUMN] [--json]
  compare arm --real REAL... --robot ROBOT... [--voxel 0.025] -o REPORT_DIR [--json]
  compare gait --a FILE... --b FILE... --toe MARKER --treadmill M1,M2,M3 -o REPORT_DIR [--json]
"""

from __future__ import annotations

from pathlib import Path

from studio.commands._output import add_json_flag, emit

MIN_ARM_FRAMES = 20
MIN_CYCLE_SAMPLES = 10


def _check_range(option: str, value, low=None, high=None, *, open_interval=False) -> None:
    """Reject an out-of-range option with a one-line message naming it."""
    if open_interval:
        ok = low < value < high
        rule = f"> {low:g}" if high == float("inf") else f"between {low:g} and {high:g} (exclusive)"
    else:
        ok = (low is None or value >= low) and (high is None or value <= high)
        rule = f">= {low:g}" if high is None else f"between {low:g} and {high:g}"
    if not ok:
        raise ValueError(f"{option}: must be {rule}, got {value:g}")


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
    p = sub.add_parser("ff", help="Fasano-Franceschini test of two point samples (CSV)")
    p.add_argument("a", help="CSV of sample A: one point per row, numeric columns (besides --blocks-column)")
    p.add_argument("b", help="CSV of sample B, same columns")
    p.add_argument("--permutations", type=int, default=0, metavar="B",
                   help="permutations for a p-value (default 0: statistic only)")
    p.add_argument("--seed", type=int, default=None, help="seed for reproducible p-values")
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
    from studio.biomech import fasano_franceschini
    from studio.biomech.io import read_labelled_points_csv, to_jsonable
    from studio.biomech.significance import thesis_table_lookup

    _check_range("--permutations", args.permutations, 0)
    if args.blocks_column is not None and args.permutations <= 0:
        raise ValueError("--blocks-column: block permutation needs --permutations > 0")
    a, blocks_a = read_labelled_points_csv(args.a, args.blocks_column)
    b, blocks_b = read_labelled_points_csv(args.b, args.blocks_column)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"{args.b}: has {b.shape[1]} columns, {args.a} has {a.shape[1]}")
    for path, sample in ((args.a, a), (args.b, b)):
        if args.convention == "thesis" and len(sample) < 2:
            raise ValueError(f"{path}: the thesis convention needs at least 2 rows, got 1")
    blocks = None if args.blocks_column is None else (blocks_a, blocks_b)
    r = fasano_franceschini(a, b, permutations=args.permutations, seed=args.seed,
                            convention=args.convention, blocks=blocks, progress=args.progress)
    out = r.to_dict()
    if blocks is not None:
        out["blocks_column"] = args.blocks_column
        out["n_blocks_a"] = len(set(blocks_a.tolist()))
        out["n_blocks_b"] = len(set(blocks_b.tolist()))
    if a.shape[1] == 3:
        look = thesis_table_lookup(r.n, r.Zn, r.correlation)
        out["table_significance_percent"] = look.percent if look.percent == look.percent else None
        out["table_flagged"] = look.flagged
        out["table_notes"] = list(look.reasons)
    emit(args, to_jsonable(out), _ff_text)
    return 0


def _ff_text(d: dict) -> str:
    lines = [f"Fasano-Franceschini ({d['convention']}): statistic {d['statistic']}, "
             f"D {d['D']:.6g}, Zn {d['Zn']:.6g}, n1 {d['n1']}, n2 {d['n2']}"]
    if d.get("p_value") is not None:
        blocks = (f" of whole blocks by {d['blocks_column']!r} ({d['n_blocks_a']} + "
                  f"{d['n_blocks_b']} blocks)" if d.get("blocks_column") else "")
        lines.append(f"p = {d['p_value']:.4g} ({d['permutations']} permutations{blocks})")
    if "table_significance_percent" in d:
        from studio.biomech.report import table_level_text

        level = table_level_text(d["table_significance_percent"], d["table_flagged"])
        flag = " (flagged: " + "; ".join(d["table_notes"]) + ")" if d["table_flagged"] else ""
        lines.append(f"thesis table significance: {level}{flag}")
    return "\n".join(lines)


# ---------------------------------------------------------------- arm

def _register_arm(sub) -> None:
    p = sub.add_parser("arm", help="arm posture, real task vs robot-AR task (thesis ch. 7)")
    p.add_argument("--real", nargs="+", required=True, metavar="FILE",
                   help="real-world recordings: CSV (hand_x..shoulder_z, optional trial) or "
                        "one TRC/C3D per trial")
    p.add_argument("--robot", nargs="+", required=True, metavar="FILE",
                   help="robot-AR recordings, same formats")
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


def run_arm(args) -> int:
    from studio.biomech import arm, io, report

    _check_range("--voxel", args.voxel, 0, float("inf"), open_interval=True)
    _check_range("--max-points", args.max_points, 2 * MIN_ARM_FRAMES)
    _check_range("--permutations", args.permutations, 0)
    if args.correction != "none" and args.permutations == 0:
        raise ValueError(f"--correction {args.correction}: needs --permutations > 0")
    real = _load_arm(args.real, args.markers, args.unit)
    robot = _load_arm(args.robot, args.markers, args.unit)
    whole = arm.whole_dataset_test(real, robot, max_points=args.max_points,
                                   convention=args.convention, seed=args.seed)
    voxels = arm.voxel_analysis(real, robot, voxel=args.voxel, convention=args.convention,
                                permutations=args.permutations, permute_by=args.permute_by,
                                correction=args.correction, seed=args.seed,
                                progress=args.progress)
    out_dir = Path(args.output)
    summary = {"whole_dataset": whole, "voxels": voxels.summary()}
    s = voxels.summary()
    settings = s["settings"]
    inference = ("thesis table look-up (similar: significance < 95 %)" if not args.permutations
                 else f"{args.permutations} permutations by {args.permute_by}, correction "
                      f"{args.correction} (similar: adjusted p > {settings['alpha']})")
    with report.staged_directory(out_dir) as stage:
        io.write_json(stage / "summary.json", summary)
        io.write_json(stage / "voxels.json", voxels.to_dict())
        io.write_rows_csv(stage / "voxels.csv", voxels.rows())
        png = report.figure_png(report.voxel_map_figure(
            voxels, f"Voxel-wise 3-D Fasano-Franceschini, {1000 * args.voxel:g} mm voxels; "
                    f"{inference}"))
        (stage / "voxel_map.png").write_bytes(png)
        whole_rows = [{"displacement": w.upper(), "n_real": whole["n_real"],
                       "n_robot": whole["n_robot"], "Zn": whole[w]["Zn"], "D": whole[w]["D"],
                       "correlation": whole[w]["correlation"],
                       "table_significance": report.table_level_text(
                           whole[w]["significance_percent"], whole[w]["table_flagged"]),
                       "similar": whole[w]["similar"]} for w in arm.DISPLACEMENTS]
        measurable_rows = [_voxel_row_text(r) for r in voxels.rows() if r["measurable"]]
        report.write_report(stage, "Arm posture: real task vs robot-AR task", [
            ("Inputs", [f"real: {', '.join(map(str, args.real))} ({len(real)} frames); "
                        f"robot-AR: {', '.join(map(str, args.robot))} ({len(robot)} frames)"]),
            ("Whole dataset (nearest-neighbour matched)", [whole_rows]),
            ("Voxel analysis", [f"{s['n_measurable']} of {s['n_voxels']} clusters measurable; "
                                f"similar: H2E {_pct(s['percent_similar_h2e'])}, "
                                f"E2S {_pct(s['percent_similar_e2s'])}; {inference}. "
                                "Measurable clusters below (voxel centres in metres); "
                                "every cluster is in voxels.csv.", png, measurable_rows]),
        ])
    emit(args, io.to_jsonable(summary | {"report": str(out_dir / "report.html")}),
         lambda d: f"H2E similar {_pct(s['percent_similar_h2e'])}, E2S similar "
                   f"{_pct(s['percent_similar_e2s'])} of {s['n_measurable']} measurable "
                   f"clusters; report: {out_dir / 'report.html'}")
    return 0


def _voxel_row_text(row: dict) -> dict:
    from studio.biomech.report import table_level_text

    out = {k: v for k, v in row.items() if not k.endswith("significance_percent")}
    for w in ("h2e", "e2s"):
        out[f"{w}_table_level"] = table_level_text(row[f"{w}_significance_percent"], False)
    return out


def _pct(value) -> str:
    return "n/a (no measurable cluster)" if value is None else f"{value:.2f} %"


# ---------------------------------------------------------------- gait

def _register_gait(sub) -> None:
    p = sub.add_parser("gait", help="toe-clearance curves of two conditions (thesis ch. 4)")
    p.add_argument("--a", nargs="+", required=True, metavar="FILE", help="condition A recordings")
    p.add_argument("--b", nargs="+", required=True, metavar="FILE", help="condition B recordings")
    p.add_argument("--label-a", default="A")
    p.add_argument("--label-b", default="B")
    p.add_argument("--toe", required=True, help="toe marker name")
    p.add_argument("--treadmill", required=True, help="treadmill marker names, comma separated")
    p.add_argument("--samples", type=int, default=5000, help="samples per normalised cycle")
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--spm-permutations", type=int, default=0,
                   help="SPM{t} permutation inference (0: random field theory)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("-o", "--output", required=True, metavar="REPORT_DIR")
    add_json_flag(p)
    p.set_defaults(run=run_gait)


def _clearance_curves(paths, toe: str, treadmill: list[str], samples: int):
    import numpy as np

    from studio.biomech import gait
    from studio.biomech.io import BiomechInputError, read_markers

    curves = []
    for path in paths:
        data, _ = read_markers(path)
        missing = [n for n in [toe, *treadmill] if n not in data]
        if missing:
            raise BiomechInputError(f"{path}: no marker(s) {', '.join(missing)} "
                                    f"(have {', '.join(data)})")
        tm = np.stack([data[n] for n in treadmill], axis=1)
        ok = np.all(np.isfinite(data[toe]), axis=1)
        try:
            curves.append(gait.clearance_curves(data[toe][ok], tm, n_samples=samples))
        except ValueError as exc:
            raise BiomechInputError(f"{path}: {exc}") from None
    curves = np.concatenate(curves)
    if len(curves) < 2:
        raise BiomechInputError(f"{', '.join(map(str, paths))}: {len(curves)} gait cycle(s) "
                                "found; a comparison needs at least 2 per condition")
    return curves


def run_gait(args) -> int:
    from studio.biomech import gait, io, report, stats

    _check_range("--samples", args.samples, MIN_CYCLE_SAMPLES)
    _check_range("--alpha", args.alpha, 0, 1, open_interval=True)
    _check_range("--spm-permutations", args.spm_permutations, 0)
    treadmill = [m.strip() for m in args.treadmill.split(",") if m.strip()]
    if not treadmill:
        raise ValueError("--treadmill: needs at least one marker name")
    curves = {args.label_a: _clearance_curves(args.a, args.toe, treadmill, args.samples),
              args.label_b: _clearance_curves(args.b, args.toe, treadmill, args.samples)}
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
               "n_samples": args.samples}
    rows = []
    ma, mb = gait.mean_sd(a), gait.mean_sd(b)
    for k in range(a.shape[1]):
        rows.append({"percent": 100 * k / (a.shape[1] - 1),
                     f"{args.label_a}_mean_m": ma.mean[k], f"{args.label_a}_sd_m": ma.sd[k],
                     f"{args.label_b}_mean_m": mb.mean[k], f"{args.label_b}_sd_m": mb.sd[k],
                     "ks_statistic": ks.statistic[k], "ks_p": ks.p_value[k], "ks_h": ks.h[k],
                     "spm_z": spm.z[k], "spm_h": spm.h[k]})
    with report.staged_directory(out_dir) as stage:
        io.write_json(stage / "summary.json", summary)
        io.write_rows_csv(stage / "curves.csv", rows)
        fig1 = report.figure_png(report.mean_sd_figure(
            curves, f"Toe clearance, mean +- 1 SD over normalised gait cycles "
                    f"({args.samples} samples, swing first)"))
        fig2 = report.figure_png(report.ks_map_figure(
            {f"KS {args.label_a} vs {args.label_b}": ks.h, f"{spm.name}": spm.h},
            f"Per-index tests, alpha = {args.alpha:g} ({spm.name}: {spm.inference})"))
        (stage / "mean_sd.png").write_bytes(fig1)
        (stage / "per_index.png").write_bytes(fig2)
        report.write_report(stage, "Gait: toe clearance", [
            ("Inputs", [f"{args.label_a}: {', '.join(map(str, args.a))} ({len(a)} cycles); "
                        f"{args.label_b}: {', '.join(map(str, args.b))} ({len(b)} cycles)"]),
            ("Maximum toe clearance (Table 4.1 style, mm)", [table]),
            ("Mean +- SD (Fig. 4.4 style)", [fig1]),
            ("Per-index Kolmogorov-Smirnov and SPM (Fig. 4.5 style)", [
                f"KS similar (h = 0) at {100 * ks.similar_fraction():.1f} % of the cycle; "
                f"{spm.name} ({spm.inference}) p = {spm.p_value:.4g}", fig2]),
        ])
    emit(args, io.to_jsonable(summary | {"report": str(out_dir / "report.html")}),
         lambda d: "\n".join(f"{r['condition']}: max clearance {r['mean_mm']:.2f} +- "
                             f"{r['sd_mm']:.2f} mm ({r['n_cycles']} cycles)" for r in table)
         + f"\nreport: {out_dir / 'report.html'}")
    return 0
