"""`rehab-studio learn DEMO... --inputs a,b --outputs c [-k 12|auto] [-o model.json] [--json]`:
fit a GMM to demonstrations for GMR reproduction and write a model file.

DEMO files are CSV or NPZ recordings of named signals (format: `lfd.demonstrations`). Each is
resampled to --samples points (thesis default 100) and the named columns are stacked, inputs first.
A column is a signal name, NAME[i] for one component of a vector signal, or NAME.dot for its
filtered time derivative.
"""

from __future__ import annotations

import sys

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "learn", help="learn a behaviour (GMM for GMR) from demonstration recordings",
        description="Fit a Gaussian mixture to demonstrations and write a model file for `reproduce`.")
    parser.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration files (.csv or .npz)")
    parser.add_argument("--inputs", required=True, help="comma-separated input columns (GMR queries)")
    parser.add_argument("--outputs", required=True, help="comma-separated output columns (GMR results)")
    parser.add_argument("-k", "--components", default="12",
                        help="number of Gaussians, or 'auto' for a BIC sweep over 1..15 (default 12)")
    parser.add_argument("-o", "--output", default="model.json", help="model file to write (default model.json)")
    parser.add_argument("--samples", type=int, default=100, help="samples per demonstration after resampling")
    parser.add_argument("--reg", type=float, default=1e-4, help="covariance regularisation, SI units^2 (1e-4)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the k-means initialisation")
    parser.add_argument("--cross-validate", action="store_true",
                        help="also report leave-one-out mean absolute error per demonstration (thesis Table 3.1)")
    parser.add_argument("--labels", help="comma-separated behaviour label per DEMO, to average errors by behaviour")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def _columns(text: str, option: str) -> list[str]:
    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise ValueError(f"{option}: must name at least one column")
    return names


def _components(text: str) -> int | None:
    if text == "auto":
        return None
    try:
        k = int(text)
    except ValueError:
        raise ValueError(f"-k: must be a positive integer or 'auto', got {text!r}") from None
    if k < 1:
        raise ValueError(f"-k: must be >= 1, got {k}")
    return k


def run(args) -> int:
    import lfd

    inputs, outputs = _columns(args.inputs, "--inputs"), _columns(args.outputs, "--outputs")
    k = _components(args.components)
    demos = [lfd.read_demonstration(path) for path in args.demos]
    X, mapping = lfd.simultaneous(demos, inputs, outputs, n_samples=args.samples)
    fit = {"reg": args.reg, "seed": args.seed}
    sweep = None
    if k is None:
        mixture, rows = lfd.select_n_components(X, range(1, min(15, X.shape[0]) + 1),
                                                progress=sys.stderr.isatty() and not args.json, **fit)
        sweep = [{"n_components": r.n_components, "bic": r.bic, "aic": r.aic} for r in rows]
        mixture, report = lfd.fit_gmm(X, mixture.n_components, report=True, **fit)
    else:
        mixture, report = lfd.fit_gmm(X, k, report=True, **fit)
    training = {"demonstrations": [str(p) for p in args.demos], "n_components": mixture.n_components,
                "n_samples_per_demonstration": args.samples, "reg": args.reg, "tol": 1e-4, "seed": args.seed,
                "n_iter": report.n_iter, "converged": report.converged,
                "log_likelihood": report.log_likelihood, "bic": mixture.bic(X)}
    lfd.save_model(args.output, lfd.LearntModel(mixture, mapping, training))
    result = {"model": str(args.output), "columns": {"inputs": list(mapping.inputs), "outputs": list(mapping.outputs)},
              **{k_: training[k_] for k_ in ("n_components", "n_iter", "converged", "log_likelihood", "bic")},
              "n_demonstrations": len(demos), "n_samples": int(X.shape[0])}
    if sweep is not None:
        result["sweep"] = sweep
    if args.cross_validate:
        result["cross_validation"] = _cross_validate(args, X, mapping, len(demos), mixture.n_components)
    emit(args, result, _text)
    return 0


def _cross_validate(args, X, mapping, n_demos: int, k: int) -> dict:
    import lfd

    labels = [s.strip() for s in args.labels.split(",")] if args.labels else [str(p) for p in args.demos]
    if len(labels) != n_demos:
        raise ValueError(f"--labels: need one label per DEMO ({n_demos}), got {len(labels)}")
    per_demo = [X[i * args.samples:(i + 1) * args.samples] for i in range(n_demos)]
    result = lfd.leave_one_out(per_demo, mapping.input_indices, mapping.output_indices, k,
                               labels=labels, reg=args.reg, seed=args.seed)
    return {"folds": [{"left_out": str(args.demos[f.left_out]), "label": f.label,
                       "mae": dict(zip(mapping.outputs, f.mae.tolist()))} for f in result.folds],
            "by_label": {label: dict(zip(mapping.outputs, mae.tolist())) for label, mae in result.by_label().items()}}


def _text(result: dict) -> str:
    text = _summary(result)
    for label, mae in result.get("cross_validation", {}).get("by_label", {}).items():
        text += f"\n  leave-one-out MAE {label}: " + ", ".join(f"{k} {v:.4g}" for k, v in mae.items())
    return text


def _summary(result: dict) -> str:
    return (f"wrote {result['model']}: K={result['n_components']} Gaussians over "
            f"{', '.join(result['columns']['inputs'])} -> {', '.join(result['columns']['outputs'])} "
            f"from {result['n_demonstrations']} demonstrations ({result['n_samples']} samples), "
            f"average log-likelihood {result['log_likelihood']:.4g} after {result['n_iter']} EM iterations")
