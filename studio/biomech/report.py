"""Figures (matplotlib, Agg) and a self-contained HTML report with embedded PNGs; every figure is
also written as SVG beside its PNG (`write_figure`) for reuse.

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

from studio.biomech.verdict import DISPLACEMENT_SHORT
from studio.private_files import make_private_folder, write_private_bytes, write_private_text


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


def figure_svg(fig) -> bytes:
    """The figure as SVG with no date and fixed element ids: the same figure gives the same bytes."""
    import matplotlib

    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "rehab-studio"}):
        fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    return buf.getvalue()


def write_figure(directory, stem: str, fig) -> bytes:
    """STEM.svg and STEM.png in `directory` (private files); returns the PNG for the HTML report."""
    directory = Path(directory)
    write_private_bytes(directory / f"{stem}.svg", figure_svg(fig))
    png = figure_png(fig)
    write_private_bytes(directory / f"{stem}.png", png)
    return png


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
        everything = np.vstack([pts, others])
        box = np.ones(3)
        if len(everything):  # near-true proportions, but a thin axis keeps readable ticks
            extent = np.ptp(everything, axis=0)
            box = np.maximum(extent, 0.45 * max(extent.max(), 25.0))
            ax.set_box_aspect(box)
        from matplotlib.ticker import MaxNLocator

        # a thin axis gets two ticks, so its labels don't run into each other or the next axis
        for axis, share in zip((ax.xaxis, ax.yaxis, ax.zaxis), box / box.max()):
            axis.set_major_locator(MaxNLocator(1 if share < 0.5 else 4))
            axis.set_tick_params(labelsize=8)
        pct = analysis.percent_similar(which)
        name = DISPLACEMENT_SHORT[which]
        ax.set_title(f"{name}: {pct:.2f} % of {len(measurable)} measurable similar"
                     if np.isfinite(pct) else f"{name}: no measurable cluster", fontsize=10)
        for axis, label in zip("xyz", ("x (mm)", "y (mm)", "z (mm)")):
            getattr(ax, f"set_{axis}label")(label, labelpad=10, fontsize=9)
        ax.legend(loc="upper left", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def mean_sd_figure(curves_by_condition: dict[str, np.ndarray], title: str = ""):
    """Mean +- SD of each condition's normalised curves (metres in, millimetres shown)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    from studio.biomech.gait import mean_sd

    for name, curves in curves_by_condition.items():
        summary = mean_sd(np.asarray(curves) * 1000)
        x = np.linspace(0, 100, len(summary.mean))
        line, = ax.plot(x, summary.mean, label=f"{name}: mean ({summary.n_cycles} cycles)")
        ax.fill_between(x, summary.mean - summary.sd, summary.mean + summary.sd, alpha=0.25,
                        color=line.get_color(), label=f"{name}: +- 1 SD")
    ax.set_xlim(0, 100)
    ax.set_xlabel("gait cycle (%)")
    ax.set_ylabel("toe clearance (mm)")
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def ks_map_figure(h_by_comparison: dict[str, np.ndarray], title: str = ""):
    """One row per comparison: h at each normalised index (white 0 similar, black 1)."""
    plt = _pyplot()
    names = list(h_by_comparison)
    fig, ax = plt.subplots(figsize=(9, 1.2 + 0.45 * max(1, len(names))))
    if names:
        grid = np.vstack([np.asarray(h_by_comparison[n], dtype=float) for n in names])
        ax.imshow(grid, aspect="auto", cmap="Greys", vmin=0, vmax=1, interpolation="nearest",
                  extent=(0, 100, len(names) - 0.5, -0.5))
        ax.set_yticks(range(len(names)))
        ax.set_yticklabels(names, fontsize=8)
    from matplotlib.patches import Patch

    ax.set_xlabel("gait cycle (%)")
    ax.legend(handles=[Patch(facecolor="white", edgecolor="k", label="h = 0 (similar)"),
                       Patch(facecolor="black", edgecolor="k", label="h = 1 (different)")],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    return fig


def _table_html(rows: list[dict]) -> str:
    if not rows:
        return "<p>(none)</p>"
    cols = [c for c in rows[0] if any(r.get(c) is not None for r in rows)]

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
    """report.html in `directory` (created if missing), private like every patient-data file."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    return write_private_text(directory / "report.html", html_report(title, sections))


@contextmanager
def staged_directory(target):
    """Yield a fresh staging folder next to `target`; on success move its files into `target`.

    A run that fails half-way leaves an existing report directory exactly as it was (the
    staging folder is removed); files in `target` that the run does not write are kept.
    """
    target = Path(target)
    if target.exists() and not target.is_dir():
        raise ValueError(f"{target}: exists and is not a directory")
    if not target.parent.is_dir():
        raise ValueError(f"{target}: the folder {target.parent} does not exist")
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
    try:
        yield staging
        make_private_folder(target)
        for item in staging.iterdir():
            os.replace(item, target / item.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
