"""Reading marker data (CSV, OpenSim TRC, C3D) and writing results (CSV, JSON).

Positions come out in metres: TRC and C3D declare their units (mm is converted); CSV files
are metres unless the caller says otherwise. Malformed input raises `BiomechInputError`
(a ValueError) naming the file, the row (1-based line number) and the column.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

UNIT_SCALE = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}


class BiomechInputError(ValueError):
    """A data file that cannot be used; the message names file, row and column."""


def _scale(unit: str, where: str) -> float:
    key = unit.strip().lower()
    if key not in UNIT_SCALE:
        raise BiomechInputError(f"{where}: unknown length unit {unit!r} (use m, cm or mm)")
    return UNIT_SCALE[key]


def _number(text: str, path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise BiomechInputError(f"{path}: row {line}, column {column!r}: "
                                f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise BiomechInputError(f"{path}: row {line}, column {column!r}: must be finite, "
                                f"got {text!r}")
    return value


def read_csv_table(path, *, numeric: list[str] | None = None) -> dict[str, np.ndarray]:
    """Columns of a CSV file with a header row. Columns in `numeric` (default: all but
    `trial`, `participant`, `condition`) are parsed as finite floats."""
    path = Path(path)
    rows = _read_rows(path)
    header = [h.strip() for h in rows[0][1]]
    if len(set(header)) != len(header) or any(not h for h in header):
        raise BiomechInputError(f"{path}: row {rows[0][0]}: header needs unique, non-empty names")
    if numeric is None:
        numeric = [h for h in header if h not in ("trial", "participant", "condition")]
    for name in numeric:
        if name not in header:
            raise BiomechInputError(f"{path}: missing column {name!r} (have {', '.join(header)})")
    body = rows[1:]
    if not body:
        raise BiomechInputError(f"{path}: no data rows after the header")
    table = {}
    for c, name in enumerate(header):
        values = []
        for line, r in body:
            if len(r) != len(header):
                raise BiomechInputError(f"{path}: row {line}: has {len(r)} columns, "
                                        f"the header has {len(header)}")
            cell = r[c].strip()
            values.append(_number(cell, path, line, name) if name in numeric else cell)
        table[name] = np.array(values, dtype=float if name in numeric else object)
    return table


def _looks_numeric(cells) -> bool:
    try:
        [float(c) for c in cells]
        return True
    except ValueError:
        return False


def _read_rows(path: Path) -> list[tuple[int, list[str]]]:
    """Non-blank CSV rows with their 1-based line numbers; text that is not UTF-8 is refused."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = [(i + 1, r) for i, r in enumerate(csv.reader(f)) if any(c.strip() for c in r)]
    except UnicodeDecodeError as exc:
        raise BiomechInputError(f"{path}: not a UTF-8 text CSV file (byte {exc.start})") from None
    except csv.Error as exc:
        raise BiomechInputError(f"{path}: not a CSV file ({exc})") from None
    if not rows:
        raise BiomechInputError(f"{path}: empty file")
    return rows


def read_points_csv(path) -> np.ndarray:
    """An (n, d) sample from a CSV file: every column numeric; a header row is optional."""
    return read_labelled_points_csv(path, None)[0]


def read_labelled_points_csv(path, label_column: str | None) -> tuple[np.ndarray, np.ndarray | None]:
    """An (n, d) sample and, with `label_column`, the per-row labels of that column (e.g. the
    trial or participant, for block permutation). Labels need a header row; every other
    column must be numeric."""
    path = Path(path)
    rows = _read_rows(path)
    names = None
    if not _looks_numeric([c.strip() for c in rows[0][1]]):
        names = [c.strip() for c in rows[0][1]]
        rows = rows[1:]
    if label_column is not None and (names is None or label_column not in names):
        have = ", ".join(names) if names else "no header row"
        raise BiomechInputError(f"{path}: missing column {label_column!r} ({have})")
    if not rows:
        raise BiomechInputError(f"{path}: no data rows")
    width = len(names) if names else len(rows[0][1])
    label_at = names.index(label_column) if label_column is not None else -1
    if width - (label_at >= 0) == 0:
        raise BiomechInputError(f"{path}: no numeric columns besides {label_column!r}")
    out = np.empty((len(rows), width - (label_at >= 0)))
    labels = []
    for k, (line, r) in enumerate(rows):
        if len(r) != width:
            raise BiomechInputError(f"{path}: row {line}: has {len(r)} columns, expected {width}")
        cells = [c.strip() for c in r]
        if label_at >= 0:
            if not cells[label_at]:
                raise BiomechInputError(f"{path}: row {line}, column {label_column!r}: "
                                        f"empty block label")
            labels.append(cells.pop(label_at))
        columns = [n for n in names if n != label_column] if names else None
        for c, cell in enumerate(cells):
            out[k, c] = _number(cell, path, line, columns[c] if columns else str(c + 1))
    return out, (np.array(labels, dtype=object) if label_at >= 0 else None)


