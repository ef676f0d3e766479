"""Reading marker data (CSV, OpenSim TRC, C3D) and writing results (CSV, JSON).

Positions come out in metres: TRC and C3D declare their units (mm is converted); CSV files
are metres unless the caller says otherwise. Malformed input raises `BiomechInputError`
(a ValueError) naming the file, the row (1-based line number) and the column.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from dataclasses import dataclass
from decimal import Decimal
from pathlib import Path

import numpy as np

from studio.private_files import open_private, write_private_text

UNIT_SCALE = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
BLOCK_COLUMNS = ("trial", "participant", "subject", "condition", "block", "session")
COORDINATES = ("x", "y", "z")
_HEADER_CELL = re.compile(r"^(?P<name>[^()]*?)\s*(\((?P<unit>[^()]*)\))?$")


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
    """Columns of a CSV file with a header row, by name (a header unit, `hand_x (mm)`, is not part
    of the name). Columns in `numeric` (default: all but the block columns such as `trial`) are
    parsed as finite floats; numeric columns with a length unit in the header are in metres."""
    return _read_csv_table(path, numeric)[0]


def _read_csv_table(path, numeric: list[str] | None) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """(columns by name, header unit by name: "" when none) of `read_csv_table`."""
    path = Path(path)
    rows = _read_rows(path)
    cells = [_split_header(h, path, rows[0][0]) if h.strip() else ("", "") for h in rows[0][1]]
    header = [name for name, _ in cells]
    units = dict(cells)
    if len(set(header)) != len(header) or any(not h for h in header):
        raise BiomechInputError(f"{path}: row {rows[0][0]}: header needs unique, non-empty names")
    if numeric is None:
        numeric = [h for h in header if h.lower() not in BLOCK_COLUMNS]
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
        if name in numeric and units[name]:
            where = f"{path}: column {name!r}"
            table[name] = (table[name] * _scale(units[name], where) if _is_coordinate(name)
                           else _to_si(table[name], units[name], where))
    return table, units


def _is_coordinate(name: str) -> bool:
    """Columns named x, y, z or NAME_x, NAME_y, NAME_z hold positions: their unit must be a length."""
    key = name.lower()
    return key in COORDINATES or key[-2:] in ("_x", "_y", "_z")


def _to_si(values: np.ndarray, unit: str, where: str) -> np.ndarray:
    """Values of a column converted to SI by its header unit: lengths (m, cm, mm) exactly as the
    coordinate reader does; other units (s, N, ms, deg, ...) by the LfD reader's table."""
    from lfd import LfdInputError
    from lfd.demonstrations import to_si

    if unit.strip().lower() in UNIT_SCALE:
        return values * _scale(unit, where)
    try:
        return to_si(values, unit.strip())[0]
    except LfdInputError as exc:
        raise BiomechInputError(f"{where}: {exc}") from None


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




@dataclass(frozen=True)
class PointsTable:
    """Points read from a CSV: `points` (n, d) in metres (when the header gave units), the
    `columns` used, their header `units` ("" when none), and the per-row `labels` of the block
    column (or None)."""

    points: np.ndarray
    columns: tuple[str, ...]
    units: tuple[str, ...]
    labels: np.ndarray | None


def read_points_csv(path) -> np.ndarray:
    """An (n, d) sample from a CSV file: every column numeric; a header row is optional."""
    return read_labelled_points_csv(path, None)[0]


def read_labelled_points_csv(path, label_column: str | None) -> tuple[np.ndarray, np.ndarray | None]:
    """(points, labels) of `read_coordinates_csv` (labels of `label_column`, or None)."""
    table = read_coordinates_csv(path, label_column=label_column)
    return table.points, table.labels


def _split_header(cell: str, path: Path, line: int) -> tuple[str, str]:
    """"x (mm)" -> ("x", "mm"); the unit is checked where the column is used."""
    match = _HEADER_CELL.match(cell.strip())
    if not match or not match["name"]:
        raise BiomechInputError(f"{path}: row {line}: header cell {cell!r}: must be NAME or NAME (UNIT)")
    return match["name"], (match["unit"] or "").strip()


