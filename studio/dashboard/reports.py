"""Session, progress and FCE reports: self-contained HTML (figures as inline PNG, no external
asset), the metrics as CSV, and the same figures and tables as a PDF (matplotlib's `PdfPages`:
the plotting library we already use, so no second renderer). Reports are patient data: folders
0700, files 0600 (`studio.private_files`); a report folder is written whole or left as it was.

    files = session_report("sessions/s1", "out/s1")      # report.html, metrics.csv, movements.csv, report.pdf
    html_text = session_report_html("sessions/s1")        # the page alone (the dashboard serves it);
                                                          #   also progress_report_html(table), fce_report_html(a)
    progress_report(progress(folders), "out/progress")   # trend figures + progress.csv
    fce = fce_assessment(crate_folders, sex="male", body_mass_kg=80, age_years=40)
    fce_report(fce, "out/fce")                            # PILE progression, consistency, demand level

FCE from crate-lift recordings (`fce_assessment`): each session of a `crate_transfer` goal is one
trial at the load its task rendered (the crate's mass after the difficulty level). A stage is the
sessions at one load; it asks for the lifts the task prescribes (the goal's `repetitions`, 4 in the
PILE template, summed over the stage's sessions) and counts as completed when they were all recorded
as transfers onto the destination level. An interrupted session (the patient or therapist stopping)
or a safety fault ends the test at its stage, like a failed lift. Stages run lightest first; the
first one not completed is the psychophysical endpoint (`studio.dashboard.fce.pile_progression` also
applies the safety endpoint, 55 % of body mass; heart rate is not recorded, so the aerobic endpoint
is not assessed). Sessions where anyone helped (not practice/unassisted mode, an assistance level
set, or more than 1 % of the handle force from a therapist or learnt model) are left out, named in
`excluded`: an FCE measures the patient's own capacity. Effort consistency is the CV of the peak
hand force of the repeated lifts of a stage (each lift: from the session's first movement to its
first recorded transfer), flagged above 15 %.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from studio.biomech.report import figure_png, html_report, staged_directory
from studio.dashboard import fce as fcelib
from studio.dashboard.progress import (METRICS, ProgressTable, SessionMetrics, bin_mean, rows_csv,
                                       session_metrics)
from studio.private_files import write_private_bytes, write_private_text

HELP_SHARE = 0.01  # an FCE trial with more of the force at the handle from a helper is not the patient's own
PLOT_RATE_HZ = 50.0  # plotted signals are averaged into 20 ms bins (a 10 min session: 30 000 points)


@dataclass(frozen=True)
class ReportFiles:
    folder: Path
    html: Path
    csv: Path
    pdf: Path | None
    extra: tuple[Path, ...] = ()


# ---------------------------------------------------------------------------------- session report

def _subplots(*grid, figsize, **kw):
    """A figure outside pyplot's global state (each report draws its own; threads need no lock)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*grid, **kw)


def _recording(folder):
    from studio.recording import open_session

    return open_session(folder)


