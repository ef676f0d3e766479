"""`rehab-studio reproduce MODEL RECORDING [--output out.csv] [--json]`: run GMR of a learnt model
over a recording's input signals.

The recording (CSV or NPZ, format: `lfd.demonstrations`) must hold the model's input columns in the
same SI units. Reports GMR output variance statistics (thesis Table 6.1) and, when the recording
also holds the output columns, the mean absolute error, maximum absolute error and correlation
between reproduced and recorded outputs. --output writes time, each output and its variance as CSV.
"""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "reproduce", help="reproduce a learnt behaviour (GMR) over a recorded input",
        description="Query a model file's GMR with the input signals of a recording.")
    parser.add_argument("model", help="model file written by `rehab-studio learn`")
    parser.add_argument("recording", help="recording with the model's input signals (.csv or .npz)")
    parser.add_argument("--output", metavar="CSV", help="write the reproduced outputs and variances here")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def _columns(recording, mapping, names):
    """(time, values (N, len(names))) for the named columns on one clock, checking units."""
    import numpy as np

    resolved = [recording.resolve(n) for n in names]
    for name, (_, _, unit) in zip(names, resolved):
        wanted = mapping.unit_of(name)
        if wanted and unit and unit != wanted:
            raise ValueError(f"{recording.source}: signal {name!r}: unit {unit!r} does not match the model's {wanted!r}")
    clock = resolved[0][0]
    if any(t.shape != clock.shape or not np.allclose(t, clock) for t, _, _ in resolved):
        recording = recording.resample(clock.shape[0])  # put signals of different rates on one clock
        resolved = [recording.resolve(n) for n in names]
        clock = resolved[0][0]
    return clock, np.hstack([v for _, v, _ in resolved])


def run(args) -> int:
    import numpy as np

    import lfd

    model = lfd.load_model(args.model)
    recording = lfd.read_demonstration(args.recording)
    mapping = model.mapping
    time, inputs = _columns(recording, mapping, mapping.inputs)
    means, covariances = model.gmr().predict(inputs)
    variance = lfd.variance_statistics(covariances)
    outputs = []
    for j, name in enumerate(mapping.outputs):
        entry = {"name": name, "unit": mapping.unit_of(name), "mean": float(means[:, j].mean()),
                 "variance": {"mean": float(variance.mean[j]), "max": float(variance.max[j]),
                              "min": float(variance.min[j])}}
        if _has(recording, name):
            _, recorded = _columns(recording, mapping, list(mapping.inputs) + [name])
            entry["comparison"] = lfd.force_comparison(means[:, j], recorded[:, -1]).to_dict()
            entry["comparison"] = {k: (v if np.isfinite(v) else None) for k, v in entry["comparison"].items()}
        outputs.append(entry)
    if args.output:
        _write(args.output, time, mapping, means, covariances)
    result = {"model": str(args.model), "recording": str(args.recording), "n_samples": int(time.shape[0]),
              "duration_s": float(time[-1] - time[0]), "outputs": outputs}
    if args.output:
        result["written"] = str(args.output)
    emit(args, result, _text)
    return 0


def _has(recording, name: str) -> bool:
    try:
        recording.resolve(name)
    except ValueError:
        return False
    return True


def _write(path, time, mapping, means, covariances) -> None:
    import csv

    import numpy as np

    header = ["time (s)"]
    for name in mapping.outputs:
        unit = mapping.unit_of(name)
        header += [f"{name} ({unit})" if unit else name, f"{name}.variance"]
    variances = np.diagonal(covariances, axis1=1, axis2=2)
    columns = [time[:, None]]
    for j in range(len(mapping.outputs)):
        columns += [means[:, j:j + 1], variances[:, j:j + 1]]
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(np.hstack(columns).tolist())


def _text(result: dict) -> str:
    lines = [f"reproduced {len(result['outputs'])} output(s) over {result['n_samples']} samples "
             f"({result['duration_s']:.3g} s) of {result['recording']}"]
    for out in result["outputs"]:
        v = out["variance"]
        line = f"  {out['name']}: variance mean {v['mean']:.4g}, max {v['max']:.4g}, min {v['min']:.4g}"
        if "comparison" in out:
            c = out["comparison"]
            corr = "n/a" if c["correlation"] is None else f"{c['correlation']:.3f}"
            line += f"; vs recorded MAE {c['mae']:.4g}, max error {c['max_abs_error']:.4g}, correlation {corr}"
        lines.append(line)
    if "written" in result:
        lines.append(f"wrote {result['written']}")
    return "\n".join(lines)

