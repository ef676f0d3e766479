"""Thesis ch. 4: a therapist-taught hoist for treadmill gait with foot drop.

Protocol (thesis 4.3): the therapist demonstrates the lift through the robot (admittance M_d = 4.94
N s^2/m, B_d = 80.52 N s/m, K_d = 0) while the patient with foot drop (left) walks on the
treadmill, 5 demonstrations of 10 gait cycles; a GMM of K = 9 over xi = [dx_p, dx_p,u/dt, x_r]
(right-minus-left toe position, the unaffected toe's velocity, the robot's end height); GMR gives
the robot's desired height in imitation, tracked with K_d = 311.29 N/m (5 imitations). Our third
condition is the same patient walking without any help (5 trials): the thesis's baseline walked
without the foot-drop cord, which a virtual patient cannot take off.

The motion tracker is the virtual patient's feet (`GaitScenario.toe_heights`, `toe_progress`)
sampled at `TRACKER_HZ` with `TRACKER_NOISE_M` of noise, written as one TRC file per trial (toe
and treadmill markers, mm) beside the trial's session folder and read back for the analysis:
toe clearance over the treadmill plane, cycles from toe-off, 5000 samples (`studio.biomech.gait`),
per-index Kolmogorov-Smirnov and SPM{t} (`studio.biomech.stats`).
"""
from __future__ import annotations

import numpy as np

from .common import (Chapter, Finding, StudyResult, child_seed, record_session, recordings, save_checked_model,
                     session_signals)

TEMPLATE = "treadmill_gait"
FULL = {"demonstrations": 5, "imitations": 5, "unassisted": 5, "cycles": 10}
QUICK = {"demonstrations": 1, "imitations": 1, "unassisted": 1, "cycles": 5}
K = 9
M_D, B_D, K_D_IMITATION = 4.94, 80.52, 311.29  # thesis 4.3.1 (SI)
GMM_REG = 1e-6  # m^2 (and (m/s)^2): a 1 mm floor on each Gaussian's spread
TRACKER_HZ = 100.0
TRACKER_NOISE_M = 0.0003  # MicronTracker-class marker noise (RMS)
LEAD_IN_S = 1.0  # the first second (the harness settling on the rope) is not analysed
BELT_TOP_M = 0.05  # the belt surface's height in the tracker frame
MARKERS = ("left_toe", "right_toe", "belt_front", "belt_back", "belt_side")
SAMPLES = 5000
CONDITIONS = ("imitation", "demonstration", "unassisted")
MODES = {"demonstration": "demonstrate", "imitation": "assist", "unassisted": "unassisted"}
INPUTS = ("gait.toe_difference", "gait.unaffected_toe_velocity")
OUTPUT = "robot.tool_position[2]"

# Table 4.1 (mm): (condition, foot) -> ((P1 mean, P1 SD), (P2 mean, P2 SD)); the thesis's third
# condition is its baseline (no cord), set beside our unassisted foot-drop walk
THESIS_TABLE = {
    ("imitation", "right"): ((92.65, 24.68), (127.97, 25.38)), ("imitation", "left"): ((33.26, 9.58), (32.44, 13.11)),
    ("demonstration", "right"): ((78.44, 21.19), (140.19, 31.09)),
    ("demonstration", "left"): ((39.12, 11.69), (82.36, 32.40)),
    ("unassisted", "right"): ((113.71, 23.28), (131.72, 22.51)),
    ("unassisted", "left"): ((106.90, 21.25), (118.74, 32.38)),
}


class Tracker:
    """A session listener: the feet and treadmill markers at `TRACKER_HZ` (tracker frame = the
    treadmill's: x forward along the belt, y left, z up; m)."""

    def __init__(self, seed: int):
        self.every = int(round(1000.0 / TRACKER_HZ))
        self.ticks = 0
        self.t, self.rows = [], []
        self.rng = np.random.default_rng(seed)

    def __call__(self, session) -> None:
        self.ticks += 1
        if self.ticks % self.every:
            return
        scenario = session.primary
        heights = scenario.toe_heights(session.time)
        progress, _ = scenario.toe_progress(session.time)
        self.t.append(session.time)
        self.rows.append([progress[0], 0.1, BELT_TOP_M + heights[0], progress[1], -0.1, BELT_TOP_M + heights[1]])

    def markers(self) -> dict[str, np.ndarray]:
        feet = np.asarray(self.rows) + self.rng.normal(0.0, TRACKER_NOISE_M, (len(self.rows), 6))
        n = len(feet)
        belt = {"belt_front": (0.6, 0.0), "belt_back": (-0.6, 0.0), "belt_side": (0.0, 0.25)}
        out = {"left_toe": feet[:, :3], "right_toe": feet[:, 3:]}
        for name, (x, y) in belt.items():
            out[name] = np.tile([x, y, BELT_TOP_M], (n, 1)) + self.rng.normal(0.0, TRACKER_NOISE_M, (n, 3))
        return out


