"""Thesis ch. 5: a therapist's impedance learnt on the drawer (kinesthetic, consecutive demonstrations).

Protocol (thesis 5.3): the drawer template (admittance Lambda = 0, Psi = 5 N s/mm, Gamma = 0.1 N/mm;
return spring and a spring-like patient of equal stiffness relaxing before the drawer is open);
three `demonstrate` sessions (virtual therapist pulls with the patient) and three `unassisted`
ones (the patient alone; once the patient's spring has settled an experimenter's hand pulls the
drawer fully open and lets go, and it returns against the patient: `DrawerScenario.pull_and_release`).
K_NA is learnt from the patient-alone parts of those (the opening from closed and the return from
fully open, the thesis's "full motion trajectory"), without the experimenter's pull; K_T = K_A -
K_NA learnt by WLS on a GMM of N_k = 12 over the handle's position along the drawer
(`lfd.consecutive` + `lfd.ImpedanceModel`, as `rehab-studio learn --mode consecutive`); one
`assist` session with the learnt force. The reproduction's net force (f_T + f_S) is compared,
against position, with the mean of the demonstrations' sensed force: MAE, maximum absolute
error, Pearson rho (Fig. 5.8).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import Chapter, Finding, StudyResult, child_seed, record_session, recordings, save_checked_model, \
    session_signals

THESIS = {"mae_n": 1.8763, "max_abs_error_n": 8.012, "correlation": 0.4034}
N_COMPONENTS = 12  # thesis 5.3.2
REG_M2 = 1e-6  # covariance floor: 1 mm SD along the drawer (the thesis's 1e-4 was in its own units)
SAMPLES = 100  # per demonstration after resampling, as `rehab-studio learn`
BIN_M = 0.002  # positions are compared in 2 mm bins
# unassisted sessions (s): when the experimenter grips (the patient's spring settled) and how long
# the session runs (the pull to 96 % of the travel takes ~25 s under the admittance's damping)
GRIP_S, UNASSISTED_S = {True: 8.0, False: 40.0}, {True: 42.0, False: 110.0}


def run(out_dir: Path, *, quick: bool, seed: int) -> StudyResult:
    import lfd
    from studio.session.demos import read_demonstrations
    from tasks import templates

    task = templates.make("drawer")
    # quick: the assisted demonstration still opens the drawer fully (the GMM spans the pulled-open
    # unassisted positions too), the reproduction is short
    n_demo, seconds, repro_s = (1, 45.0, 8.0) if quick else (3, 50.0, 50.0)
    rec = recordings(out_dir)
    axis_index, sessions = None, {}
    grip_s, released = GRIP_S[quick], []
    for kind, mode in (("assisted", "demonstrate"), ("unassisted", "unassisted")):
        for i in range(n_demo):
            folder = rec / f"{kind}-{i + 1}"
            pull = (lambda session: session.primary.pull_and_release(grip_s)) if kind == "unassisted" else None
            s = record_session(task, folder, mode=mode, seconds=seconds if pull is None else UNASSISTED_S[quick],
                               seed=child_seed(seed, kind, i), prepare=pull)
            if pull is not None:
                if s.primary.released_at is None:
                    raise RuntimeError(f"{folder}: the experimenter's pull did not reach the drawer's full travel")
                released.append(s.primary.released_at)
            axis_index = int(np.argmax(np.abs(s.primary.axis)))
            sessions.setdefault(kind, []).append(folder)
    position, force = f"robot.tool_position[{axis_index}]", f"hand.force[{axis_index}]"
    assisted, task_digest = read_demonstrations(sessions["assisted"])
    pulled, _ = read_demonstrations(sessions["unassisted"])
    unassisted = [part for demo, t_release in zip(pulled, released)
                  for part in _patient_alone(demo, ("robot.tool_position", "hand.force"), grip_s, t_release)]
    diff = lfd.consecutive(assisted, unassisted, position=position, force=force, n_samples=SAMPLES)
    mixture = lfd.fit_gmm(diff.positions, N_COMPONENTS, reg=REG_M2, seed=child_seed(seed, "gmm") % 2**31)
    impedance = lfd.ImpedanceModel.fit(mixture, diff.goal, assisted=diff.assisted, unassisted=diff.unassisted)
    learnt = lfd.LearntModel(impedance, diff.mapping, {"n_components": N_COMPONENTS, "reg": REG_M2,
                                                       "demonstrations": {k: [str(p) for p in v]
                                                                          for k, v in sessions.items()}})
    model = save_checked_model(Path(out_dir) / "model.json", learnt, task)
    reproduced = record_session(task, rec / "reproduction", mode="assist", seconds=repro_s, model=model,
                                seed=child_seed(seed, "reproduction"))
    unassisted_open = float(np.mean([_opening(session_signals(f), axis_index, until=grip_s)
                                     for f in sessions["unassisted"]]))
    curves = {"assisted": [_force_curve(session_signals(f), axis_index) for f in sessions["assisted"]],
              "unassisted": [_force_curve(session_signals(f), axis_index, without=(grip_s, t_release))
                             for f, t_release in zip(sessions["unassisted"], released)]}
    repro_sig = session_signals(rec / "reproduction")
    curves["reproduction"] = [_force_curve(repro_sig, axis_index, net=True)]
    grid, demo_mean, repro = _binned_pair(curves["assisted"], curves["reproduction"][0])
    comparison = lfd.force_comparison(repro, demo_mean)
    ours = {"mae_n": comparison.mae, "max_abs_error_n": comparison.max_abs_error,
            "correlation": comparison.correlation, "compared_bins": int(grid.size),
            "opening_reproduction_m": reproduced.primary.opening(), "opening_unassisted_m": unassisted_open,
            "therapist_stiffness_n_per_m_min": float(np.min(impedance.stiffness)),
            "therapist_stiffness_n_per_m_max": float(np.max(impedance.stiffness))}
    rows = [{"quantity": "MAE of the net force (N)", "thesis": THESIS["mae_n"], "ours": ours["mae_n"]},
            {"quantity": "maximum absolute error (N)", "thesis": THESIS["max_abs_error_n"],
             "ours": ours["max_abs_error_n"]},
            {"quantity": "correlation rho", "thesis": THESIS["correlation"], "ours": ours["correlation"]}]
    rho = comparison.correlation
    opened = ours["opening_reproduction_m"] > ours["opening_unassisted_m"]
    findings = [
        Finding("the learnt force tracks the therapist's (rho > 0)", bool(np.isfinite(rho) and rho > 0),
                f"rho = {rho:.3f} between the reproduction's net force and the demonstrations' mean force over "
                f"{grid.size} position bins of {BIN_M * 1000:.0f} mm"
                + ("" if rho > 0 else "; the reproduction's force does not rise and fall with the therapist's")),
        Finding("the robot's learnt assistance opens the drawer further than the patient alone", bool(opened),
                f"{ours['opening_reproduction_m'] * 1000:.0f} mm with the model vs "
                f"{ours['opening_unassisted_m'] * 1000:.0f} mm unassisted (the model's in {repro_s:g} s, the patient "
                f"alone's in the {grip_s:g} s before the experimenter's pull)"),
    ]
    ours["pull_release_at_s"] = released
    protocol = {"template": "drawer", "assisted demonstrations": n_demo, "unassisted demonstrations": n_demo,
                "reproductions": 1, "session length (s)": seconds, "reproduction length (s)": repro_s,
                "unassisted session length (s)": UNASSISTED_S[quick],
                "unassisted pull and release": f"experimenter grips at {grip_s:g} s, pulls to 96 % of the "
                                               "travel, holds 0.5 s, lets go; K_NA from the opening before and "
                                               "the return after",
                "N_k": N_COMPONENTS,
                "GMM covariance floor (m^2)": REG_M2, "position signal": position, "force signal": force,
                "samples per demonstration": SAMPLES, "comparison bins (m)": BIN_M}
    return StudyResult(ours=ours, thesis=THESIS, rows=rows, figures=_figures(curves, grid, demo_mean, repro),
                       differences=_differences(quick), findings=findings, protocol=protocol,
                       tables={"fig5_8_binned": [{"position_m": float(x), "demonstrated_n": float(d),
                                                  "reproduced_n": float(r)} for x, d, r in zip(grid, demo_mean, repro)]})


def _patient_alone(demo, names, grip_s: float, release_s: float) -> list:
    """The parts of a pull-and-release session with the patient alone on the handle: up to the
    experimenter's grip, and from their letting go to the end (each a demonstration of `names`)."""
    import lfd

    parts = []
    for lo, hi in ((-np.inf, grip_s), (release_s, np.inf)):
        signals = {}
        for name in names:
            sig = demo[name]
            keep = (sig.time >= lo) & (sig.time < hi)
            signals[name] = lfd.Signal(sig.time[keep], sig.values[keep], sig.unit)
        parts.append(lfd.Demonstration(signals, demo.label, f"{demo.source}[{lo:g}, {hi:g})"))
    return parts