def session_figures(metrics: SessionMetrics, recording=None) -> list[tuple[str, object]]:
    """(caption, matplotlib figure) of one session: goal progress, hand speed with the segmented
    movements, hand force, and the hand's path (`recording`: the folder already opened)."""
    rec = recording if recording is not None else _recording(metrics.folder)
    figures = []
    t, p = rec.signal("goal.progress")
    tb, pb = bin_mean(t, p, PLOT_RATE_HZ)
    fig, ax = _subplots(figsize=(8, 2.6))
    ax.plot(tb, 100 * pb[:, 0], color="tab:green")
    if metrics.completion_time_s is not None:
        ax.axvline(metrics.completion_time_s, color="k", ls="--", lw=0.8, label="goals done")
        ax.legend(fontsize=8, loc="lower right")
    ax.set(xlabel="time (s)", ylabel="goal progress (%)", ylim=(-2, 102))
    figures.append(("Goal progress (mean over the task's goals)", fig))

    t, x = rec.signal("patient.position")
    keep = np.all(np.isfinite(x), axis=1)
    tb, xb = bin_mean(t[keep], x[keep], PLOT_RATE_HZ)
    fig, ax = _subplots(figsize=(8, 2.6))
    if len(xb) > 2:
        ax.plot(tb, np.linalg.norm(np.gradient(xb, 1 / PLOT_RATE_HZ, axis=0), axis=1), color="tab:blue", lw=0.9)
    for k, m in enumerate(metrics.movements):
        ax.axvspan(m.start_s, m.end_s, color="tab:orange", alpha=0.2, label="movement" if k == 0 else None)
    if metrics.movements:
        ax.legend(fontsize=8, loc="upper right")
    ax.set(xlabel="time (s)", ylabel="hand speed (m/s)")
    figures.append((f"Hand speed, {len(metrics.movements)} movements segmented", fig))

    fig, ax = _subplots(figsize=(8, 2.6))
    for name, colour in (("hand.force", "tab:red"), ("assist.force", "tab:purple"), ("therapist.force", "tab:gray")):
        t, f = rec.signal(name)
        keep = np.all(np.isfinite(f), axis=1)
        if keep.any() and np.any(f[keep]):
            tb, fb = bin_mean(t[keep], np.linalg.norm(f[keep], axis=1)[:, None], PLOT_RATE_HZ)
            ax.plot(tb, fb[:, 0], color=colour, lw=0.9, label=f"|{name}|")
    ax.axhline(metrics.mean_force_n, color="tab:red", ls=":", lw=0.8, label="mean |hand.force|")
    ax.set(xlabel="time (s)", ylabel="force (N)")
    ax.legend(fontsize=8, loc="upper right")
    figures.append((f"Force at the handle: peak {metrics.peak_force_n:.1f} N, mean {metrics.mean_force_n:.1f} N", fig))

    fig, (top, side) = _subplots(1, 2, figsize=(8, 3.2))
    if len(xb):
        top.plot(xb[:, 0], xb[:, 1], lw=0.9)
        top.set_aspect("equal", adjustable="datalim")
        side.plot(tb, xb[:, 2], lw=0.9)
    top.set(xlabel="x (m)", ylabel="y (m)", title="from above (base frame)")
    side.set(xlabel="time (s)", ylabel="z (m)", title="height")
    fig.tight_layout()
    figures.append(("The hand's path", fig))
    return figures


def _summary_rows(metrics: SessionMetrics) -> list[dict]:
    rows = []
    for key, label, unit, _ in METRICS:
        value = getattr(metrics, key)
        rows.append({"metric": label, "value": "n/a" if value is None else value, "unit": unit})
    return rows


def _session_sections(metrics: SessionMetrics) -> list[tuple[str, list]]:
    goals = [{"goal": gid, **g} for gid, g in metrics.goals.items()]
    about = (f"Task {metrics.task} ({metrics.difficulty or 'default level'}), mode {metrics.mode}, "
             f"{metrics.duration_s:.1f} s, recording {metrics.status}. Started {metrics.started_at}."
             + (f" Patient {metrics.patient}." if metrics.patient else ""))
    faults = [f"Faults: {', '.join(metrics.faults)}"] if metrics.faults else []
    return [("Session", [about, *faults]), ("Metrics", [_summary_rows(metrics)]), ("Goals", [goals]),
            ("Movements", ["Movements are cut where the hand speed stays above 5 % of the session's peak "
                           "(at least 0.02 m/s); SPARC, path-length ratio and movement time are per movement, "
                           "the metrics above their median.", [asdict(m) for m in metrics.movements]])]


def _render(title: str, sections: list, figures, pdf_rows: list[dict], pdf: bool) -> tuple[str, bytes | None]:
    """The HTML page (sections, then the figures inline) and, if asked, the PDF; closes the figures."""
    pdf_bytes = _pdf(title, pdf_rows, [f for _, f in figures]) if pdf else None
    page = html_report(title, sections + [(caption, [figure_png(fig)]) for caption, fig in figures])
    return page, pdf_bytes