def read_arm_csv(path, unit: str = "m"):
    """An ArmRecording from a CSV with columns hand_x..z, elbow_x..z, shoulder_x..z and an
    optional `trial` column (default: one trial)."""
    from studio.biomech.arm import ArmRecording

    cols = [f"{j}_{a}" for j in ("hand", "elbow", "shoulder") for a in "xyz"]
    table = read_csv_table(path, numeric=cols)
    s = _scale(unit, f"{path}: unit")
    joints = {j: np.column_stack([table[f"{j}_{a}"] for a in "xyz"]) * s
              for j in ("hand", "elbow", "shoulder")}
    trial = table.get("trial", np.zeros(len(joints["hand"]), dtype=object))
    return ArmRecording(joints["hand"], joints["elbow"], joints["shoulder"], trial.astype(str))


# ---------------------------------------------------------------- TRC and C3D

def read_trc(path) -> tuple[dict[str, np.ndarray], float]:
    """Markers of an OpenSim .trc file as {name: (T, 3) metres} and the data rate (Hz).

    Accepts what common motion-capture software writes: header fields padded with spaces or repeated
    tabs, empty header fields, trailing tabs, a Windows path in the first line, CRLF line ends, a
    UTF-8 byte-order mark or a Latin-1 file, occluded markers as empty cells or NaN (rows cut short
    after the last visible marker too), marker names with dots or spaces, units m, cm or mm.
    """
    path = Path(path)
    lines = _text_lines(path)
    if len(lines) < 5 or not lines[0].lstrip().startswith("PathFileType"):
        raise BiomechInputError(f"{path}: row 1: not a TRC file (expected 'PathFileType')")
    meta = _trc_header(lines[1], lines[2])
    for key in ("DataRate", "NumMarkers", "Units"):
        if key not in meta:
            raise BiomechInputError(f"{path}: row 2: header lacks {key!r}")
    rate = _number(meta["DataRate"], path, 3, "DataRate")
    if rate <= 0:
        raise BiomechInputError(f"{path}: row 3, column 'DataRate': must be > 0, got {meta['DataRate']!r}")
    unit = meta["Units"].lower().replace("metre", "meter").rstrip("s")
    scale = _scale(_UNIT_WORDS.get(unit, meta["Units"]), f"{path}: row 3, column 'Units'")
    names = [n.strip() for n in lines[3].split("\t")[2:] if n.strip()]
    n_markers = int(_number(meta["NumMarkers"], path, 3, "NumMarkers"))
    if len(names) != n_markers:
        raise BiomechInputError(f"{path}: row 4: {len(names)} marker names, "
                                f"NumMarkers says {n_markers}")
    data = []
    for line_no, text in enumerate(lines[5:], start=6):
        if not text.strip():
            continue
        cells = text.split("\t")
        if len(cells) < 2 + 3 * n_markers:
            # some tools cut a row after its last visible marker: only whole markers may be missing
            if len(cells) < 2 or (len(cells) - 2) % 3:
                raise BiomechInputError(f"{path}: row {line_no}: {len(cells)} columns, "
                                        f"expected {2 + 3 * n_markers}")
            cells = cells + [""] * (2 + 3 * n_markers - len(cells))
        row = []
        for c in range(3 * n_markers):
            cell = cells[2 + c].strip()
            column = f"{names[c // 3]}.{'XYZ'[c % 3]}"
            missing = cell == "" or cell.lower() == "nan"  # occluded marker
            row.append(math.nan if missing else _number(cell, path, line_no, column))
        data.append(row)
    if not data:
        raise BiomechInputError(f"{path}: no data rows after the header")
    arr = np.array(data, dtype=float).reshape(len(data), n_markers, 3) * scale
    return {name: arr[:, k] for k, name in enumerate(names)}, rate


_UNIT_WORDS = {"meter": "m", "millimeter": "mm", "centimeter": "cm"}  # units spelt out by some tools