def _opening(signals, axis: int, until: float = np.inf) -> float:
    """How far the handle got from its start by `until` (s; the session's end by default)."""
    t, x = signals["robot.tool_position"]
    last = int(np.searchsorted(t, until, side="right")) - 1
    return float(abs(x[last, axis] - x[0, axis]))


def _force_curve(signals, axis: int, net: bool = False, without=None) -> tuple[np.ndarray, np.ndarray]:
    """(opening from the start (m), force along the opening (N)) of one session: the sensed hand
    force, plus the learnt force for a reproduction (the thesis's net force, f_T + f_S); `without`
    (t0, t1): leave that interval out (an experimenter's pull), the gap as NaN so no line crosses it."""
    t, x = signals["robot.tool_position"]
    _, f = signals["hand.force"]
    opening = x[:, axis] - x[0, axis]
    sign = 1.0 if opening[-1] >= 0 else -1.0
    force = f[:, axis] + (signals["assist.force"][1][:, axis] if net else 0.0)
    if without is not None:
        force = np.where((t >= without[0]) & (t < without[1]), np.nan, force)
    return sign * opening, sign * force


def _bin(curve, edges) -> np.ndarray:
    position, force = curve
    index = np.digitize(position, edges) - 1
    out = np.full(len(edges) - 1, np.nan)
    for b in np.unique(index[(index >= 0) & (index < len(out))]):
        out[b] = force[index == b].mean()
    return out


