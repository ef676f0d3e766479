"""`rehab-studio learn`: learn a therapist's behaviour from demonstrations and write a model file.

Three modes (thesis ch. 3-6, 8.2.4):

- simultaneous (default): `learn DEMO... --inputs a,b --outputs c [-k 12|auto]` fits a GMM to the
  stacked columns (inputs first) for GMR reproduction; therapist and patient demonstrate together.
- consecutive: `learn --mode consecutive --assisted A.csv... --unassisted U.csv... --position P
  --force F` fits a GMM to the positions of all demonstrations and learns the therapist's
  stiffness per Gaussian and axis from the performance differential (ch. 5, eq. 5.3-5.6).
- seds: `learn --mode seds DEMO... --position P [--velocity V]` fits a globally stable dynamical
  system xdot = f(x) that ends at the mean final position (Khansari-Zadeh and Billard 2011).
- `learn --recipe SESSION... [--unassisted SESSION...]` learns what fits the sessions'
  task (`studio.session.demos.RECIPES`, the dashboard's table too): ch. 5 impedance for a drawer
  (SESSION... assisted, --unassisted the patient alone), GMR for the bar, treadmill, painting, crate.

DEMO files are CSV or NPZ recordings of named signals (format: `lfd.demonstrations`), or session
folders written by `rehab-studio run` (read by signal name; the model then records the task's hash). Each is
resampled to --samples points (thesis default 100). A column is a signal name, NAME[i] for one
component of a vector signal, or NAME.dot for its filtered time derivative.
"""

from __future__ import annotations

import sys

from studio.commands._output import add_json_flag, emit

MODES = ("simultaneous", "consecutive", "seds")
REG_HELP = ("covariance regularisation added to every Gaussian's diagonal, in the data's SI units squared "
            "(default 1e-4, the thesis's value; the thesis worked in mm, so on positions in m this floors "
            "every position SD at sqrt(1e-4) m = 1 cm; use 1e-10 for the thesis's 0.01 mm floor)")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "learn", help="learn a behaviour (GMR, impedance or SEDS model) from demonstration recordings",
        description="Fit a model to demonstrations and write a model file for `rehab-studio reproduce`. "
                    "simultaneous (default): DEMO... --inputs a,b --outputs c. "
                    "consecutive (impedance, thesis ch. 5): --assisted A.csv... --unassisted U.csv... "
                    "--position P --force F. seds (stable dynamical system): DEMO... --position P.")
    parser.add_argument("demos", nargs="*", metavar="DEMO",
                        help="demonstration files (.csv or .npz) for the simultaneous and seds modes")
    parser.add_argument("--mode", choices=MODES, default="simultaneous",
                        help="simultaneous: GMM for GMR over --inputs/--outputs (default); consecutive: therapist "
                             "stiffness from --assisted and --unassisted demonstrations; seds: stable motion model")
    parser.add_argument("--recipe", action="store_true",
                        help="learn what fits the session folders' task (the dashboard's recipes: ch. 5 impedance "
                             "for a drawer from DEMO... and --unassisted sessions, GMR for the other templates); "
                             "it chooses the mode and the columns")
    parser.add_argument("--inputs", help="simultaneous: comma-separated input columns (GMR queries)")
    parser.add_argument("--outputs", help="simultaneous: comma-separated output columns (GMR results)")
    parser.add_argument("--assisted", nargs="+", default=[], metavar="DEMO",
                        help="consecutive: demonstrations with the therapist helping the patient")
    parser.add_argument("--unassisted", nargs="+", default=[], metavar="DEMO",
                        help="consecutive: demonstrations of the patient alone")
    parser.add_argument("--position", help="consecutive, seds: the position signal (e.g. robot.position, or "
                                           "robot.position[1] for one axis)")
    parser.add_argument("--force", help="consecutive: the sensed force signal, as wide as --position")
    parser.add_argument("--velocity", help="seds: the velocity signal (default: POSITION.dot, filtered derivative)")
    parser.add_argument("-k", "--components", default="12",
                        help="number of Gaussians, or 'auto' for a BIC sweep over 1..15 (default 12, as in ch. 5)")
    parser.add_argument("-o", "--output", default="model.json", help="model file to write (default model.json)")
    parser.add_argument("--samples", type=int, default=100,
                        help="samples per demonstration after spline resampling (default 100)")
    parser.add_argument("--reg", type=float, default=1e-4, help=REG_HELP)
    parser.add_argument("--seed", type=int, default=0, help="seed of the k-means initialisation (>= 0)")
    parser.add_argument("--cross-validate", action="store_true",
                        help="simultaneous: also report leave-one-out mean absolute error per demonstration "
                             "(thesis Table 3.1)")
    parser.add_argument("--labels", help="comma-separated behaviour label per DEMO, to average errors by behaviour")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def derivative_of(signal: str) -> str:
    """The filtered-derivative column of a position column: robot.position -> robot.position.dot,
    robot.position[1] -> robot.position.dot[1]."""
    name, bracket, index = signal.strip().partition("[")
    return f"{name}.dot{bracket}{index}"


