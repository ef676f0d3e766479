"""A patient's progress across sessions, computed from the session recordings alone.

    m = session_metrics("sessions/s1")         # SessionMetrics of one recorded session
    table = progress(["sessions/s1", "sessions/s2"], patients={"sessions/s1": "P-7", ...})
    table.trends()                             # {(patient, task): {metric: Trend}}
    table.write_csv("progress.csv")            # one row a session (0600: patient data)
    patient_progress(store, principal, patient_id)   # the same from the clinic's sessions index (audited)

What is measured (signal names of `studio.session.record`; base frame, SI):

- goal completion: each goal's last recorded progress (the `end` event, else the last
  `goal_progress` event), their mean, and the time the last goal was first reported done.
- movements: the hand path `patient.position`, averaged into 10 ms bins (100 Hz: SPARC's band ends
  at 10 Hz, and the bins keep the sensor's jitter out of the differentiated speed), is cut into
  movements where the speed stays above `max(5 % of the session's peak speed, 0.02 m/s)`; pauses
  shorter than 0.1 s are bridged, and a movement must last 0.25 s and cover 3 cm start to end.
  Per movement: SPARC (`studio.biomech.movement.sparc`, Balasubramanian et al. 2015), path-length
  ratio, movement time and the peak hand force; the session's figure is the median over its
  movements (robust to one odd stroke).
- range of motion: per-axis extent of the hand over the session; the trend uses the diagonal of
  that box (m).
- force: peak and mean of |hand.force| (the processed hand force at the sensor, what a real
  patient gives) over the session.
- assistance: `assistance_setting`, the time-weighted mean of the assistance level in effect (the
  learnt behaviour's share the therapist set, 0..1, while in assist mode; 0 in the other modes),
  from the `mode` and `command` events the dashboard records; and
  `assistance_share`, the measured share of the help in the force at the handle:
  mean(|assist.force| + |therapist.force|) / mean(|assist.force| + |therapist.force| + |patient|),
  with the patient's own force where the virtual patient recorded it, else the hand force.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from studio.biomech import movement as mv

ANALYSIS_RATE_HZ = 100.0
SPEED_FRACTION = 0.05
SPEED_FLOOR_M_PER_S = 0.02
BRIDGE_S = 0.1
MIN_DURATION_S = 0.25
MIN_CHORD_M = 0.03

# (key, label, unit, better): better +1 when a rise is an improvement, -1 when a fall is, 0 neither
METRICS = (
    ("goal_completion", "Goal completion", "", +1),
    ("completion_time_s", "Time to complete the goals", "s", -1),
    ("sparc", "Smoothness (SPARC)", "", +1),
    ("path_length_ratio", "Path-length ratio", "", -1),
    ("movement_time_s", "Movement time", "s", -1),
    ("range_of_motion_m", "Range of motion (box diagonal)", "m", +1),
    ("peak_force_n", "Peak hand force", "N", 0),
    ("mean_force_n", "Mean hand force", "N", 0),
    ("assistance_share", "Assistance (share of the force)", "", -1),
    ("assistance_setting", "Assistance level set", "", -1),
)
METRIC_KEYS = tuple(m[0] for m in METRICS)


class ProgressError(ValueError):
    """A recording that cannot be measured (names the folder and the problem)."""


@dataclass(frozen=True)
class Movement:
    """One segmented movement (a reach or stroke) of a session."""

    start_s: float
    end_s: float
    sparc: float
    path_length_ratio: float
    movement_time_s: float
    peak_speed_m_per_s: float
    peak_force_n: float
    rise_m: float  # end height minus start height (> 0: a lift)


@dataclass(frozen=True)
class SessionMetrics:
    folder: str
    task: str
    task_hash: str | None
    patient: str | None
    started_at: str
    mode: str
    status: str
    difficulty: str | None
    duration_s: float
    goals: dict  # goal id -> {"progress", "done", "done_at_s", plus the tracker's details}
    goal_completion: float
    completed: bool
    completion_time_s: float | None
    movements: tuple[Movement, ...]
    sparc: float | None
    path_length_ratio: float | None
    movement_time_s: float | None
    range_of_motion_xyz_m: tuple[float, float, float]
    range_of_motion_m: float
    peak_force_n: float
    mean_force_n: float
    assistance_share: float
    assistance_setting: float
    faults: tuple[str, ...] = field(default=())

    def row(self) -> dict:
        """The flat CSV row: identification, then every metric of `METRICS`."""
        out = {"patient": self.patient or "", "task": self.task, "started_at": self.started_at, "mode": self.mode,
               "status": self.status, "difficulty": self.difficulty or "", "duration_s": self.duration_s,
               "movements": len(self.movements), "completed": self.completed}
        out.update({key: getattr(self, key) for key in METRIC_KEYS})
        out["folder"] = self.folder
        return out

    def to_json(self) -> dict:
        d = asdict(self)
        d["movements"] = [asdict(m) for m in self.movements]
        return json_safe(d)


def json_safe(value):
    """JSON-safe: NaN and inf become None."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# ---------------------------------------------------------------------------------- one session