def _write(out_dir, page: str, data: dict[str, str], pdf_bytes: bytes | None) -> ReportFiles:
    """report.html, the data files (the first is the report's CSV) and report.pdf, all or nothing."""
    with staged_directory(out_dir) as stage:
        write_private_text(stage / "report.html", page)
        for name, text in data.items():
            write_private_text(stage / name, text)
        if pdf_bytes is not None:
            write_private_bytes(stage / "report.pdf", pdf_bytes)
    out, names = Path(out_dir), list(data)
    return ReportFiles(out, out / "report.html", out / names[0], out / "report.pdf" if pdf_bytes is not None else None,
                       tuple(out / n for n in names[1:]))


def _session(folder_or_metrics, pdf: bool) -> tuple[SessionMetrics, str, bytes | None]:
    metrics = folder_or_metrics if isinstance(folder_or_metrics, SessionMetrics) else None
    rec = _recording(metrics.folder if metrics else folder_or_metrics)  # read once for metrics and figures
    if metrics is None:
        metrics = session_metrics(folder_or_metrics, recording=rec)
    page, pdf_bytes = _render(f"Session report: {metrics.task}", _session_sections(metrics),
                              session_figures(metrics, rec), _summary_rows(metrics), pdf)
    return metrics, page, pdf_bytes


def session_report_html(folder_or_metrics) -> str:
    """The session report page (self-contained HTML), for the dashboard to serve."""
    return _session(folder_or_metrics, pdf=False)[1]


def session_report(folder_or_metrics, out_dir, pdf: bool = True) -> ReportFiles:
    """report.html, metrics.csv (one row), movements.csv and (pdf) report.pdf in `out_dir`."""
    metrics, page, pdf_bytes = _session(folder_or_metrics, pdf)
    return _write(out_dir, page, {"metrics.csv": rows_csv([metrics.row()]),
                                  "movements.csv": rows_csv([asdict(m) for m in metrics.movements])}, pdf_bytes)


def _pdf(title: str, rows: list[dict], figures) -> bytes:
    """A table page, then one page a figure (matplotlib PdfPages)."""
    import io

    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.figure import Figure

    buffer = io.BytesIO()
    with PdfPages(buffer, metadata={"Title": title, "Creator": "rehab-studio"}) as pages:
        fig = Figure(figsize=(8.27, 11.69))  # A4 portrait
        fig.text(0.08, 0.95, title, fontsize=14, weight="bold")
        lines = [" | ".join(_cell(v) for v in row.values()) for row in rows]
        if rows:
            lines.insert(0, " | ".join(rows[0]))
        for i, line in enumerate(lines[:60]):
            fig.text(0.08, 0.91 - 0.014 * i, line, fontsize=7, family="monospace")
        pages.savefig(fig)
        for fig in figures:
            pages.savefig(fig, bbox_inches="tight")
    return buffer.getvalue()


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return "" if value is None else str(value)


# ---------------------------------------------------------------------------------- progress report

