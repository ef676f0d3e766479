"""`rehab-studio reproduce MODEL RECORDING [--output out.csv] [--json]`: run a learnt model over a
recording's input signals.

The recording (CSV or NPZ, format: `lfd.demonstrations`) must hold the model's input columns in the
same SI units. What is reproduced depends on the model's kind:

- gmr: GMR of the outputs on the inputs; reports the output variance statistics (thesis Table 6.1).
- impedance: the therapist force f_T(x) = sum_i w_i K_T,i (x_f - x) over the recorded positions
  (ch. 5, eq. 5.6).
- seds: the stable system's velocity over the recorded positions, and where a rollout from the
  first recorded position ends after the recording's duration.

When the recording also holds the output columns, it reports the mean absolute error, maximum
absolute error and correlation between reproduced and recorded outputs (for impedance the modelled
net force f_T + f_NA against the recorded sensed force, as in thesis Fig. 5.8). --output writes the
time and each reproduced output (and its GMR variance) as CSV.
"""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "reproduce", help="reproduce a learnt behaviour (GMR, impedance force, SEDS) over a recorded input",
        description="Run a model file from `rehab-studio learn` over the input signals of a recording: GMR "
                    "outputs, the therapist force of an impedance model over recorded positions, or the "
                    "velocity of a SEDS model.")
    parser.add_argument("model", help="model file written by `rehab-studio learn`")
    parser.add_argument("recording", help="recording with the model's input signals (.csv or .npz)")
    parser.add_argument("--output", metavar="CSV", help="write the reproduced outputs (and GMR variances) here")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def _columns(recording, mapping, names):
    """(time, values (N, len(names))) for the named columns on one clock, checking units."""
    import numpy as np

    resolved = [recording.resolve(n) for n in names]
    for name, (_, _, unit) in zip(names, resolved):
        wanted = mapping.unit_of(name)
        if unit != wanted:
            raise ValueError(f"{recording.source}: signal {name!r}: unit {unit or '(none)'!r} does not match "
                             f"the model's {wanted or '(none)'!r}")
    clock = resolved[0][0]
    if any(t.shape != clock.shape or not np.allclose(t, clock) for t, _, _ in resolved):
        recording = recording.resample(clock.shape[0])  # put signals of different rates on one clock
        resolved = [recording.resolve(n) for n in names]
        clock = resolved[0][0]
    return clock, np.hstack([v for _, v, _ in resolved])


def run(args) -> int:
    import numpy as np

    import lfd

    from studio.commands._input import input_file, output_file

    if args.output:
        output_file("--output", args.output, "reproduced.csv")
    model = lfd.load_model(input_file(args.model))
    recording = lfd.read_demonstration(input_file(args.recording))
    mapping = model.mapping
    time, inputs = _columns(recording, mapping, mapping.inputs)
    reproduce = {"gmr": _gmr, "impedance": _impedance, "seds": _seds}[model.kind]
    outputs, compared, extra, table = reproduce(model.behaviour, mapping, inputs, time)
    if not np.all(np.isfinite(outputs)):
        raise ValueError(f"{args.model}: the model gives non-finite outputs for {args.recording} "
                         "(its numbers are out of range)")
    entries = []
    for j, name in enumerate(mapping.outputs):
        entry = {"name": name, "unit": mapping.unit_of(name), "mean": float(outputs[:, j].mean()),
                 **{key: values[j] for key, values in extra.items()}}
        if _has(recording, name):
            _, recorded = _columns(recording, mapping, list(mapping.inputs) + [name])
            comparison = lfd.force_comparison(compared[:, j], recorded[:, -1]).to_dict()
            entry["comparison"] = {k: (v if np.isfinite(v) else None) for k, v in comparison.items()}
        entries.append(entry)
    result = {"model": str(args.model), "kind": model.kind, "recording": str(args.recording),
              "n_samples": int(time.shape[0]), "duration_s": float(time[-1] - time[0]), "outputs": entries}
    if model.kind == "seds":
        result["rollout"] = _rollout(model.behaviour, inputs, time) | {"unit": mapping.unit_of(mapping.inputs[0])}
    if args.output:
        _write(args.output, time, table)
        result["written"] = str(args.output)
    emit(args, result, _text)
    return 0


