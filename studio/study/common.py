"""What every chapter shares: the result shape, seeding, and writing the study folder.

A study folder (`write_study`):

    report.html        the thesis's table and ours side by side, findings, each difference explained, figures
    numbers.json       every number of the table (and the findings), byte-identical for the same seed
    table.csv          the side-by-side table; tables/NAME.csv for any further table
    figures/NAME.svg   every figure, also as NAME.png
    recordings/        the raw session folders the chapter recorded (the chapter writes them there)
"""
from __future__ import annotations

import csv
import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

RECORDINGS = "recordings"
FIGURES = "figures"
SIGNIFICANT = 10  # digits kept in numbers.json: below run-to-run float noise, above what the table shows


@dataclass(frozen=True)
class Finding:
    """A thesis finding's direction: does it hold in our run, and why (or why not)."""

    name: str
    holds: bool
    explanation: str


@dataclass
class StudyResult:
    """What a chapter's `run` returns.

    ours / thesis: every number of the table by key (SI units in the key's name, e.g. "mae_n");
    rows: the side-by-side table, one dict per row (the same keys in every row; e.g. quantity,
    thesis, ours, unit); tables: further tables by name (each also a CSV); figures: matplotlib
    Figures by file stem; differences: each difference from the thesis, explained (what the virtual
    human lacks, what the thesis did that we could not); findings: the thesis's findings' directions;
    protocol: what was run (numbers of demonstrations, trials, K, seconds ...), for the report.
    """

    ours: dict[str, Any]
    thesis: dict[str, Any]
    rows: list[dict]
    figures: dict[str, Any] = field(default_factory=dict)
    differences: list[str] = field(default_factory=list)
    findings: list[Finding] = field(default_factory=list)
    tables: dict[str, list[dict]] = field(default_factory=dict)
    protocol: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Chapter:
    """One thesis chapter's experiment. run(out_dir, *, quick, seed) -> StudyResult; the chapter
    writes its session folders under `recordings(out_dir)`."""

    name: str
    title: str
    run: Callable[..., StudyResult]


def recordings(out_dir) -> Path:
    """The folder a chapter records its sessions into (created)."""
    path = Path(out_dir) / RECORDINGS
    path.mkdir(parents=True, exist_ok=True)
    return path


def child_seed(seed: int, *keys) -> int:
    """A seed for one part of a protocol (a demonstration, a trial, a fold) from the study's seed:
    the same (seed, keys) always give the same number, different keys independent streams."""
    words = [int(seed) & 0xFFFFFFFF]
    for key in keys:
        words.extend(key.encode() if isinstance(key, str) else [int(key) & 0xFFFFFFFF])
    return int(np.random.SeedSequence(words).generate_state(1)[0])


def clean(value):
    """JSON-ready: numpy to Python, floats to SIGNIFICANT digits, NaN/inf to None."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return clean(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return float(f"{x:.{SIGNIFICANT}g}") if math.isfinite(x) else None
    return value


def numbers_document(chapter: Chapter, result: StudyResult, *, quick: bool, seed: int) -> dict:
    """Everything numbers.json holds (nothing that depends on the clock or the machine)."""
    return clean({
        "chapter": chapter.name, "title": chapter.title, "quick": quick, "seed": seed,
        "protocol": result.protocol, "ours": result.ours, "thesis": result.thesis, "table": result.rows,
        "tables": result.tables,
        "findings": [{"name": f.name, "holds": f.holds, "explanation": f.explanation} for f in result.findings],
    })


def write_csv(path: Path, rows: list[dict]) -> None:
    columns = list(dict.fromkeys(k for row in rows for k in row))
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(row.get(k)) for k in columns})


def _cell(value) -> str:
    value = clean(value)
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def write_figures(folder: Path, figures: dict) -> list[str]:
    """Each figure as SVG (no date, fixed ids: the same figure gives the same file) and PNG."""
    import matplotlib

    matplotlib.rcParams["svg.hashsalt"] = "rehab-studio"
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for name, figure in figures.items():
        figure.savefig(folder / f"{name}.svg", format="svg", metadata={"Date": None})
        figure.savefig(folder / f"{name}.png", format="png", dpi=110, metadata={"Software": None})
        names.append(name)
        import matplotlib.pyplot as plt

        plt.close(figure)
    return names


def write_study(out_dir, chapter: Chapter, result: StudyResult, *, quick: bool, seed: int,
                wall_s: float | None = None) -> dict:
    """Write report.html, numbers.json, table.csv (+ tables/), figures/ into `out_dir`; returns
    the numbers document."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    document = numbers_document(chapter, result, quick=quick, seed=seed)
    (out / "numbers.json").write_text(json.dumps(document, indent=2, sort_keys=True, allow_nan=False) + "\n")
    write_csv(out / "table.csv", result.rows)
    if result.tables:
        (out / "tables").mkdir(exist_ok=True)
        for name, rows in result.tables.items():
            write_csv(out / "tables" / f"{name}.csv", rows)
    names = write_figures(out / FIGURES, result.figures)
    (out / "report.html").write_text(_report(chapter, result, document, names, quick, seed, wall_s, out))
    return document