def session_metrics(folder, patient: str | None = None, recording=None) -> SessionMetrics:
    """Everything `METRICS` lists for one recorded session folder (`recording`: the folder already
    opened with `studio.recording.open_session`, to read its signals once)."""
    from studio.recording import SessionError, open_session

    try:
        rec = recording if recording is not None else open_session(folder)
        t, hand = rec.signal("patient.position")
        _, force = rec.signal("hand.force")
    except SessionError as exc:
        raise ProgressError(str(exc)) from None
    keep = np.all(np.isfinite(hand), axis=1)
    if keep.sum() < 2:
        raise ProgressError(f"{folder}: patient.position: fewer than 2 finite samples recorded")
    t, hand, force = t[keep], hand[keep], np.nan_to_num(force[keep])  # a lost force sample reads as 0
    goals, done_at = goal_results(rec)
    completion = float(np.mean([g["progress"] for g in goals.values()])) if goals else 0.0
    completed = bool(goals) and all(g["done"] for g in goals.values())
    tb, xb = bin_mean(t, hand, ANALYSIS_RATE_HZ)
    _, fb = bin_mean(t, force, ANALYSIS_RATE_HZ)
    moves = tuple(_measure(tb, xb, fb, a, b) for a, b in segment_movements(xb, ANALYSIS_RATE_HZ))
    extent = mv.range_of_motion(hand)
    magnitude = np.linalg.norm(force, axis=1)
    task = rec.task or {}
    return SessionMetrics(
        folder=str(folder), task=str(task.get("metadata", {}).get("name") or "unnamed task"),
        task_hash=rec.metadata.get("task_hash"), patient=patient if patient is not None else _patient(rec),
        started_at=str(rec.metadata.get("started_at", "")), mode=_first_mode(rec), status=rec.status,
        difficulty=_difficulty(rec), duration_s=float(t[-1] - t[0]),
        goals=goals, goal_completion=completion, completed=completed,
        completion_time_s=max(done_at.values()) if completed and done_at else None, movements=moves,
        sparc=_median([m.sparc for m in moves]), path_length_ratio=_median([m.path_length_ratio for m in moves]),
        movement_time_s=_median([m.movement_time_s for m in moves]),
        range_of_motion_xyz_m=tuple(float(e) for e in extent), range_of_motion_m=float(np.linalg.norm(extent)),
        peak_force_n=float(magnitude.max()), mean_force_n=float(magnitude.mean()),
        assistance_share=assistance_share(rec), assistance_setting=assistance_setting(rec, float(t[-1])),
        faults=tuple(str(e.payload.get("reason", "")) for e in rec.events("fault")))


def _patient(rec) -> str | None:
    for where in (rec.metadata, rec.metadata.get("parameters") or {}):
        for key in ("patient", "patient_id"):
            if where.get(key) not in (None, ""):
                return str(where[key])
    return None


def _difficulty(rec) -> str | None:
    """The task's active difficulty level as recorded, else the one the dashboard started it at."""
    level = ((rec.task or {}).get("difficulty") or {}).get("active")
    return level or (rec.metadata.get("parameters") or {}).get("difficulty")


def _first_mode(rec) -> str:
    modes = rec.events("mode")
    if modes:
        return str(modes[0].payload.get("mode", ""))
    return str((rec.metadata.get("parameters") or {}).get("mode", ""))


def _median(values) -> float | None:
    return float(np.median(values)) if len(values) else None


def goal_results(rec) -> tuple[dict, dict]:
    """({goal id: final score as JSON}, {goal id: time first reported done}) from the events."""
    final, done_at = {}, {}
    for e in rec.events("goal_progress"):
        gid = e.payload.get("goal")
        final[gid] = {"progress": float(e.payload.get("progress", 0.0)), "done": bool(e.payload.get("done", False))}
        if final[gid]["done"] and gid not in done_at:
            done_at[gid] = float(e.t)
    end = rec.events("end")
    if end and isinstance(end[-1].payload.get("progress"), dict):
        for gid, score in end[-1].payload["progress"].items():
            final[gid] = {**score, "progress": float(score.get("progress", 0.0)), "done": bool(score.get("done"))}
            if final[gid]["done"] and gid not in done_at:
                done_at[gid] = float(end[-1].t)
    for gid in final:
        final[gid]["done_at_s"] = done_at.get(gid)
    return final, done_at


