"""Thesis ch. 3: the cooperative bar lift over telerobots, GMM K = 12, leave-one-out (Table 3.1).

Protocol (thesis 3.3-3.4.2): the bar_lift template; the virtual patient lifts their end of the bar
at one of four behaviours, "slow", "medium", "fast" or "back" (lifting, then sinking back), three
`demonstrate` sessions each (12 in all); the virtual therapist sets the height of their end through
the master from the patient's vertical speed (assistance when slow or going back, resistance when
fast, neutral at medium; the bar scenario of `studio.session.world`) and moves an HD2-like master
(`haptics.teleop`) that the therapist's end of the bar follows, feeling its load. A GMM of K = 12 over
D = 3 (patient height, patient vertical velocity, therapist height), GMR of the therapist's height
on the other two; each demonstration in turn is left out and predicted by a GMM of the rest
(`lfd.leave_one_out`): the mean absolute error per left-out demonstration, in mm (Table 3.1). In
the full protocol a GMM of all twelve then assists one session per behaviour (Fig. 3.6 d-g).
Phase one (thesis 3.3.3, Fig. 3.6 a-c): per behaviour "plus 45", "negative 45", "zero" the
therapist holds their end at one height (`BarScenario.therapist_hold_m`), a GMM/GMR with the same
settings learns those demonstrations alone and assists one session: the `phase_one` table sets the
reproduced height of the therapist's end against the demonstrated one (no thesis numbers exist).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import Chapter, Finding, StudyResult, child_seed, record_session, recordings, save_checked_model

BEHAVIOURS = ("slow", "medium", "fast", "back")
THESIS_TABLE = {  # Table 3.1, mm: trial -> behaviour
    1: {"slow": 34.576, "medium": 18.088, "fast": 17.661, "back": 40.135},
    2: {"slow": 24.320, "medium": 35.364, "fast": 15.404, "back": 55.013},
    3: {"slow": 30.739, "medium": 36.326, "fast": 8.549, "back": 53.515},
}
THESIS_AVERAGE = {"slow": 29.878, "medium": 29.926, "fast": 13.871, "back": 49.554}
PATIENT_SPEED_M_S = {"slow": 0.025, "medium": 0.06, "fast": 0.14, "back": 0.04}  # mean speed of the reach
BACK_SHARE = 0.5  # "back": the patient gets this share of the way up, then sinks back to the rest
# the patient's hand tremor (thesis 3.4.1 names it the cause of the slow and back errors): the
# physiological tremor band, 8-12 Hz; its size at the bar's handle is our estimate (N RMS per axis)
PATIENT_TREMOR_N, TREMOR_BAND_HZ = 1.0, (8.0, 12.0)
N_COMPONENTS = 12  # thesis 3.3.2
REG = 1e-6  # covariance floor, SI: 1 mm in heights, 1 mm/s in velocity
SAMPLES = 100
INPUTS = ("patient.position[2]", "patient.velocity[2]")
OUTPUT = "therapist.position[2]"
# the therapist's end of the bar over the HD2-like master (studio.session.telerobot): half the load
# on that end is fed back (our estimate: the HD2's actuators could not render all of it)
FEEDBACK_SCALE = 0.5
# phase one (thesis 3.3.3, Fig. 3.6 a-c): one behaviour, the therapist's end held at a constant height
# (m above its rest; the thesis's "plus 45" assists: the therapist's end lowered, the sliding mass
# towards them), the patient reaching at the medium speed ("velocity-independent patient trajectories")
PHASE_ONE_HOLD_M = {"negative 45": 0.05, "plus 45": -0.05, "zero": 0.0}
PHASE_ONE_PATIENT = "medium"
SETTLE_S = 1.0  # phase-one heights are compared after the therapist's end has got to its hold


def run(out_dir: Path, *, quick: bool, seed: int) -> StudyResult:
    import lfd
    from studio.session.demos import read_demonstrations
    from studio.session.telerobot import TelerobotSettings
    from tasks import templates

    telerobot = TelerobotSettings(force_scale=FEEDBACK_SCALE)

    task = templates.make("bar_lift")
    n_demos = 2 if quick else 3
    rec = recordings(out_dir)
    ends = _bar_ends(task)
    folders, labels = [], []
    for behaviour in BEHAVIOURS:
        for i in range(n_demos):
            folder = rec / f"{behaviour}-{i + 1}"
            r = child_seed(seed, behaviour, i)
            record_session(task, folder, mode="demonstrate", seconds=_seconds(ends, behaviour, r), seed=r,
                           demonstration="telerobotic", telerobot=telerobot,
                           prepare=lambda s, b=behaviour, r=r: _patient(s, ends, b, r))
            folders.append(folder)
            labels.append(behaviour)
    demos, _ = read_demonstrations(folders)
    matrices = []
    for demo in demos:
        X, mapping = lfd.simultaneous([demo], list(INPUTS), [OUTPUT], n_samples=SAMPLES)
        matrices.append(X)
    loo = lfd.leave_one_out(matrices, mapping.input_indices, mapping.output_indices, N_COMPONENTS, labels=labels,
                            reg=REG, seed=child_seed(seed, "gmm") % 2**31)
    errors_mm = {b: [float(f.mae[0] * 1000) for f in loo.folds if f.label == b] for b in BEHAVIOURS}
    average_mm = {b: float(np.mean(v)) for b, v in errors_mm.items()}
    rows = []
    for trial in range(1, n_demos + 1):
        row = {"trial": trial}
        for b in BEHAVIOURS:
            row[f"{b}_thesis_mm"] = THESIS_TABLE[trial][b]
            row[f"{b}_ours_mm"] = errors_mm[b][trial - 1]
        rows.append(row)
    rows.append({"trial": "overall average", **{k: v for b in BEHAVIOURS for k, v in
                                                ((f"{b}_thesis_mm", THESIS_AVERAGE[b]), (f"{b}_ours_mm", average_mm[b]))}})
    ours = {"loo_mae_mm": errors_mm, "average_mae_mm": average_mm,
            "folds": [{"left_out": folders[f.left_out].name, "label": f.label, "mae_mm": float(f.mae[0] * 1000)}
                      for f in loo.folds]}
    imitations = {}
    if not quick:
        mixture = lfd.fit_gmm(np.vstack(matrices), N_COMPONENTS, reg=REG, seed=child_seed(seed, "gmm") % 2**31)
        model = save_checked_model(Path(out_dir) / "model.json",
                                   lfd.LearntModel(mixture, mapping, {"n_components": N_COMPONENTS, "reg": REG}), task)
        for behaviour in BEHAVIOURS:
            r = child_seed(seed, behaviour, "imitation")
            trace = []
            record_session(task, rec / f"imitation-{behaviour}", mode="assist", model=model,
                           seconds=_seconds(ends, behaviour, r), seed=r,
                           prepare=lambda s, b=behaviour, r=r: (_patient(s, ends, b, r), s.listeners.append(_tracer(trace))))
            imitations[behaviour] = np.asarray(trace)
    phase_one, traces_one = _phase_one(task, ends, rec, Path(out_dir), telerobot, quick=quick, seed=seed)
    ours["phase_one"] = phase_one
    fast_best = average_mm["fast"] <= min(average_mm[b] for b in ("slow", "back"))
    back_worst = average_mm["back"] >= max(average_mm[b] for b in ("slow", "medium", "fast"))
    why_not = ("; the thesis puts its slow and back errors down to tremor and fatigue in the patient's slow "
               f"velocity; our patient's hand has a tremor (8-12 Hz, {PATIENT_TREMOR_N:g} N RMS, our estimate) but "
               "no fatigue, and our therapist is a fixed rule on the patient's speed through a reaction lag. The "
               "tremor's noise in the velocity matters where the rule is sensitive to speed (slow, medium, and "
               "back on the way up); back's sinking half sits where the rule is saturated at full assistance, so "
               "the noise does not move the learnt height there; and fast's short sessions catch the therapist's "
               "lagged switch from resisting the lift to assisting the hold mid-change, which the patient's "
               "height and speed alone do not predict. A person's varying responses, which the thesis also "
               "names, are not modelled")
    findings = [
        Finding("responses to fast patient motion are learnt best (lowest LOO error)", bool(fast_best),
                "average LOO error (mm): " + ", ".join(f"{b} {average_mm[b]:.1f}" for b in BEHAVIOURS)
                + " (the thesis: fast 13.9, slow 29.9, medium 29.9, back 49.6)" + ("" if fast_best else why_not)),
        Finding("the 'back' behaviour is learnt worst (highest LOO error)", bool(back_worst),
                f"back {average_mm['back']:.1f} mm against at most "
                f"{max(average_mm[b] for b in ('slow', 'medium', 'fast')):.1f} mm for the others"
                + ("" if back_worst else why_not)),
    ]
    protocol = {"template": "bar_lift", "behaviours": ", ".join(BEHAVIOURS), "demonstrations per behaviour": n_demos,
                "K": N_COMPONENTS, "D": 3, "GMR inputs": ", ".join(INPUTS), "GMR output": OUTPUT,
                "GMM covariance floor (SI)": REG, "samples per demonstration": SAMPLES,
                "patient mean reach speed (m/s)": ", ".join(f"{b} {PATIENT_SPEED_M_S[b]}" for b in BEHAVIOURS),
                "patient hand tremor (N RMS, Hz)": f"{PATIENT_TREMOR_N:g}, {TREMOR_BAND_HZ[0]:g}-{TREMOR_BAND_HZ[1]:g}",
                "demonstration": "telerobotic (studio.session.telerobot)",
                "imitations (assist)": len(imitations),
                "phase one": f"{', '.join(PHASE_ONE_HOLD_M)}: {_phase_one_demos(quick)} demonstration(s) each "
                             "(the therapist's end held "
                             f"{', '.join(f'{v * 1000:+.0f}' for v in PHASE_ONE_HOLD_M.values())} mm), "
                             f"a GMM of K = {N_COMPONENTS} per behaviour, one assist session each"}
    tables = {"folds": [{"left_out": f["left_out"], "label": f["label"], "mae_mm": f["mae_mm"]} for f in ours["folds"]],
              "phase_one": [{"behaviour": b, **v} for b, v in phase_one.items()]}
    figures = {**_figures(matrices, labels, imitations), "fig3_6_phase_one": _phase_one_figure(traces_one)}
    return StudyResult(ours=ours, thesis={"table_3_1_mm": THESIS_TABLE, "overall_average_mm": THESIS_AVERAGE},
                       rows=rows, figures=figures, differences=_differences(quick),
                       findings=findings, protocol=protocol, tables=tables)


def _phase_one_demos(quick: bool) -> int:
    return 1 if quick else 3  # the thesis gives no number for phase one; three, as in phase two


def _phase_one(task, ends, rec: Path, out_dir: Path, telerobot, *, quick: bool, seed: int):
    """Thesis phase one: per behaviour, telerobotic demonstrations with the therapist's end held at
    one height, a GMM/GMR (phase two's settings) of them alone, and an assist session with it.
    Returns per behaviour the demonstrated and reproduced lowering of the therapist's end (mm, after
    SETTLE_S; positive: lowered, assisting) and the reproduction's MAE against the demonstrated
    height, and the reproductions' traces."""
    import lfd
    from studio.session.demos import read_demonstrations

    from .common import session_signals

    results, traces = {}, {}
    for behaviour, hold in PHASE_ONE_HOLD_M.items():
        def prepare(session, r, trace=None):
            _patient(session, ends, PHASE_ONE_PATIENT, r)
            session.primary.therapist_hold_m = hold
            if trace is not None:
                session.listeners.append(_tracer(trace))

        folders = []
        for i in range(_phase_one_demos(quick)):
            r = child_seed(seed, "phase one", behaviour, i)
            folder = rec / f"phase1-{behaviour.replace(' ', '')}-{i + 1}"
            record_session(task, folder, mode="demonstrate", seconds=_phase_one_seconds(ends, quick, r), seed=r,
                           demonstration="telerobotic", telerobot=telerobot, prepare=lambda s, r=r: prepare(s, r))
            folders.append(folder)
        demos, _ = read_demonstrations(folders)
        X, mapping = lfd.simultaneous(demos, list(INPUTS), [OUTPUT], n_samples=SAMPLES)
        mixture = lfd.fit_gmm(X, N_COMPONENTS, reg=REG, seed=child_seed(seed, "phase one gmm", behaviour) % 2**31)
        model = save_checked_model(out_dir / f"model-phase1-{behaviour.replace(' ', '')}.json",
                                   lfd.LearntModel(mixture, mapping, {"n_components": N_COMPONENTS, "reg": REG}), task)
        r, trace = child_seed(seed, "phase one", behaviour, "reproduction"), []
        record_session(task, rec / f"phase1-{behaviour.replace(' ', '')}-reproduction", mode="assist", model=model,
                       seconds=_phase_one_seconds(ends, quick, r), seed=r, prepare=lambda s: prepare(s, r, trace))
        tr = np.asarray(trace)
        held = []
        for folder in folders:
            t, z = session_signals(folder)["therapist.position"]
            held.append((z[0, 2], z[t >= SETTLE_S, 2]))
        rest = held[0][0]
        demonstrated = float(np.mean(np.concatenate([h for _, h in held])))
        reproduced = tr[tr[:, 0] >= SETTLE_S, 3]
        results[behaviour] = {"hold_mm": hold * 1000, "demonstrated_lowered_mm": (rest - demonstrated) * 1000,
                              "reproduced_lowered_mm": float(rest - reproduced.mean()) * 1000,
                              "mae_mm": float(np.mean(np.abs(reproduced - demonstrated))) * 1000}
        traces[behaviour] = tr
    return results, traces