def _table_html(rows: list[dict]) -> str:
    if not rows:
        return "<p>(empty)</p>"
    columns = list(dict.fromkeys(k for row in rows for k in row))
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(row.get(c)))}</td>" for c in columns) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _report(chapter, result, document, figure_names, quick, seed, wall_s, out: Path) -> str:
    e = html.escape
    protocol = "".join(f"<li><b>{e(str(k))}</b>: {e(str(v))}</li>" for k, v in document["protocol"].items())
    findings = "".join(
        f"<li class='{'holds' if f.holds else 'fails'}'><b>{e(f.name)}</b>: "
        f"{'holds' if f.holds else 'does NOT hold'} &mdash; {e(f.explanation)}</li>" for f in result.findings)
    differences = "".join(f"<li>{e(d)}</li>" for d in result.differences)
    tables = "".join(f"<h3>{e(name)}</h3>{_table_html(rows)}<p><a href='tables/{e(name)}.csv'>{e(name)}.csv</a></p>"
                     for name, rows in result.tables.items())
    figures = "".join(f"<figure><img src='{FIGURES}/{e(n)}.svg' alt='{e(n)}'><figcaption>{e(n)} "
                      f"(<a href='{FIGURES}/{e(n)}.svg'>SVG</a>, <a href='{FIGURES}/{e(n)}.png'>PNG</a>)"
                      f"</figcaption></figure>" for n in figure_names)
    sessions = sorted(p.name for p in (out / RECORDINGS).iterdir() if p.is_dir()) if (out / RECORDINGS).is_dir() else []
    recs = "".join(f"<li><a href='{RECORDINGS}/{e(s)}/'>{e(s)}</a></li>" for s in sessions)
    wall = f", {wall_s:.1f} s wall time" if wall_s is not None else ""
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{e(chapter.name)}: {e(chapter.title)}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}}
table{{border-collapse:collapse}}td,th{{border:1px solid #bbb;padding:.2em .6em;text-align:right}}
th{{background:#eee}}li.holds b{{color:#1a7f37}}li.fails b{{color:#b3261e}}img{{max-width:100%}}</style></head>
<body><h1>Thesis {e(chapter.name)}: {e(chapter.title)}</h1>
<p>{'Quick (reduced) protocol' if quick else 'Full protocol'}, seed {seed}{wall}. Simulated robot with
virtual humans, run through the patient-session runtime. Every number is in
<a href="numbers.json">numbers.json</a>.</p>
<h2>Protocol</h2><ul>{protocol}</ul>
<h2>The thesis's table and ours</h2>{_table_html(result.rows)}<p><a href="table.csv">table.csv</a></p>{tables}
<h2>Findings</h2><ul>{findings}</ul>
<h2>Why our numbers differ from the thesis's</h2><ul>{differences}</ul>
<h2>Figures</h2>{figures}
<h2>Recordings</h2><ul>{recs}</ul>
</body></html>
"""


# ------------------------------------------------------------------------------ sessions

def record_session(task, folder, *, mode: str, seconds: float, seed: int, model=None, prepare=None,
                   parameters: dict | None = None, callback=None, demonstration: str = "kinesthetic",
                   telerobot=None):
    """One recorded session of `task` through the patient-session runtime (`studio.session.build`
    with the virtual humans, `run_recorded` into `folder`); `prepare(session)` sets up the virtual
    humans of a protocol before it runs; demonstration / telerobot: as `build`'s (a telerobotic
    demonstration through `studio.session.telerobot`). Returns the closed session (its scenario
    keeps its state)."""
    from studio.session import build
    from studio.session.runtime import run_recorded

    session = build(task, robot="sim", mode=mode, model=model, human="virtual", seed=seed,
                    demonstration=demonstration, telerobot=telerobot)
    if prepare is not None:
        prepare(session)
    params = {"mode": mode, "robot": "sim", "seconds": seconds, "seed": seed, **(parameters or {})}
    if demonstration != "kinesthetic":
        params["demonstration"] = demonstration
    status, _ = run_recorded(session, folder, seconds, params, callback=callback)
    session.close()
    if status != "completed":
        raise RuntimeError(f"{folder}: the session ended {status} ({session.stopped or session.loop.safety.tripped})")
    return session


def session_signals(folder) -> dict:
    """name -> (t (N,), values (N, width)) of a recorded session folder."""
    from studio.recording import open_session

    return open_session(folder).signals


def save_checked_model(path, learnt, task):
    """Write a learnt model with the task's hash (as `rehab-studio learn` does) and load it back
    through the session's check (`load_checked_model`), ready for an `assist` session."""
    import lfd
    from studio.recording.folder import task_hash
    from studio.session.assist import load_checked_model

    training = {**learnt.training, "task_hash": task_hash(task.to_json())}
    lfd.save_model(path, lfd.LearntModel(learnt.behaviour, learnt.mapping, training))
    return load_checked_model(path, task)