def _gmr(mixture, mapping, inputs, time):
    """GMR means, their comparison basis, per-output variance statistics, the CSV table."""
    import numpy as np

    import lfd

    means, covariances = lfd.GMR(mixture, mapping.input_indices, mapping.output_indices).predict(inputs)
    stats = lfd.variance_statistics(covariances)
    variance = [{"mean": float(stats.mean[j]), "max": float(stats.max[j]), "min": float(stats.min[j])}
                for j in range(len(mapping.outputs))]
    variances = np.diagonal(covariances, axis1=1, axis2=2)
    table = []
    for j, name in enumerate(mapping.outputs):
        table += [(_header(name, mapping.unit_of(name)), means[:, j]), (f"{name}.variance", variances[:, j])]
    return means, means, {"variance": variance}, table


def _impedance(model, mapping, inputs, time):
    """Therapist force f_T over the positions; net modelled force f_T + f_NA to compare with sensed force."""
    force, net = model.force(inputs), model.assisted_force(inputs)
    units = [mapping.unit_of(name) for name in mapping.outputs]
    table = [(_header(f"therapist_force[{j}]", units[j]), force[:, j]) for j in range(force.shape[1])]
    table += [(_header(f"modelled_sensed_force[{j}]", units[j]), net[:, j]) for j in range(net.shape[1])]
    extra = {"max_abs": [float(abs(force[:, j]).max()) for j in range(force.shape[1])]}
    return force, net, extra, table


def _seds(model, mapping, inputs, time):
    velocity = model.velocity(inputs)
    table = [(_header(name, mapping.unit_of(name)), velocity[:, j]) for j, name in enumerate(mapping.outputs)]
    return velocity, velocity, {}, table


def _rollout(model, inputs, time) -> dict:
    """Integrate the SEDS from the first recorded position for the recording's duration."""
    import numpy as np

    n_steps = max(1, time.shape[0] - 1)
    path = model.simulate(inputs[:1], dt=float(time[-1] - time[0]) / n_steps, n_steps=n_steps)[:, 0]
    return {"start": inputs[0].tolist(), "end": path[-1].tolist(), "target": model.target.tolist(),
            "final_distance_to_target": float(np.linalg.norm(path[-1] - model.target)),
            "recorded_final_distance_to_target": float(np.linalg.norm(inputs[-1] - model.target))}


def _header(name: str, unit: str) -> str:
    return f"{name} ({unit})" if unit else name


def _has(recording, name: str) -> bool:
    try:
        recording.resolve(name)
    except ValueError:
        return False
    return True


def _write(path, time, table) -> None:
    import csv

    import numpy as np

    from studio.private_files import open_private

    with open_private(path, "w", newline="", encoding="utf-8") as handle:  # derived from a patient's recording
        writer = csv.writer(handle)
        writer.writerow(["time (s)"] + [header for header, _ in table])
        writer.writerows(np.column_stack([time] + [values for _, values in table]).tolist())


def _num(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}" if unit else f"{value:.4g} (dimensionless)"


def _squared(unit: str) -> str:
    return f"({unit})^2" if "/" in unit or "*" in unit else (f"{unit}^2" if unit else "")


def _text(result: dict) -> str:
    lines = [f"reproduced {len(result['outputs'])} output(s) of the {result['kind']} model over {result['n_samples']} "
             f"samples ({result['duration_s']:.3g} s) of {result['recording']}"]
    for out in result["outputs"]:
        unit = out["unit"]
        line = f"  {out['name']}: mean {_num(out['mean'], unit)}"
        if "variance" in out:
            v, squared = out["variance"], _squared(unit)
            line += (f", GMR variance mean {_num(v['mean'], squared)}, max {_num(v['max'], squared)}, "
                     f"min {_num(v['min'], squared)}")
        if "max_abs" in out:
            line += f" (therapist force f_T), max |f_T| {_num(out['max_abs'], unit)}"
        if "comparison" in out:
            c = out["comparison"]
            corr = "n/a" if c["correlation"] is None else f"{c['correlation']:.3f}"
            what = ("modelled sensed force f_T + f_NA vs the recorded " + out["name"]
                    if result["kind"] == "impedance" else f"vs the recorded {out['name']}")
            line += (f"; {what}: MAE {_num(c['mae'], unit)}, max error {_num(c['max_abs_error'], unit)}, "
                     f"correlation {corr}")
        lines.append(line)
    if "rollout" in result:
        r = result["rollout"]
        lines.append(f"  rollout from the first position ends {_num(r['final_distance_to_target'], r['unit'])} "
                     "from the target")
    if "written" in result:
        lines.append(f"wrote {result['written']}")
    return "\n".join(lines)