def _columns(text: str | None, option: str) -> list[str]:
    names = [c.strip() for c in (text or "").split(",") if c.strip()]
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


def _check_options(args) -> None:
    """Reject options that do not belong to the chosen mode, naming them."""
    if args.recipe:
        if args.mode != "simultaneous":
            raise ValueError(f"--recipe: chooses the mode itself; leave out --mode {args.mode}")
        args.mode = "recipe"
    used = {"--inputs": args.inputs, "--outputs": args.outputs, "--assisted": args.assisted,
            "--unassisted": args.unassisted, "--position": args.position, "--force": args.force,
            "--velocity": args.velocity, "--cross-validate": args.cross_validate, "--labels": args.labels,
            "DEMO": args.demos}
    allowed = {"simultaneous": {"--inputs", "--outputs", "--cross-validate", "--labels", "DEMO"},
               "consecutive": {"--assisted", "--unassisted", "--position", "--force"},
               "seds": {"--position", "--velocity", "DEMO"},
               "recipe": {"--unassisted", "DEMO"}}[args.mode]
    for option, value in used.items():
        if value and option not in allowed:
            raise ValueError(f"{option}: not used by {_mode(args)} (it takes {', '.join(sorted(allowed))})")
    if args.mode != "consecutive" and not args.demos:
        raise ValueError(f"DEMO: {_mode(args)} needs at least one demonstration file")
    if args.mode == "consecutive" and not (args.assisted and args.unassisted):
        raise ValueError("--assisted, --unassisted: --mode consecutive needs at least one file for each")
    if args.mode not in ("simultaneous", "recipe") and not args.position:
        raise ValueError(f"--position: --mode {args.mode} needs the position signal")
    if args.mode == "consecutive" and not args.force:
        raise ValueError("--force: --mode consecutive needs the sensed force signal")


def _mode(args) -> str:
    return "--recipe" if args.mode == "recipe" else f"--mode {args.mode}"


def _mixture(X, k: int | None, args):
    """(mixture, EM report, BIC sweep rows or None) for data X, with K given or chosen by BIC."""
    import lfd

    fit = {"reg": args.reg, "seed": args.seed}
    if k is not None and k > X.shape[0]:
        raise ValueError(f"-k: {k} Gaussians need at least {k} samples, the demonstrations give {X.shape[0]} "
                         f"(lower -k or raise --samples)")
    sweep = None
    if k is None:
        best, rows = lfd.select_n_components(X, range(1, min(15, X.shape[0]) + 1),
                                             progress=sys.stderr.isatty() and not args.json, **fit)
        sweep = [{"n_components": r.n_components, "bic": r.bic, "aic": r.aic} for r in rows]
        k = best.n_components
    fitted = lfd.GMMEstimator(k, **fit).fit(X)
    return fitted.model_, fitted.report_, sweep


def run(args) -> int:
    import lfd

    from studio.commands._input import output_file

    _check_options(args)
    _TASK_HASHES.clear()
    k = _components(args.components)
    output_file("-o", args.output, "model.json")
    learn = {"simultaneous": _learn_simultaneous, "consecutive": _learn_consecutive, "seds": _learn_seds,
             "recipe": _learn_recipe}[args.mode]
    model, X, result = learn(args, k)
    training = {"mode": args.mode, **model.training, "n_samples_per_demonstration": args.samples,
                "reg": args.reg, "tol": 1e-4, "seed": args.seed}
    if len(_TASK_HASHES) > 1:
        raise ValueError("DEMO: the assisted and unassisted sessions were recorded on different tasks")
    if _TASK_HASHES:
        training["task_hash"] = next(iter(_TASK_HASHES))  # `run --mode assist` refuses other tasks
    model = lfd.LearntModel(model.behaviour, model.mapping, training)
    lfd.save_model(args.output, model)
    mapping = model.mapping
    result = {"model": str(args.output), "kind": model.kind, "mode": args.mode,
              "columns": {"inputs": list(mapping.inputs), "outputs": list(mapping.outputs)},
              "units": {c: mapping.unit_of(c) for c in mapping.columns},
              "n_components": model.mixture.n_components, "n_samples": None if X is None else int(X.shape[0]),
              **result}
    emit(args, result, _text)
    return 0