def read_coordinates_csv(path, columns: list[str] | None = None,
                         label_column: str | None = None) -> PointsTable:
    """Coordinates from a CSV file, converted to metres by their header units (`x (mm)`).

    Which columns are coordinates: `columns` when given (names without units); else the columns
    named x, y, z (those present); else, in a file with no header row, every column. A block
    column (`label_column`, or one named trial, participant, ...) is never a coordinate; other
    columns not chosen are ignored. Header units must be m, cm or mm."""
    path = Path(path)
    rows = _read_rows(path)
    header = None
    if not _looks_numeric([c.strip() for c in rows[0][1]]):
        header = [_split_header(c, path, rows[0][0]) for c in rows[0][1]]
        rows = rows[1:]
    if not rows:
        raise BiomechInputError(f"{path}: no data rows")
    names = [name for name, _ in header] if header else [str(c + 1) for c in range(len(rows[0][1]))]
    have = ", ".join(names) if header else "no header row"
    for wanted in ([label_column] if label_column else []) + list(columns or []):
        if header is None or wanted not in names:
            raise BiomechInputError(f"{path}: missing column {wanted!r} ({have})")
    blocks = {label_column} | ({n for n in names if n.lower() in BLOCK_COLUMNS} if header else set())
    if columns:
        chosen = list(columns)
        clash = [c for c in chosen if c in blocks]
        if clash:
            raise BiomechInputError(f"{path}: column {clash[0]!r} holds block labels, not a coordinate")
    elif header is None:
        chosen = names
    else:
        chosen = [n for n in names if n.lower() in COORDINATES]
        if not chosen:
            raise BiomechInputError(f"{path}: no columns named x, y, z ({have}); name the "
                                    f"coordinates with --columns")
    at = [names.index(c) for c in chosen]
    label_at = names.index(label_column) if label_column else -1
    width = len(names)
    units = tuple(header[j][1] for j in at) if header else ("",) * len(at)
    factors = [_scale(u, f"{path}: column {names[j]!r}") if u else 1.0
               for u, j in zip(units, at)]
    # converted in decimal, so the same points written in mm and in m give the same floats
    scale = [Decimal(str(f)) if f != 1 else None for f in factors]
    out = np.empty((len(rows), len(at)))
    labels = []
    for k, (line, r) in enumerate(rows):
        if len(r) != width:
            raise BiomechInputError(f"{path}: row {line}: has {len(r)} columns, expected {width}")
        cells = [c.strip() for c in r]
        if label_at >= 0:
            if not cells[label_at]:
                raise BiomechInputError(f"{path}: row {line}, column {label_column!r}: "
                                        f"empty block label")
            labels.append(cells[label_at])
        for c, j in enumerate(at):
            out[k, c] = _number(cells[j], path, line, names[j])
            if scale[c] is not None:  # "12.345 mm" -> exactly the metres "0.012345 m" reads as
                out[k, c] = float(Decimal(cells[j]) * scale[c])
    return PointsTable(out, tuple(chosen), units, np.array(labels, dtype=object) if label_at >= 0 else None)


def read_arm_csv(path, unit: str = "m"):
    """An ArmRecording from a CSV with columns hand_x..z, elbow_x..z, shoulder_x..z (in `unit`,
    or in the unit their header names: `hand_x (mm)`) and an optional `trial` column (default:
    one trial)."""
    from studio.biomech.arm import ArmRecording

    cols = [f"{j}_{a}" for j in ("hand", "elbow", "shoulder") for a in "xyz"]
    table, units = _read_csv_table(path, cols)
    s = _scale(unit, f"{path}: unit")
    # a header unit (`hand_x (mm)`) was applied on reading; columns without one are in `unit`
    joints = {j: np.column_stack([table[f"{j}_{a}"] * (1.0 if units[f"{j}_{a}"] else s) for a in "xyz"])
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
    write_private_text(path, "\n".join(head + body) + "\n")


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
    os.chmod(path, 0o600)  # marker recordings are patient data (studio.private_files)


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
    with open_private(path, "w", newline="", encoding="utf-8") as f:
        if not rows:
            return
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
    write_private_text(path, json.dumps(to_jsonable(data), indent=2, sort_keys=True,
                                     allow_nan=False) + "\n")