def _binned_pair(demos, reproduction):
    """Bin centres where the demonstrations and the reproduction were both, the demonstrations'
    mean force (over demonstrations) and the reproduction's, per bin."""
    top = max(float(np.max(c[0])) for c in [*demos, reproduction])
    edges = np.arange(0.0, top + BIN_M, BIN_M)
    demo = np.nanmean(np.vstack([_bin(c, edges) for c in demos]), axis=0) if len(demos) > 1 else _bin(demos[0], edges)
    repro = _bin(reproduction, edges)
    both = np.isfinite(demo) & np.isfinite(repro)
    centres = (edges[:-1] + edges[1:]) / 2
    return centres[both], demo[both], repro[both]


def _figures(curves, grid, demo_mean, repro) -> dict:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    styles = {"unassisted": ("r", ":"), "assisted": ("b", "-"), "reproduction": ("g", "--")}
    for kind, (colour, line) in styles.items():
        for i, (x, f) in enumerate(curves.get(kind, [])):
            ax.plot(x * 1000, f, colour + line, lw=0.8, alpha=0.6, label=kind if i == 0 else None)
    ax.plot(grid * 1000, demo_mean, "k-", lw=1.5, label="demonstrated mean (binned)")
    ax.set_xlabel("drawer opening (mm)")
    ax.set_ylabel("net force along the opening (N)")
    ax.set_title("Fig. 5.8: net force, demonstrations and reproduction")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return {"fig5_8_net_force": fig}


def _differences(quick: bool) -> list[str]:
    out = [
        "The therapist is a virtual hand (a spring-damper along a minimum-jerk opening with a timing error and "
        "force noise, studio.session.humans), not an able-bodied person: it pulls the same way every time and "
        "never reacts to how the drawer feels, so the demonstrations vary less than the thesis's and the "
        "therapist's stiffness is closer to one linear spring than a person's.",
        "The patient is the drawer scenario's spring-like hand (the thesis's spring on the drawer front), with "
        "sensor-free force noise; the real spring had no tremor but the real F/T sensor had noise and drift.",
        "The drawer, its return spring, rail friction and the arm are MuJoCo/rendered physics at 1 kHz; the "
        "thesis's Motoman ran its own position servo under the admittance, whose lag we do not model.",
        "The pull to full extension in the unassisted sessions is a virtual experimenter's hand (a stiff spring "
        "into the end stop, keeping its and the patient's force under the arm's 100 N limit), released "
        "0.5 s after the drawer reaches 96 % of its travel; K_NA is learnt from the patient-alone parts (before "
        "the grip and after the release), not the pull itself.",
        "The GMM's covariance floor is 1e-6 m^2 (1 mm SD): the thesis's 1e-4 was in its own units (mm), and on "
        "SI metres it would blur the 12 components over the 0.3 m travel.",
        "The thesis does not say how reproduction and demonstration forces were put on one axis; we compare "
        "them against position in 2 mm bins, the demonstrations averaged per bin.",
    ]
    if quick:
        out.append("Quick protocol: one assisted and one unassisted demonstration (the thesis: three each), an 8 s "
                   "reproduction (the drawer opened partly) and the experimenter's pull 8 s "
                   "into the unassisted session, before the patient's spring has settled; the numbers are of a "
                   "partial opening.")
    return out


CHAPTER = Chapter(name="ch5", title="Impedance learning on the drawer (kinesthetic teaching)", run=run)