def progress_curve(rec) -> tuple[np.ndarray, np.ndarray]:
    """(t, mean goal progress) as recorded each tick (`goal.progress`)."""
    t, p = rec.signal("goal.progress")
    return t, p[:, 0]


def bin_mean(t: np.ndarray, values: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Average samples into bins of 1/rate_hz s (rows (N, D)); the bin's time is its centre."""
    values = np.asarray(values, float).reshape(len(t), -1)
    if len(t) < 2:
        return np.asarray(t, float), values
    index = np.floor((t - t[0]) * rate_hz + 1e-9).astype(int)
    n = int(index[-1]) + 1
    counts = np.bincount(index, minlength=n)
    sums = np.stack([np.bincount(index, values[:, j], minlength=n) for j in range(values.shape[1])], axis=1)
    keep = counts > 0
    return t[0] + (np.flatnonzero(keep) + 0.5) / rate_hz, sums[keep] / counts[keep, None]


def segment_movements(positions, rate_hz: float, fraction: float = SPEED_FRACTION,
                      floor_m_per_s: float = SPEED_FLOOR_M_PER_S, bridge_s: float = BRIDGE_S,
                      min_duration_s: float = MIN_DURATION_S, min_chord_m: float = MIN_CHORD_M) -> list[tuple[int, int]]:
    """Index ranges [a, b) of the movements in `positions` ((N, D), m, sampled at `rate_hz`)."""
    x = np.asarray(positions, float)
    if len(x) < 3:
        return []
    v = mv.speed(x, rate_hz)
    moving = v >= max(fraction * v.max(), floor_m_per_s)
    edges = np.diff(np.concatenate([[0], moving.astype(int), [0]]))
    runs = list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and (a - merged[-1][1]) / rate_hz < bridge_s:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged
            if (b - a) / rate_hz >= min_duration_s and np.linalg.norm(x[b - 1] - x[a]) >= min_chord_m]


def _measure(t, x, f, a: int, b: int) -> Movement:
    seg = x[a:b]
    speed = mv.speed(seg, ANALYSIS_RATE_HZ)
    return Movement(start_s=float(t[a]), end_s=float(t[b - 1]), sparc=mv.sparc(speed, ANALYSIS_RATE_HZ),
                    path_length_ratio=mv.path_length_ratio(seg), movement_time_s=mv.movement_time(seg, ANALYSIS_RATE_HZ),
                    peak_speed_m_per_s=float(speed.max()),
                    peak_force_n=float(np.linalg.norm(f[a:b], axis=1).max()),
                    rise_m=float(seg[-1, 2] - seg[0, 2]) if seg.shape[1] >= 3 else 0.0)


def _magnitude(rec, name: str) -> np.ndarray | None:
    if name not in rec.names:
        return None
    _, values = rec.signal(name)
    return np.linalg.norm(np.nan_to_num(values), axis=1) if len(values) else None


def assistance_share(rec) -> float:
    """mean(|assist| + |therapist|) / mean(|assist| + |therapist| + |patient|), 0 when nobody pushed."""
    n = len(rec.time)
    helper = sum((m for m in (_magnitude(rec, "assist.force"), _magnitude(rec, "therapist.force")) if m is not None),
                 np.zeros(n))
    own = _magnitude(rec, "patient.force")
    if own is None or not np.any(own):  # a real patient: the virtual one's force is NaN (read as 0)
        own = _magnitude(rec, "hand.force")
        own = np.zeros(n) if own is None else own
    total = float(np.mean(helper + own))
    return float(np.mean(helper)) / total if total > 0 else 0.0


def assistance_setting(rec, end_s: float) -> float:
    """Time-weighted mean of the assistance level in effect: the learnt behaviour's share the
    therapist set (1 when a session starts in assist, changed by `command` {kind: assistance,
    value} events without an error, or `assistance` {level} events), and 0 whenever the mode is
    not assist."""
    mode, level = None, None
    changes: list[tuple[float, float]] = []
    for e in rec.events():
        p = e.payload
        if e.kind == "mode":
            mode = p.get("mode", mode)
        elif e.kind == "command" and "error" not in p and p.get("kind") in ("mode", "assistance"):
            if p["kind"] == "mode":
                mode = p.get("value", mode)
            elif isinstance(p.get("value"), (int, float)):
                level = float(p["value"])
        elif e.kind == "assistance" and isinstance(p.get("level"), (int, float)):
            level = float(p["level"])
        else:
            continue
        if level is None:
            level = 1.0 if mode == "assist" else 0.0
        changes.append((float(e.t), level if mode == "assist" else 0.0))
    if not changes:
        return 0.0
    times = [c[0] for c in changes] + [max(end_s, changes[-1][0])]
    span = times[-1] - times[0]
    if span <= 0:
        return changes[-1][1]
    return float(sum(value * (times[i + 1] - times[i]) for i, (_, value) in enumerate(changes)) / span)