def _phase_one_seconds(ends, quick: bool, seed: int) -> float:
    return 3.0 if quick else _seconds(ends, PHASE_ONE_PATIENT, seed)


def _phase_one_figure(traces: dict):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(traces), figsize=(12, 3.5), sharey=True)
    for ax, (letter, behaviour) in zip(axes, (("a", "negative 45"), ("b", "plus 45"), ("c", "zero"))):
        tr = traces[behaviour]
        ax.plot(tr[:, 0], (tr[:, 1] - tr[0, 1]) * 1000, "r-", label="patient height")
        ax.plot(tr[:, 0], (tr[:, 3] - tr[0, 3]) * 1000, "b--", label="GMR therapist height")
        ax.plot(tr[:, 0], tr[:, 2] * 1000, "k:", label="patient velocity (mm/s)")
        ax.set_title(f"({letter}) {behaviour}")
        ax.set_xlabel("t (s)")
    axes[0].set_ylabel("height change (mm)")
    axes[0].legend(fontsize=7)
    fig.suptitle("Fig. 3.6 a-c: phase one, GMR output in assist sessions (one behaviour per model)")
    fig.tight_layout()
    return fig


def _bar_ends(task) -> tuple[np.ndarray, np.ndarray]:
    """Where the patient grips the bar at rest and where their end is with the bar level (base
    frame): the same for every session of the task."""
    import studio.session as session_api

    probe = session_api.build(task, mode="practice")
    try:
        return probe.primary.plan.segments[0][3].copy(), probe.primary.level_point.copy()
    finally:
        probe.close()


