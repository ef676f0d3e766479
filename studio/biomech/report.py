"""Figures (matplotlib, Agg) and a self-contained HTML report with embedded PNGs.

- `voxel_map_figure`: Fig. 7.4 - grid points of measurable clusters in black, similar ones
  circled in red, one panel per displacement.
- `mean_sd_figure`: Fig. 4.4 - mean +- SD clearance curves over the normalised gait cycle.
- `ks_map_figure`: Fig. 4.5 - per-index h (0 similar, 1 different) for each comparison.
"""

from __future__ import annotations

import base64
import html
import io
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    _pyplot().close(fig)
    return buf.getvalue()


def voxel_map_figure(analysis, title: str = ""):
    """3-D scatter of the voxel centres (mm) for H2E and E2S."""
    plt = _pyplot()
    fig = plt.figure(figsize=(11, 5))
    for k, which in enumerate(("h2e", "e2s")):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        measurable = analysis.measurable
        pts = np.array([v.centre for v in measurable]).reshape(-1, 3) * 1000
        similar = np.array([v.results[which]["similar"] for v in measurable], dtype=bool)
        others = np.array([v.centre for v in analysis.voxels if not v.measurable]).reshape(-1, 3) * 1000
        if len(others):
            ax.scatter(*others.T, s=4, c="0.8", label="not measurable")
        if len(pts):
            ax.scatter(*pts.T, s=8, c="k", label="measurable")
            if similar.any():
                ax.scatter(*pts[similar].T, s=60, facecolors="none", edgecolors="r",
                           label="similar")
        pct = analysis.percent_similar(which)
        ax.set_title(f"{which.upper()}: {pct:.2f} % similar" if np.isfinite(pct) else which.upper())
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        ax.set_zlabel("z (mm)")
        ax.legend(loc="upper left", fontsize=7)
    if title:
        fig.suptitle(title)
    return fig


def mean_sd_figure(curves_by_condition: dict[str, np.ndarray], title: str = ""):
    """Mean +- SD of each condition's normalised curves (metres in, millimetres shown)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, curves in curves_by_condition.items():
        c = np.asarray(curves) * 1000
        x = np.linspace(0, 100, c.shape[1])
        mean = c.mean(axis=0)
        sd = c.std(axis=0, ddof=1) if len(c) > 1 else np.zeros_like(mean)
        ax.plot(x, mean, label=f"{name} (n={len(c)})")
        ax.fill_between(x, mean - sd, mean + sd, alpha=0.25)
    ax.set_xlabel("gait cycle (%)")
    ax.set_ylabel("toe clearance (mm)")
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    return fig


def ks_map_figure(h_by_comparison: dict[str, np.ndarray], title: str = ""):
    """One row per comparison: h at each normalised index (white 0 similar, black 1)."""
    plt = _pyplot()
    names = list(h_by_comparison)
    fig, ax = plt.subplots(figsize=(8, 0.5 + 0.45 * max(1, len(names))))
    if names:
        grid = np.vstack([np.asarray(h_by_comparison[n], dtype=float) for n in names])
        ax.imshow(grid, aspect="auto", cmap="Greys", vmin=0, vmax=1, interpolation="nearest",
                  extent=(0, 100, len(names) - 0.5, -0.5))
        ax.set_yticks(range(len(names)))
        ax.set_yticklabels(names, fontsize=8)
    ax.set_xlabel("gait cycle (%)  (black: h = 1, different)")
    if title:
        ax.set_title(title)
    return fig


def _table_html(rows: list[dict]) -> str:
    if not rows:
        return "<p>(none)</p>"
    cols = list(rows[0])

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return "" if v is None else str(v)

    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(fmt(r.get(c)))}</td>" for c in cols)
                   + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_report(title: str, sections: list[tuple[str, list]]) -> str:
    """sections: (heading, items); an item is str (paragraph), bytes (PNG) or list[dict] (table)."""
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
             "</title><style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
             "table{border-collapse:collapse;font-size:12px}td,th{border:1px solid #ccc;"
             "padding:2px 6px}img{max-width:100%}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for heading, items in sections:
        parts.append(f"<h2>{html.escape(heading)}</h2>")
        for item in items:
            if isinstance(item, bytes):
                data = base64.b64encode(item).decode("ascii")
                parts.append(f"<img alt='{html.escape(heading)}' src='data:image/png;base64,{data}'>")
            elif isinstance(item, list):
                parts.append(_table_html(item))
            else:
                parts.append(f"<p>{html.escape(str(item))}</p>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(directory, title: str, sections: list[tuple[str, list]]) -> Path:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "report.html"
    path.write_text(html_report(title, sections), encoding="utf-8")
    return path


@contextmanager
def staged_directory(target):
    """Yield a fresh staging folder next to `target`; on success move its files into `target`.

    A run that fails half-way leaves an existing report directory exactly as it was (the
    staging folder is removed); files in `target` that the run does not write are kept.
    """
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise ValueError(f"{target}: exists and is not a directory")
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    try:
        yield staging
        target.mkdir(exist_ok=True)
        for item in staging.iterdir():
            os.replace(item, target / item.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