# ---------------------------------------------------------------------------------- across sessions

@dataclass(frozen=True)
class Trend:
    """A metric over a patient's sessions of one task: least-squares slope per session, first and
    last values, and whether it moved the better way (None for metrics with no better direction or
    fewer than 2 sessions measured)."""

    metric: str
    n: int
    first: float | None
    last: float | None
    slope_per_session: float | None
    improving: bool | None


@dataclass
class ProgressTable:
    sessions: list[SessionMetrics]
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (folder, why) left out

    def groups(self) -> dict[tuple[str, str], list[SessionMetrics]]:
        """(patient, task) -> its sessions, oldest first."""
        out: dict[tuple[str, str], list[SessionMetrics]] = {}
        for m in sorted(self.sessions, key=lambda m: (m.patient or "", m.task, m.started_at)):
            out.setdefault((m.patient or "", m.task), []).append(m)
        return out

    def series(self, patient: str, task: str, metric: str) -> list[float | None]:
        if metric not in METRIC_KEYS:
            raise ValueError(f"metric: must be one of {', '.join(METRIC_KEYS)}, got {metric!r}")
        return [getattr(m, metric) for m in self.groups().get((patient, task), [])]

    def trends(self) -> dict[tuple[str, str], dict[str, Trend]]:
        return {key: {metric: trend([getattr(m, metric) for m in ms], metric) for metric in METRIC_KEYS}
                for key, ms in self.groups().items()}

    def rows(self) -> list[dict]:
        return [m.row() for ms in self.groups().values() for m in ms]

    def csv_text(self) -> str:
        return rows_csv(self.rows())

    def write_csv(self, path) -> Path:
        from studio.private_files import write_private_text

        return write_private_text(path, self.csv_text())

    def to_json(self) -> dict:
        return {"sessions": [m.to_json() for m in self.sessions], "skipped": [list(x) for x in self.skipped],
                "trends": [{"patient": p, "task": t, "metrics": {k: json_safe(asdict(v)) for k, v in tr.items()}}
                           for (p, t), tr in self.trends().items()]}


def trend(values, metric: str) -> Trend:
    """Least-squares line through the measured values against the session index."""
    better = dict((m[0], m[3]) for m in METRICS)[metric]
    points = [(i, float(v)) for i, v in enumerate(values) if v is not None and math.isfinite(float(v))]
    if not points:
        return Trend(metric, 0, None, None, None, None)
    if len(points) < 2:
        return Trend(metric, 1, points[0][1], points[0][1], None, None)
    i, y = np.array(points).T
    slope = float(np.polyfit(i, y, 1)[0])
    return Trend(metric, len(points), float(y[0]), float(y[-1]), slope,
                 None if better == 0 else bool(better * slope > 0))


def rows_csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    if rows:
        writer = csv.DictWriter(buffer, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return buffer.getvalue()


def progress(folders, patients: dict | None = None, skip_unreadable: bool = False) -> ProgressTable:
    """The ProgressTable of these session folders; `patients` maps a folder to its patient's label
    (else the folder's metadata `patient`/`patient_id`, if the session recorded one).
    `skip_unreadable`: a folder that cannot be measured (a session that died before recording a
    movement's worth) goes to `table.skipped` with the reason instead of raising."""
    patients = {str(k): v for k, v in (patients or {}).items()}
    sessions, skipped = [], []
    for folder in folders:
        try:
            sessions.append(session_metrics(folder, patients.get(str(folder))))
        except ProgressError as exc:
            if not skip_unreadable:
                raise
            skipped.append((str(folder), str(exc)))
    return ProgressTable(sessions, skipped)


def patient_progress(store, principal, patient_id: int, skip_unreadable: bool = True) -> ProgressTable:
    """A patient's progress from the clinic's sessions index (the listing is audited there)."""
    from studio.clinic import records

    rows = records.list_sessions(store, principal, patient_id=patient_id)
    return progress([r["folder"] for r in rows], {r["folder"]: str(r["patient_id"]) for r in rows}, skip_unreadable)