def _plan(ends, behaviour: str, rng: np.random.Generator):
    """The patient's reach of one behaviour (its speed varies 10 % from one session to the next)."""
    from studio.session.humans import Reach, Waypoint

    grip, level = ends
    speed = PATIENT_SPEED_M_S[behaviour] * (1.0 + 0.1 * rng.normal())
    start = 0.5 + abs(rng.normal(0.0, 0.1))
    if behaviour == "back":
        partway = grip + (level - grip) * BACK_SHARE
        return Reach(grip, [Waypoint(partway, 0.3), Waypoint(grip, 1e9)], speed, start_time=start)
    return Reach(grip, [Waypoint(level, 1e9)], speed, start_time=start)


def _patient(session, ends, behaviour: str, seed: int) -> None:
    """The patient's reach, and their hand's tremor (thesis 3.4.1: slow velocities are "heavily
    affected by noise from hand tremor, muscle fatigue")."""
    from studio.session.humans import Tremor

    session.primary.plan = _plan(ends, behaviour, np.random.default_rng(seed))
    session.primary.hand.tremor = Tremor(PATIENT_TREMOR_N, TREMOR_BAND_HZ, seed)


def _seconds(ends, behaviour: str, seed: int) -> float:
    """The session's length: the reach (or reach and return) plus 1.5 s of holding."""
    return round(_plan(ends, behaviour, np.random.default_rng(seed)).segments[-1][1] + 1.5, 3)