def _trial(task, folder, mode: str, seconds: float, seed: int, model=None):
    """One recorded session with the tracker on; returns (session folder, TRC path)."""
    from studio.biomech.io import write_trc

    tracker = Tracker(seed)

    def prepare(session):
        if session.assist is not None and session.assist.element is not None:  # the thesis's imitation impedance
            session.assist.element.stiffness, session.assist.element.damping = K_D_IMITATION, 0.0
        session.listeners.append(tracker)

    record_session(task, folder, mode=mode, seconds=seconds, seed=seed, model=model, prepare=prepare,
                   parameters={"study": "ch4"})
    trc = folder.with_suffix(".trc")
    write_trc(trc, tracker.markers(), TRACKER_HZ, unit="mm")
    return folder, trc


def _xi(folder, trc) -> np.ndarray:
    """The demonstration's xi rows [dx_p, unaffected toe velocity, x_r] at the tracker's frames
    after the lead-in, from the TRC and the session folder's robot.tool_position."""
    from studio.biomech.io import read_markers

    markers, rate = read_markers(trc)
    n = len(markers["left_toe"])
    t = (np.arange(n) + 1) / rate
    right, left = markers["right_toe"][:, 0], markers["left_toe"][:, 0]
    unaffected = np.gradient(right, 1.0 / rate)  # the left foot has the foot drop
    times, tool = session_signals(folder)["robot.tool_position"]
    x_r = np.interp(t, times, tool[:, 2])
    keep = t >= LEAD_IN_S
    return np.column_stack([right - left, unaffected, x_r])[keep]


def _learn(rows: np.ndarray, seed: int, path, task):
    """GMM K = 9 over the demonstrations' xi rows, saved to `path` with the task's hash and loaded
    back through the session's model check (as `rehab-studio run --mode assist --model` would)."""
    import lfd

    estimator = lfd.GMMEstimator(K, reg=GMM_REG, seed=seed).fit(rows)
    mapping = lfd.SignalMapping(inputs=INPUTS, outputs=(OUTPUT,), units=("m", "m/s", "m"))
    training = {"study": "ch4", "n_samples": int(len(rows)), "converged": bool(estimator.report_.converged),
                "reg": GMM_REG}
    return save_checked_model(path, lfd.LearntModel(estimator.model_, mapping, training), task)


def _curves(trc) -> dict[str, np.ndarray]:
    """Each foot's normalised toe-clearance cycles (n, SAMPLES) after the lead-in."""
    from studio.biomech import gait
    from studio.biomech.io import read_markers

    markers, rate = read_markers(trc)
    keep = slice(int(LEAD_IN_S * rate), None)
    treadmill = np.stack([markers[n][keep] for n in ("belt_front", "belt_back", "belt_side")], axis=1)
    return {foot: gait.clearance_curves(markers[f"{foot}_toe"][keep], treadmill, n_samples=SAMPLES)
            for foot in ("left", "right")}


def run(out_dir, *, quick: bool, seed: int) -> StudyResult:
    from tasks import templates

    protocol = QUICK if quick else FULL
    seconds = LEAD_IN_S + protocol["cycles"] * 1.5 + 0.75  # 1.5 s strides at the belt's 0.8 m/s
    task = templates.make(TEMPLATE)
    rec = recordings(out_dir)
    trials: dict[str, list] = {c: [] for c in CONDITIONS}
    for i in range(protocol["demonstrations"]):
        trials["demonstration"].append(_trial(task, rec / f"demonstration_{i + 1}", "demonstrate", seconds,
                                              child_seed(seed, "demonstration", i)))
    rows = np.vstack([_xi(*t) for t in trials["demonstration"]])
    model = _learn(rows, child_seed(seed, "gmm"), rec / "ch4_gmr.json", task)
    for i in range(protocol["imitations"]):
        trials["imitation"].append(_trial(task, rec / f"imitation_{i + 1}", "assist", seconds,
                                          child_seed(seed, "imitation", i), model=model))
    for i in range(protocol["unassisted"]):
        trials["unassisted"].append(_trial(task, rec / f"unassisted_{i + 1}", "unassisted", seconds,
                                           child_seed(seed, "unassisted", i)))
    curves = {}
    for condition, done in trials.items():
        per_trial = [_curves(trc) for _, trc in done]
        for foot in ("left", "right"):
            curves[f"{condition} {foot}"] = np.concatenate([c[foot] for c in per_trial])
    return _result(curves, protocol, seconds, model)