def _read(paths):
    """Demonstrations from files or session folders (`studio.session.demos`); notes the task the
    sessions were recorded on, for the model file."""
    from studio.session.demos import read_demonstrations

    demos, task_hash = read_demonstrations(paths)
    if task_hash is not None:
        _TASK_HASHES.add(task_hash)
    return demos


_TASK_HASHES: set = set()  # task hashes of the session folders read by this run


def _learn_simultaneous(args, k):
    import lfd

    inputs, outputs = _columns(args.inputs, "--inputs"), _columns(args.outputs, "--outputs")
    demos = _read(args.demos)
    X, mapping = lfd.simultaneous(demos, inputs, outputs, n_samples=args.samples)
    mixture, report, sweep = _mixture(X, k, args)
    training = {"demonstrations": [str(p) for p in args.demos], "n_components": mixture.n_components,
                "n_iter": report.n_iter, "converged": report.converged,
                "log_likelihood": report.log_likelihood, "bic": mixture.bic(X)}
    result = {key: training[key] for key in ("n_iter", "converged", "log_likelihood", "bic")}
    result["n_demonstrations"] = len(demos)
    if sweep is not None:
        result["sweep"] = sweep
    if args.cross_validate:
        result["cross_validation"] = _cross_validate(args, X, mapping, len(demos), mixture.n_components)
    return lfd.LearntModel(mixture, mapping, training), X, result


def _learn_consecutive(args, k):
    import numpy as np

    import lfd

    assisted, unassisted = _read(args.assisted), _read(args.unassisted)
    diff = lfd.consecutive(assisted, unassisted, position=args.position, force=args.force, n_samples=args.samples)
    X = diff.positions
    mixture, report, sweep = _mixture(X, k, args)
    model = lfd.ImpedanceModel.fit(mixture, diff.goal, assisted=diff.assisted, unassisted=diff.unassisted)
    training = {"demonstrations": {"assisted": [str(p) for p in args.assisted],
                                   "unassisted": [str(p) for p in args.unassisted]},
                "n_components": mixture.n_components, "n_iter": report.n_iter, "converged": report.converged,
                "log_likelihood": report.log_likelihood}
    units = diff.mapping.units
    stiffness_unit = f"{units[-1]}/{units[0]}" if units[0] and units[-1] else ""
    result = {"n_iter": report.n_iter, "converged": report.converged, "log_likelihood": report.log_likelihood,
              "n_demonstrations": {"assisted": len(assisted), "unassisted": len(unassisted)},
              "goal": diff.goal.tolist(), "stiffness_unit": stiffness_unit,
              "therapist_stiffness": {"min": np.min(model.stiffness, axis=0).tolist(),
                                      "max": np.max(model.stiffness, axis=0).tolist()}}
    if sweep is not None:
        result["sweep"] = sweep
    return lfd.LearntModel(model, diff.mapping, training), X, result


def _learn_recipe(args, k):
    """The recipe of the sessions' task (-k, when given, replaces the recipe's number of Gaussians)."""
    import dataclasses

    from studio.session.demos import is_session, learn_recipe, recipe_for, task_document

    folders = [*args.demos, *args.unassisted]
    if not all(is_session(p) for p in folders):
        raise ValueError("DEMO: --recipe reads session folders (their task chooses the recipe)")
    goal, recipe = recipe_for(task_document(args.demos[0]))
    if args.components != "12":
        recipe = dataclasses.replace(recipe, components=k or recipe.components)
    model = learn_recipe(recipe, args.demos, args.unassisted, samples=args.samples, reg=args.reg, seed=args.seed)
    if "task_hash" in model.training:
        _TASK_HASHES.add(model.training["task_hash"])
    n = len(args.demos) + len(args.unassisted)
    result = {"recipe": {"goal": goal, "source": recipe.source}, "n_demonstrations": n,
              "n_samples": n * args.samples, "log_likelihood": model.training["log_likelihood"]}
    return model, None, result