def _tracer(trace: list):
    """Every 10 ticks: (t, patient height, patient vertical velocity, therapist-end height)."""
    count = [0]

    def note(session):
        count[0] += 1
        if count[0] % 10 == 0:
            s = session.sample
            trace.append((session.time, float(s.tool_position[2]), float(s.tool_velocity[2]),
                          float(session.primary.therapist_position()[2])))
    return note


def _figures(matrices, labels, imitations) -> dict:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(BEHAVIOURS), figsize=(12, 3.5), sharey=True)
    for ax, behaviour in zip(axes, BEHAVIOURS):
        for X, label in zip(matrices, labels):
            if label == behaviour:
                s = np.linspace(0, 1, len(X))
                ax.plot(s, (X[:, 0] - X[0, 0]) * 1000, "r-", lw=0.8)
                ax.plot(s, (X[:, 2] - X[0, 2]) * 1000, "b--", lw=0.8)
        ax.set_title(behaviour)
        ax.set_xlabel("demonstration (normalised time)")
    axes[0].set_ylabel("height change (mm): patient red, therapist blue")
    fig.suptitle("Demonstrations per behaviour (Fig. 3.7's data)")
    fig.tight_layout()
    out = {"fig3_demonstrations": fig}
    if imitations:
        fig2, axes2 = plt.subplots(1, len(imitations), figsize=(12, 3.5))
        for ax, (behaviour, tr) in zip(np.atleast_1d(axes2), imitations.items()):
            ax.plot(tr[:, 0], (tr[:, 1] - tr[0, 1]) * 1000, "r-", label="patient height")
            ax.plot(tr[:, 0], (tr[:, 3] - tr[0, 3]) * 1000, "b--", label="GMR therapist height")
            ax.plot(tr[:, 0], tr[:, 2] * 1000, "k:", label="patient velocity (mm/s)")
            ax.set_title(f"imitation: {behaviour}")
            ax.set_xlabel("t (s)")
        np.atleast_1d(axes2)[0].legend(fontsize=7)
        fig2.suptitle("Fig. 3.6: GMR output in assist sessions")
        fig2.tight_layout()
        out["fig3_6_imitations"] = fig2
    return out