def _text_lines(path: Path) -> list[str]:
    """Lines of a text file: UTF-8 (with or without a byte-order mark), else Latin-1 (Windows tools)."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    if "\x00" in text:
        raise BiomechInputError(f"{path}: a binary file, not a text TRC file")
    return text.splitlines()


def _trc_header(keys_line: str, values_line: str) -> dict[str, str]:
    """The TRC header's key row and value row as a dict.

    Tools pad these rows with spaces or repeated tabs, or leave fields empty; when the non-empty keys
    and values pair up one to one, that pairing is used, else the tab columns (empty fields kept).
    """
    keys, values = keys_line.split(), values_line.split()
    if len(keys) == len(values):
        return dict(zip(keys, values))
    return {k.strip(): v.strip() for k, v in zip(keys_line.split("\t"), values_line.split("\t")) if k.strip()}


def write_trc(path, markers: dict[str, np.ndarray], rate: float, unit: str = "mm") -> None:
    """Write {name: (T, 3) metres} as an OpenSim .trc file in `unit`."""
    path = Path(path)
    names = list(markers)
    n_frames = len(next(iter(markers.values())))
    s = 1.0 / _scale(unit, "unit")
    head = [f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames",
            f"{rate:g}\t{rate:g}\t{n_frames}\t{len(names)}\t{unit}\t{rate:g}\t1\t{n_frames}",
            "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t",
            "\t\t" + "\t".join(f"{a}{k + 1}" for k in range(len(names)) for a in "XYZ"), ""]
    body = []
    for f in range(n_frames):
        cells = [str(f + 1), f"{f / rate:.6f}"]
        for name in names:
            cells += [f"{v * s:.6f}" for v in markers[name][f]]
        body.append("\t".join(cells))
    path.write_text("\n".join(head + body) + "\n", encoding="utf-8")


def read_c3d(path) -> tuple[dict[str, np.ndarray], float]:
    """Markers of a .c3d file (via ezc3d) as {label: (T, 3) metres} and the point rate (Hz)."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises plain RuntimeErrors for unreadable files
        raise BiomechInputError(f"{path}: not a readable C3D file ({exc})") from None
    point = c["parameters"]["POINT"]
    labels = [str(x).strip() for x in point["LABELS"]["value"]]
    unit = str(point["UNITS"]["value"][0]) if "UNITS" in point else "mm"
    scale = _scale(unit, f"{path}: POINT:UNITS")
    rate = float(point["RATE"]["value"][0])
    pts = np.asarray(c["data"]["points"], dtype=float)[:3] * scale  # (3, markers, frames)
    residuals = c["data"].get("meta_points", {}).get("residuals")
    if residuals is not None and np.shape(residuals)[1:] == pts.shape[1:]:
        pts[:, np.asarray(residuals)[0] < 0] = np.nan  # C3D marks an occluded marker by residual -1
    return {name: pts[:, k, :].T.copy() for k, name in enumerate(labels)}, rate


def write_c3d(path, markers: dict[str, np.ndarray], rate: float) -> None:
    """Write {label: (T, 3) metres} as a .c3d file in millimetres (via ezc3d)."""
    import ezc3d

    names = list(markers)
    arr = np.stack([markers[n] for n in names], axis=1) * 1000.0  # (T, M, 3)
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rate)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c["parameters"]["POINT"]["UNITS"]["value"] = ("mm",)
    points = np.ones((4, len(names), arr.shape[0]))
    points[:3] = arr.transpose(2, 1, 0)
    c["data"]["points"] = points
    c.write(str(path))


def read_markers(path) -> tuple[dict[str, np.ndarray], float | None]:
    """Markers from .trc, .c3d or .csv (columns NAME_x, NAME_y, NAME_z in metres)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".trc":
        return read_trc(path)
    if suffix == ".c3d":
        return read_c3d(path)
    if suffix == ".csv":
        table = read_csv_table(path)
        bases = sorted({k[:-2] for k in table if k[-2:] in ("_x", "_y", "_z")})
        markers = {}
        for b in bases:
            if not all(f"{b}_{a}" in table for a in "xyz"):
                raise BiomechInputError(f"{path}: marker {b!r} needs {b}_x, {b}_y and {b}_z")
            markers[b] = np.column_stack([table[f"{b}_{a}"] for a in "xyz"])
        if not markers:
            raise BiomechInputError(f"{path}: no NAME_x/NAME_y/NAME_z marker columns")
        return markers, None
    raise BiomechInputError(f"{path}: unsupported file type {suffix!r} (use .csv, .trc or .c3d)")


# ---------------------------------------------------------------- output

def write_rows_csv(path, rows: list[dict]) -> None:
    path = Path(path)
    if not rows:
        path.write_text("", encoding="utf-8")
        return
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not math.isfinite(float(x)) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def to_jsonable(x):
    """Plain JSON types; NaN and infinities become null."""
    return _jsonable(x)


def write_json(path, data) -> None:
    Path(path).write_text(json.dumps(to_jsonable(data), indent=2, sort_keys=True,
                                     allow_nan=False) + "\n", encoding="utf-8")