def _learn_seds(args, k):
    import lfd

    demos = _read(args.demos)
    velocity = args.velocity or derivative_of(args.position)
    X, mapping = lfd.simultaneous(demos, [args.position], [velocity], n_samples=args.samples)
    d = len(mapping.inputs)
    if len(mapping.outputs) != d:
        raise ValueError(f"--velocity: {velocity!r} has {len(mapping.outputs)} columns, --position has {d}")
    if k is None:
        k = _mixture(X, None, args)[0].n_components  # K by BIC on the joint (position, velocity) data
    if k > X.shape[0]:
        raise ValueError(f"-k: {k} Gaussians need at least {k} samples, the demonstrations give {X.shape[0]}")
    blocks = [X[i * args.samples:(i + 1) * args.samples] for i in range(len(demos))]
    model = lfd.fit_seds([b[:, :d] for b in blocks], [b[:, d:] for b in blocks], k, reg=args.reg, seed=args.seed)
    stability = lfd.check_stability(model, n_starts=100, seed=args.seed)
    if not stability.stable:  # e.g. demonstrations that hardly move give a system too slow to arrive
        unit = mapping.unit_of(mapping.inputs[0])
        raise ValueError(f"DEMO: the learnt system reaches the target from only {stability.n_converged} of "
                         f"{stability.n_starts} random starts (farthest ends {stability.max_final_distance:.3g} "
                         f"{unit} away); check that the demonstrations move and end at one point")
    training = {"demonstrations": [str(p) for p in args.demos], "n_components": k,
                "stability": {"stable": stability.stable, "n_starts": stability.n_starts,
                              "n_converged": stability.n_converged,
                              "max_symmetric_eigenvalue": stability.max_symmetric_eigenvalue}}
    result = {"n_demonstrations": len(demos), "target": model.target.tolist(), "stability": training["stability"]}
    return lfd.LearntModel(model, mapping, training), X, result


def _cross_validate(args, X, mapping, n_demos: int, k: int) -> dict:
    import lfd

    if n_demos < 2:
        raise ValueError("--cross-validate: leave-one-out needs at least 2 DEMO files")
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
    columns = result["columns"]
    head = (f"wrote {result['model']}: {result['kind']} model, K={result['n_components']} Gaussians over "
            f"{', '.join(columns['inputs'])} -> {', '.join(columns['outputs'])} ({result['n_samples']} samples)")
    if "recipe" in result:
        recipe = result["recipe"]
        return head + f" from {result['n_demonstrations']} sessions, by the {recipe['goal']} recipe ({recipe['source']})"
    if result["kind"] == "gmr":
        head += (f" from {result['n_demonstrations']} demonstrations, average log-likelihood "
                 f"{result['log_likelihood']:.4g} after {result['n_iter']} EM iterations")
    elif result["kind"] == "impedance":
        n = result["n_demonstrations"]
        unit = f" {result['stiffness_unit']}" if result["stiffness_unit"] else ""
        k_t = result["therapist_stiffness"]
        position_unit = result["units"][columns["inputs"][0]]
        head += (f" from {n['assisted']} assisted and {n['unassisted']} unassisted demonstrations; goal "
                 f"{_vector(result['goal'], position_unit)}; therapist stiffness per axis from {_vector(k_t['min'])} "
                 f"to {_vector(k_t['max'])}{unit}")
    else:
        s = result["stability"]
        head += (f" from {result['n_demonstrations']} demonstrations; target "
                 f"{_vector(result['target'], result['units'][columns['inputs'][0]])}; "
                 f"{s['n_converged']}/{s['n_starts']} random starts converge")
    for label, mae in result.get("cross_validation", {}).get("by_label", {}).items():
        head += f"\n  leave-one-out MAE {label}: " + ", ".join(
            f"{k} {_with_unit(v, result['units'][k])}" for k, v in mae.items())
    return head


def _with_unit(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}" if unit else f"{value:.4g} (dimensionless)"


def _vector(values, unit: str = "") -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in values) + "]" + (f" {unit}" if unit else "")