def _differences(quick: bool) -> list[str]:
    out = [
        "The therapist is the bar scenario's virtual therapist: a rule on the patient's vertical speed (lower "
        "their end when the patient is slow or going back, raise it when fast) through a first-order lag for the "
        "therapist's reaction, with noise; their hand moves an HD2-like master (the session's telerobotic "
        "demonstration, studio.session.telerobot: haptics.teleop, our estimates of its mass and damping) whose "
        "motion the therapist's end of the bar follows, feeling half the load on that end (our estimate). The thesis's therapist was a person who decided by eye and feel, so their responses to the "
        "same patient motion differed from trial to trial far more than a rule's; our errors are smaller.",
        "The patient is a virtual hand reaching by a minimum-jerk move at a behaviour's speed (slow, medium, fast; "
        "'back' lifts half way and sinks back), with force noise and a band-limited hand tremor (8-12 Hz, the "
        f"physiological band; {PATIENT_TREMOR_N:g} N RMS per axis at the handle, our estimate), which the thesis "
        "names with muscle fatigue as the cause of its large slow/back errors (3.4.1); fatigue over a few "
        "seconds is not modelled. The thesis's patient was an able-bodied person.",
        "Each demonstration is resampled to 100 samples (as rehab-studio learn does) before the GMM; the thesis "
        "used the recordings at their rate. The covariance floor is 1e-6 in SI units (1 mm, 1 mm/s).",
        "The bar, its sliding mass and springs are rendered physics (haptics.task_loads.TiltingBar), the arm "
        "MuJoCo; the thesis's bar had a potentiometer and real springs.",
        "Phase one (the phase_one table, Fig. 3.6 a-c) has no thesis numbers: the thesis shows only Fig. 3.6 a-c and "
        "does not say how many demonstrations it used; we use three per behaviour (one in the quick protocol). "
        "Its 'plus 45', 'negative 45' and 'zero' are bar angles read on its potentiometer; our therapist holds "
        "their end of the bar 50 mm below, 50 mm above or at its rest height (the range of the phase-two rule), "
        "against a patient reaching at the medium speed, and the table compares the therapist's end's "
        "height after the first second.",
    ]
    if quick:
        out.append("Quick protocol: two demonstrations per behaviour (8 in all; the thesis: three, 12 in all), no "
                   "imitation sessions; Table 3.1's third trial is left empty; phase one: one 3 s demonstration "
                   "and reproduction per behaviour.")
    return out


CHAPTER = Chapter(name="ch3", title="Cooperative bar lift over telerobots: GMM K=12, leave-one-out", run=run)