def progress_figures(table: ProgressTable) -> list[tuple[str, object]]:
    """One figure per (patient, task): each metric against the session number."""
    out = []
    for (patient, task), sessions in table.groups().items():
        n = len(METRICS)
        fig, axes = _subplots(math.ceil(n / 2), 2, figsize=(9, 1.9 * math.ceil(n / 2)), sharex=True)
        index = np.arange(1, len(sessions) + 1)
        for ax, (key, label, unit, _) in zip(axes.ravel(), METRICS):
            values = np.array([np.nan if getattr(m, key) is None else getattr(m, key) for m in sessions], float)
            ax.plot(index, values, "o-", ms=3)
            ax.set_title(label + (f" ({unit})" if unit else ""), fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in axes.ravel()[n:]:
            ax.set_visible(False)
        from matplotlib.ticker import MaxNLocator

        for ax in axes[-1]:
            ax.set_xlabel("session", fontsize=8)
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        fig.tight_layout()
        out.append((f"{task} - patient {patient or 'unnamed'}", fig))
    return out


def _trend_rows(table: ProgressTable) -> list[dict]:
    rows = []
    for (patient, task), trends in table.trends().items():
        for key, tr in trends.items():
            rows.append({"patient": patient, "task": task, "metric": key, "sessions": tr.n, "first": tr.first,
                         "last": tr.last, "slope_per_session": tr.slope_per_session,
                         "improving": "" if tr.improving is None else tr.improving})
    return rows


def _progress(table: ProgressTable, pdf: bool) -> tuple[list[dict], str, bytes | None]:
    trends = _trend_rows(table)
    sections = [("Sessions", [table.rows()]), ("Trends", ["Slope: least squares against the session number; "
                                                          "improving: moved the better way.", trends])]
    return (trends, *_render("Progress across sessions", sections, progress_figures(table), trends, pdf))


def progress_report_html(table: ProgressTable) -> str:
    """The progress page (self-contained HTML), for the dashboard to serve."""
    return _progress(table, pdf=False)[1]


def progress_report(table: ProgressTable, out_dir, pdf: bool = True) -> ReportFiles:
    """report.html (trend figures and tables), progress.csv (one row a session), trends.csv, report.pdf."""
    trends, page, pdf_bytes = _progress(table, pdf)
    return _write(out_dir, page, {"progress.csv": table.csv_text(), "trends.csv": rows_csv(trends)}, pdf_bytes)


# ---------------------------------------------------------------------------------- FCE

class FceError(ValueError):
    """Recordings that cannot make an FCE (names the folder and the rule)."""


@dataclass(frozen=True)
class LiftTrial:
    folder: str
    load_kg: float
    lifts_required: int
    lifts_completed: int
    status: str
    faults: tuple[str, ...]
    lift_peak_force_n: float | None  # the peak hand force of the lift (`_lift_peak_force`)
    lift_range_m: tuple[float, float]  # the from and to levels' heights (base frame)
    helped: bool = False  # a therapist or a learnt model assisted (not in practice/unassisted, or help measured)


@dataclass(frozen=True)
class StageResult:
    load_kg: float
    trials: tuple[LiftTrial, ...]
    lifts_required: int
    lifts_completed: int
    completed: bool
    consistency: fcelib.Consistency | None  # None with fewer than 2 lifts measured


@dataclass(frozen=True)
class FceAssessment:
    stages: tuple[StageResult, ...]
    pile: fcelib.PileResult
    sex: str
    body_mass_kg: float
    age_years: float
    consistency_flagged: bool
    excluded: tuple[tuple[str, str], ...] = ()  # (folder, why) sessions left out

    def rows(self) -> list[dict]:
        return [{"stage": i + 1, "load_kg": s.load_kg, "sessions": len(s.trials), "lifts_required": s.lifts_required,
                 "lifts_completed": s.lifts_completed, "completed": s.completed,
                 "lift_peak_forces_n": " ".join(f"{t.lift_peak_force_n:.2f}" for t in s.trials
                                                if t.lift_peak_force_n is not None),
                 "cv_percent": s.consistency.cv_percent if s.consistency else None,
                 "cv_flagged": s.consistency.flagged if s.consistency else None}
                for i, s in enumerate(self.stages)]

    def to_json(self) -> dict:
        return {"pile": self.pile.to_json(), "sex": self.sex, "body_mass_kg": self.body_mass_kg,
                "age_years": self.age_years, "consistency_flagged": self.consistency_flagged, "stages": self.rows(),
                "excluded": [list(x) for x in self.excluded],
                "pile_loads_kg": fcelib.pile_loads(self.sex, len(self.stages))}


def lift_trial(folder) -> LiftTrial:
    """One crate-lift session as an FCE trial (see the module's notes)."""
    from tasks.document import Task

    rec = _recording(folder)
    goal = next((g for g in (rec.task or {}).get("goals", []) if g.get("type") == "crate_transfer"), None)
    if goal is None:
        raise FceError(f"{folder}: task: has no crate_transfer goal (an FCE needs crate-lift sessions)")
    task = Task.from_json(rec.task)
    resolved = task.resolved
    load = float(resolved.objects[goal["object"]].params["mass_kg"])
    metrics = session_metrics(folder, recording=rec)
    score = metrics.goals.get(goal["id"], {})
    lifts = int(score.get("transfers", round(float(score.get("progress", 0.0)) * goal["repetitions"])))
    peak = _lift_peak_force(rec, goal["id"], metrics)
    heights = (float(resolved.level_height(goal["from_level"])), float(resolved.level_height(goal["to_level"])))
    helped = (metrics.mode not in ("practice", "unassisted") or metrics.assistance_setting > 0
              or metrics.assistance_share > HELP_SHARE)
    return LiftTrial(str(folder), load, int(goal["repetitions"]), lifts, metrics.status, metrics.faults, peak, heights,
                     helped)


def _lift_peak_force(rec, goal_id: str, metrics: SessionMetrics) -> float | None:
    """Peak |hand.force| from the first movement to the first recorded transfer (the whole
    session after the first movement if none): the effort of the lift."""
    if not metrics.movements:
        return None
    start = metrics.movements[0].start_s
    ends = [e.t for e in rec.events("goal_progress") if e.payload.get("goal") == goal_id
            and float(e.payload.get("progress", 0)) > 0]
    t, f = rec.signal("hand.force")
    window = (t >= start) & (t <= (ends[0] if ends else t[-1]))
    magnitude = np.linalg.norm(f[window], axis=1)
    magnitude = magnitude[np.isfinite(magnitude)]
    return float(magnitude.max()) if len(magnitude) else None


def fce_assessment(folders, sex: str, body_mass_kg: float, age_years: float) -> FceAssessment:
    """The PILE-style progression, effort consistency and physical demand level of crate-lift sessions."""
    folders = list(folders)
    if sex not in fcelib.PILE_INCREMENT_KG:
        raise FceError(f"sex: must be one of {', '.join(sorted(fcelib.PILE_INCREMENT_KG))} (sets the PILE load "
                       f"increment), got {sex!r}")
    if not folders:
        raise FceError("SESSION: give at least one crate-lift session folder")
    trials, excluded = [], []
    for folder in folders:
        trial = lift_trial(folder)
        if trial.helped:
            excluded.append((str(folder), "helped (a therapist or a learnt model assisted): not the patient's own capacity"))
        else:
            trials.append(trial)
    if not trials:
        raise FceError("SESSION: every crate-lift session was assisted; an FCE needs the patient lifting alone "
                       "(practice or unassisted mode)")
    by_load: dict[float, list[LiftTrial]] = {}
    for trial in trials:
        by_load.setdefault(round(trial.load_kg, 6), []).append(trial)
    stages = []
    for load in sorted(by_load):
        group = by_load[load]
        required, done = sum(t.lifts_required for t in group), sum(min(t.lifts_completed, t.lifts_required) for t in group)
        peaks = [t.lift_peak_force_n for t in group if t.lift_peak_force_n is not None]
        consistency = fcelib.effort_consistency(peaks) if len(peaks) >= 2 and np.mean(peaks) > 0 else None
        stages.append(StageResult(load, tuple(group), required, done, _clean(group) and done >= required, consistency))
    # A stage's lifts may span several sessions: pile_progression sees each stage as one unit of
    # work, all its lifts done or not (lifts_per_stage=1); a stop or a fault ends the test there.
    lift_stages = [fcelib.LiftStage(s.load_kg, int(s.lifts_completed >= s.lifts_required),
                                    stopped_by_patient=not _clean(s.trials)) for s in stages]
    pile = fcelib.pile_progression(lift_stages, body_mass_kg, age_years, lifts_per_stage=1)
    return FceAssessment(tuple(stages), pile, sex, float(body_mass_kg), float(age_years),
                         any(s.consistency is not None and s.consistency.flagged for s in stages), tuple(excluded))


def _clean(trials) -> bool:
    """No early stop and no safety fault: either ends the test at that stage (psychophysical endpoint)."""
    return all(t.status == "completed" and not t.faults for t in trials)


def fce_figures(assessment: FceAssessment) -> list[tuple[str, object]]:
    fig, ax = _subplots(figsize=(8, 3))
    loads = [s.load_kg for s in assessment.stages]
    colours = ["tab:green" if s.completed else "tab:red" for s in assessment.stages]
    ax.bar(range(1, len(loads) + 1), loads, color=colours)
    for level, limit in fcelib.DEMAND_LEVELS[:-1]:
        ax.axhline(limit, color="0.6", ls=":", lw=0.8)
        ax.text(len(loads) + 0.45, limit, f"{level} <= {limit:.1f} kg", fontsize=7, va="bottom", ha="right", color="0.4")
    ax.axhline(fcelib.SAFETY_FRACTION_OF_BODY_MASS * assessment.body_mass_kg, color="tab:red", ls="--", lw=0.8,
               label="safety endpoint (55 % body mass)")
    ax.set(xlabel="stage", ylabel="load (kg)", xticks=range(1, len(loads) + 1))
    ax.legend(fontsize=8, loc="upper left")
    out = [("Lift progression floor to table: green completed, red not", fig)]
    fig, ax = _subplots(figsize=(8, 3))
    for i, s in enumerate(assessment.stages):
        peaks = [t.lift_peak_force_n for t in s.trials if t.lift_peak_force_n is not None]
        ax.plot([i + 1] * len(peaks), peaks, "o", color="tab:blue")
    ax.set(xlabel="stage", ylabel="peak hand force of a lift (N)", xticks=range(1, len(loads) + 1))
    out.append(("Repeated lifts per stage (effort consistency: CV of these peaks)", fig))
    return out


def _fce_sections(assessment: FceAssessment) -> list[tuple[str, list]]:
    pile = assessment.pile
    low, high = assessment.stages[0].trials[0].lift_range_m
    summary = [
        f"Lift from {low:.2f} m to {high:.2f} m above the robot's base level (the task's levels; PILE lumbar lift: "
        f"floor to {fcelib.PILE_LIFT_RANGE_M[1]:.2f} m).",
        f"Heaviest safe lift: {pile.heaviest_safe_lift_kg:.2f} kg; physical demand level: {pile.demand_level} (DOT).",
        f"Endpoint: {pile.endpoint or 'none (every stage completed)'}"
        + (f" at stage {pile.endpoint_stage + 1}" if pile.endpoint_stage is not None else "") + ".",
        "Effort consistency: " + ("FLAGGED, a stage's CV is above 15 %" if assessment.consistency_flagged
                                  else "no stage above 15 % CV (or fewer than 2 lifts a stage)") + ".",
        f"Patient: {assessment.sex}, {assessment.body_mass_kg:g} kg, {assessment.age_years:g} years. Heart rate "
        "not recorded: the aerobic endpoint was not assessed.",
        "A stage is the sessions at one load; completed when every lift its task prescribes was recorded onto the "
        "destination level with no safety fault and no early stop.",
    ] + [f"Left out: {folder}: {why}." for folder, why in assessment.excluded]
    return [("Result", summary), ("Stages", [assessment.rows()])]


def fce_report_html(assessment: FceAssessment) -> str:
    """The FCE page (self-contained HTML), for the dashboard to serve."""
    return _render("FCE: progressive lift", _fce_sections(assessment), fce_figures(assessment), [], False)[0]


def fce_report(assessment: FceAssessment, out_dir, pdf: bool = True) -> ReportFiles:
    """report.html, fce.csv (one row a stage), fce.json and report.pdf of an FCE assessment."""
    import json

    page, pdf_bytes = _render("FCE: progressive lift", _fce_sections(assessment), fce_figures(assessment),
                              assessment.rows(), pdf)
    return _write(out_dir, page, {"fce.csv": rows_csv(assessment.rows()),
                                  "fce.json": json.dumps(assessment.to_json(), indent=2, allow_nan=False) + "\n"},
                  pdf_bytes)