def _result(curves: dict, protocol: dict, seconds: float, model) -> StudyResult:
    from scipy import stats as scipy_stats

    from studio.biomech import gait, report, stats

    table = {r["condition"]: r for r in gait.max_clearance_table(curves)}
    rows, ours, thesis = [], {}, {}
    for condition in CONDITIONS:
        for foot in ("right", "left"):
            key = f"{condition} {foot}"
            (m1, s1), (m2, s2) = THESIS_TABLE[(condition, foot)]
            r = table[key]
            label = condition if condition != "unassisted" else "unassisted (thesis: baseline, no cord)"
            rows.append({"condition": label, "foot": foot, "thesis_p1_mean_mm": m1, "thesis_p1_sd_mm": s1,
                         "thesis_p2_mean_mm": m2, "thesis_p2_sd_mm": s2, "ours_mean_mm": r["mean_mm"],
                         "ours_sd_mm": r["sd_mm"], "ours_cycles": r["n_cycles"]})
            slug = f"{condition}_{foot}"
            ours[f"{slug}_max_clearance_mean_m"] = r["mean_mm"] / 1000
            ours[f"{slug}_max_clearance_sd_m"] = r["sd_mm"] / 1000
            ours[f"{slug}_cycles"] = r["n_cycles"]
            thesis[f"{slug}_max_clearance_mean_m"] = [m1 / 1000, m2 / 1000]
            thesis[f"{slug}_max_clearance_sd_m"] = [s1 / 1000, s2 / 1000]
    reference = curves["imitation left"]
    ks_h, ks_rows = {}, []
    for key, other in curves.items():
        if key == "imitation left":
            continue
        test = stats.per_index_ks(reference, other)
        ks_h[f"imitation left vs {key}"] = test.h
        ks_rows.append({"comparison": f"imitation left vs {key}", "similar_percent_of_cycle":
                        100 * test.similar_fraction(), "cycles_a": len(reference), "cycles_b": len(other)})
        ours[f"ks_similar_fraction_vs_{key.replace(' ', '_')}"] = test.similar_fraction()
    unassisted = curves["unassisted left"]
    spm = stats.spm_two_sample(reference, unassisted)
    ours["spm_imitation_vs_unassisted_left"] = {"name": spm.name, "p_value": spm.p_value, "critical": spm.critical,
                                                "fraction_suprathreshold": float(np.mean(spm.h))}
    peaks = {k: np.max(v, axis=1) for k, v in curves.items()}
    findings = []
    for condition in ("imitation", "demonstration"):
        a, b = peaks[f"{condition} left"], peaks["unassisted left"]
        welch = scipy_stats.ttest_ind(a, b, equal_var=False, alternative="greater")
        holds = bool(a.mean() > b.mean() and welch.pvalue < 0.05)
        ours[f"{condition}_vs_unassisted_left_welch_p"] = float(welch.pvalue)
        findings.append(Finding(
            f"assistance raises toe clearance ({condition} vs unassisted, affected foot)", holds,
            f"maximum toe clearance {1000 * a.mean():.1f} +- {1000 * a.std(ddof=1) if len(a) > 1 else 0:.1f} mm "
            f"({condition}, {len(a)} cycles) vs {1000 * b.mean():.1f} +- "
            f"{1000 * b.std(ddof=1) if len(b) > 1 else 0:.1f} mm (unassisted, {len(b)} cycles); one-sided Welch "
            f"t-test p = {welch.pvalue:.3g}" + ("" if holds else "; the difference is not significant at 0.05")))
    imitation, demonstration = peaks["imitation left"].mean(), peaks["demonstration left"].mean()
    findings.append(Finding(
        "the robot's imitation lifts the affected toe less than the therapist's demonstration (thesis 4.4)",
        bool(imitation < demonstration),
        f"{1000 * imitation:.1f} mm imitation vs {1000 * demonstration:.1f} mm demonstration: the learnt target "
        f"is tracked by a {K_D_IMITATION:g} N/m spring, softer than the therapist's hand, and GMR smooths the "
        "demonstrated lift"))
    figures = {
        "fig4_4_toe_clearance": report.mean_sd_figure(
            curves, f"Toe clearance, mean +- 1 SD over normalised gait cycles ({SAMPLES} samples, swing first)"),
        "fig4_5_per_index_ks": report.ks_map_figure(
            ks_h | {f"{spm.name} imitation left vs unassisted left": spm.h},
            "Per-index Kolmogorov-Smirnov vs the imitation (assisted) left foot, alpha = 0.05"),
    }
    differences = [
        "The thesis's third condition is a baseline without the foot-drop cord (normal gait, ~107-119 mm on "
        "the left); a virtual patient cannot take the cord off, so ours walks with foot drop and no help: the "
        "comparison the finding 'assistance raises toe clearance' needs. Its left foot is therefore far below "
        "the thesis's baseline.",
        "Our patient is one virtual person whose gait is a fixed pattern in time (1.5 s strides at the belt's "
        "0.8 m/s, 40 % swing, a 33 mm foot-drop toe peak, 90 mm on the healthy foot): the right foot barely "
        "varies, and SDs are far below the thesis's two participants' (who varied their step from cycle to "
        "cycle and adapted to the lift).",
        "The toe is lifted one for one by the harness's lift; in the thesis the hip lift reaches the toe "
        "through the leg, and the participant resisted the lift early in swing (thesis 4.4), which our patient "
        "does not model beyond the steady hold described next.",
        "Our foot-drop toe clears about 58 mm even unassisted (the thesis's assisted foot-drop toes: 32-82 "
        "mm): the virtual patient's foot drop peaks at 33 mm, and they hike the pelvis by 30 mm in the "
        "affected swing (a compensation), which lifts the harness, the compliant robot and the toe with it.",
        "Our virtual patient holds the harness at their hip with a stiff, slowly adapting hold (1500 N/m, "
        "with an integral that learns any steady offset): the 311.29 N/m imitation spring wins only a fraction "
        "of its target's lift against it, so the robot's gain over walking unassisted is small (about a mm in "
        "the full run), though consistent from cycle to cycle and so significant. The therapist's stiffer "
        "hand (1200 N/m) lifts more.",
        "The thesis ran TDE impedance control on a 2-DOF planar reduction of the SIA5; we run the task's "
        "admittance (M = 4.94 kg, B = 80.52 N s/m, K = 0 in demonstration) on the simulated 7-DOF arm, and in "
        "imitation the GMR target is tracked by a 311.29 N/m spring added at the handle (the thesis's K_d).",
        "The motion tracker is simulated: markers from the virtual feet at 100 Hz with 0.3 mm noise, no "
        "occlusions (the thesis dropped two participants for poor tracker data).",
        "The therapist is a virtual hand lifting in time with the affected swing with a small timing error "
        "(SD 50 ms); the thesis's therapist was late (its assisted peaks at 80 % of swing), ours is not, so our "
        "assisted curves peak mid-swing.",
    ]
    if protocol is QUICK:
        differences.append("Quick protocol: 1 demonstration, 1 imitation and 1 unassisted trial of 5 cycles "
                           "(the thesis: 5 of 10 each); too few cycles for the finding's test to be settled.")
    protocol_out = {**protocol, "template": TEMPLATE, "seconds_per_trial": seconds, "gmm_components": K,
                    "gmm_inputs": list(INPUTS), "gmm_output": OUTPUT, "gmm_reg": GMM_REG,
                    "admittance": {"M_d_kg": M_D, "B_d_n_s_per_m": B_D, "K_d_demonstration_n_per_m": 0.0,
                                   "K_d_imitation_n_per_m": K_D_IMITATION},
                    "tracker_hz": TRACKER_HZ, "tracker_noise_m": TRACKER_NOISE_M, "samples_per_cycle": SAMPLES,
                    "affected_foot": "left", "analysis_starts_s": LEAD_IN_S,
                    "gmm_converged": model.training["converged"]}
    return StudyResult(ours=ours, thesis=thesis, rows=rows, figures=figures, differences=differences,
                       findings=findings, tables={"per_index_ks": ks_rows}, protocol=protocol_out)


CHAPTER = Chapter(name="ch4", title="Foot-drop treadmill gait with a therapist-taught hoist", run=run)
