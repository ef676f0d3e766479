"""Thesis ch. 6: robotics- vs telerobotics-mediated kinesthetic teaching (RMKT vs TMKT) on the drawer.

Protocol (thesis 6.6): the drawer template; each participant (a virtual therapist with hands of
their own) follows one reference opening of their own, five times per modality, helping the
spring-like patient in `demonstrate` sessions:
- RMKT: the therapist's hand pulls at the robot's handle;
- TMKT: the therapist's hand holds an HD2-like master (`haptics.teleop.HapticMaster`); the master's
  motion, position-scaled by `haptics.teleop.Teleoperation`, is tracked at the handle by the slave
  robot's coupling, and the coupling's force comes back to the master as force feedback (limited
  by the device's actuators).
A GMM over (position, velocity) of the handle along the drawer per participant and modality; in
an `assist` session GMR gives the desired velocity from the position (`VelocityAssist`) and its
output variance is kept: Table 6.1 (mean, max, min per participant and modality) and Student's
t-test of the participants' mean variances, RMKT against TMKT (Fig. 6.8; the thesis's p = 0.0348 is
that test on its table's means).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .common import Chapter, Finding, StudyResult, child_seed, record_session, recordings, save_checked_model

THESIS_TABLE = {  # Table 6.1, (mm/s)^2 as printed ("mm/s")
    1: {"RMKT": (273.4, 781.1, 56.3), "TMKT": (223.1, 530.5, 62.2)},
    2: {"RMKT": (151.5, 714.6, 75.2), "TMKT": (686.8, 1468.8, 215.1)},
    3: {"RMKT": (170.5, 760.3, 44.0), "TMKT": (596.8, 1444.2, 63.8)},
    4: {"RMKT": (258.9, 660.3, 72.8), "TMKT": (489.1, 1281.6, 166.2)},
}
THESIS_P = 0.0348
MODALITIES = ("RMKT", "TMKT")
N_COMPONENTS = 6  # the thesis does not give K for ch. 6: six, two per phase of a reach (ch. 5's reasoning)
REG = 1e-8  # covariance floor, SI: 0.1 mm in position, 0.1 mm/s in velocity
SAMPLES = 100
TO_MM2_S2 = 1e6  # (m/s)^2 -> (mm/s)^2
POSITION_SCALE = 1.0  # thesis 6.7: workspace and force scaling were "one unused advantage of teleoperation"
ADMITTANCE_DAMPING_N_S_PER_M = 300.0
VISUAL_DELAY_S, VISUAL_GAIN = 0.2, 1.0  # a person's visuomotor delay; how much of the seen error they correct
# the thesis's TMKT is "a direct force reflection control loop" (Fig. 6.5) with no passivity control;
# the patient's preloaded spring is an active source, so a passivity controller would damp the master
# at its limit nearly all the time (97 % of ticks when we tried), an artefact of ours
TMKT_PASSIVITY = False
GRIP_STIFFNESS_SHARE = 0.4  # a hand on a stylus is stiffer in the arm than in the fingers holding it


def run(out_dir: Path, *, quick: bool, seed: int) -> StudyResult:
    import lfd
    from studio.session.demos import read_demonstrations
    from studio.session.telerobot import TelerobotSettings
    from tasks import templates

    task = _compliant(templates.make("drawer"))
    telerobot = TelerobotSettings(position_scale=POSITION_SCALE, visual_delay_s=VISUAL_DELAY_S, visual_gain=VISUAL_GAIN,
                                  passivity=TMKT_PASSIVITY)
    n_participants, n_demos, seconds = (2, 2, 3.0) if quick else (4, 5, 6.0)
    rec = recordings(out_dir)
    rows, table, means, curves = [], [], {m: [] for m in MODALITIES}, {}
    for p in range(1, n_participants + 1):
        person = _participant(np.random.default_rng(child_seed(seed, "participant", p)), seconds)
        for modality in MODALITIES:
            folders = []
            for d in range(n_demos):
                folder = rec / f"p{p}-{modality.lower()}-demo{d + 1}"
                demo_seed = child_seed(seed, p, modality, d)
                prepare = (lambda s, r=demo_seed: _rmkt(s, person, r)) if modality == "RMKT" else \
                    (lambda s, r=demo_seed: _tmkt(s, person, r))
                record_session(task, folder, mode="demonstrate", seconds=seconds, seed=demo_seed, prepare=prepare,
                               demonstration="kinesthetic" if modality == "RMKT" else "telerobotic", telerobot=telerobot)
                folders.append(folder)
            demos, _ = read_demonstrations(folders)
            axis = person["axis_index"]
            X, mapping = lfd.simultaneous(demos, [f"robot.tool_position[{axis}]"], [f"robot.tool_velocity[{axis}]"],
                                          n_samples=SAMPLES)
            mixture = lfd.fit_gmm(X, N_COMPONENTS, reg=REG, seed=child_seed(seed, "gmm", p, modality) % 2**31)
            model = save_checked_model(Path(out_dir) / f"p{p}-{modality.lower()}-model.json",
                                       lfd.LearntModel(mixture, mapping, {"n_components": N_COMPONENTS, "reg": REG}),
                                       task)
            variances, imitation = [], []
            listener = _variance_listener(variances, imitation, axis)
            record_session(task, rec / f"p{p}-{modality.lower()}-imitation", mode="assist", model=model,
                           seconds=seconds, seed=child_seed(seed, p, modality, "imitation"),
                           prepare=lambda s: s.listeners.append(listener))
            stats = lfd.variance_statistics(np.asarray(variances)[:, None, None] * TO_MM2_S2)
            mean, vmax, vmin = float(stats.mean[0]), float(stats.max[0]), float(stats.min[0])
            means[modality].append(mean)
            thesis = THESIS_TABLE.get(p, {}).get(modality, (None, None, None))
            table.append({"participant": p, "modality": modality, "mean_thesis": thesis[0], "mean_ours": mean,
                          "max_thesis": thesis[1], "max_ours": vmax, "min_thesis": thesis[2], "min_ours": vmin})
            curves[(p, modality)] = (X, np.asarray(imitation))
    test = lfd.t_test(means["RMKT"], means["TMKT"], equal_var=True)
    thesis_test = lfd.t_test([v["RMKT"][0] for v in THESIS_TABLE.values()], [v["TMKT"][0] for v in THESIS_TABLE.values()])
    ours = {"p_value": test.p_value, "t_statistic": test.statistic,
            "mean_variance_rmkt_mm2_s2": float(np.mean(means["RMKT"])),
            "mean_variance_tmkt_mm2_s2": float(np.mean(means["TMKT"])),
            "participant_means_rmkt_mm2_s2": means["RMKT"], "participant_means_tmkt_mm2_s2": means["TMKT"]}
    thesis = {"p_value": THESIS_P, "p_value_recomputed_from_table": thesis_test.p_value,
              "mean_variance_rmkt_mm2_s2": float(np.mean([v["RMKT"][0] for v in THESIS_TABLE.values()])),
              "mean_variance_tmkt_mm2_s2": float(np.mean([v["TMKT"][0] for v in THESIS_TABLE.values()]))}
    rows = table + [{"participant": "t-test p (Student, participants' means)", "modality": "RMKT vs TMKT",
                     "mean_thesis": THESIS_P, "mean_ours": test.p_value}]
    lower = ours["mean_variance_rmkt_mm2_s2"] < ours["mean_variance_tmkt_mm2_s2"]
    per_person = sum(r < t for r, t in zip(means["RMKT"], means["TMKT"]))
    findings = [
        Finding("RMKT variance is below TMKT", bool(lower),
                f"mean GMR velocity variance {ours['mean_variance_rmkt_mm2_s2']:.3g} (RMKT) vs "
                f"{ours['mean_variance_tmkt_mm2_s2']:.3g} (TMKT) (mm/s)^2; lower with RMKT for {per_person} of "
                f"{n_participants} participants (the thesis: 3 of 4). "
                + (WHY_TMKT_VARIES if lower else WHY_NOT_TMKT)),
        Finding("the modalities differ significantly (p < 0.05)", bool(test.p_value < 0.05),
                f"Student's t-test on the {n_participants} participants' mean variances: p = {test.p_value:.3g} "
                f"(the thesis: {THESIS_P}; its table's means give {thesis_test.p_value:.4f})"),
    ]
    protocol = {"template": "drawer", "participants": n_participants, "demonstrations per modality": n_demos,
                "imitations per participant and modality": 1, "session length (s)": seconds, "K": N_COMPONENTS,
                "GMM covariance floor (SI)": REG, "GMM inputs": "handle position along the drawer",
                "GMM outputs": "handle velocity along the drawer", "TMKT position scale": POSITION_SCALE,
                "TMKT force scale": 1.0, "TMKT passivity controller": TMKT_PASSIVITY,
                "TMKT visual delay (s)": VISUAL_DELAY_S,
                "variance unit": "(mm/s)^2"}
    return StudyResult(ours=ours, thesis=thesis, rows=rows, figures=_figures(curves, means),
                       differences=_differences(quick), findings=findings, protocol=protocol)


WHY_TMKT_VARIES = (
    "What makes our TMKT demonstrations vary more is what the thesis names (6.7): the master is far easier to "
    "move than the task-side robot, whose dynamics it does not replicate (our HD2 estimates: 0.4 kg, 2 N s/m, "
    "against the arm's 300 N s/m admittance), so the force reflected from the drawer and the patient's spring "
    "(direct force reflection, 1:1) moves the master and, through the slave that takes the master's motion as "
    "its input (eq. 6.2), the drawer, before the therapist's grip catches it; and the therapist is not "
    "co-located with the drawer: they see it on a screen and correct the error they saw 0.2 s ago. With RMKT "
    "the same forces meet the heavily damped arm under the therapist's hand. How much more TMKT varies rests "
    "on those estimates (the master's mass and damping, the grip's stiffness, the delay), none of them the "
    "thesis's.")
WHY_NOT_TMKT = (
    "It does not hold here: the modelled causes (the light master under the reflected force, the late view "
    "of the drawer) do not unsettle our virtual hand more than the heavily damped arm does; nothing else of "
    "the participants' loss of immersion is modelled.")


def _compliant(task):
    """The drawer task with the arm as compliant as the thesis made it for ch. 6 (its impedance
    controller's parameters are not given; ch. 5's 5 N s/mm would let no one follow a reference)."""
    from tasks.document import Task

    document = task.to_json()
    document["robot"]["admittance"]["damping_n_s_per_m"] = [ADMITTANCE_DAMPING_N_S_PER_M] * 3
    return Task.from_json(document)


def _participant(rng: np.random.Generator, seconds: float) -> dict:
    """A virtual participant: their reference opening (a minimum-jerk move to a midpoint, a pause,
    then on: randomised, as the thesis's were) and their hand (stiffness, steadiness)."""
    travel = float(rng.uniform(0.12, 0.2)) * seconds / 6.0
    split = float(rng.uniform(0.35, 0.65))
    return {"travel_m": travel, "split": split, "pause_s": float(rng.uniform(0.2, 0.8)) * seconds / 6.0,
            "speed_m_s": travel / (0.55 * seconds), "stiffness_n_per_m": float(rng.uniform(300.0, 500.0)),
            "noise_n": float(rng.uniform(0.8, 2.0)), "axis_index": None}


def _reference(person: dict, start, axis, rng: np.random.Generator):
    """The participant's reference opening from `start` along `axis` (the drawer's space)."""
    from studio.session.humans import Reach, Waypoint, timing_error

    mid = start + axis * person["travel_m"] * person["split"]
    end = start + axis * person["travel_m"]
    speed = person["speed_m_s"] * (1.0 + 0.05 * rng.normal())
    return Reach(start, [Waypoint(mid, person["pause_s"]), Waypoint(end, 1e9)], speed,
                 start_time=0.3 + abs(timing_error(rng, 0.15)), min_move_s=0.3)


def _hand(person: dict, axis, stiffness: float, seed: int):
    from studio.session.humans import Abilities, Hand

    return Hand(Abilities(max_force_n=60.0, noise_n=person["noise_n"]), stiffness_n_per_m=0.0, damping_n_s_per_m=0.0,
                axis=axis, axial_stiffness=stiffness, axial_damping=0.075 * stiffness, seed=seed)


def _rmkt(session, person: dict, seed: int) -> None:
    """The participant's hand at the robot's handle, following their reference."""
    scenario = session.primary
    person["axis_index"] = int(np.argmax(np.abs(scenario.axis)))
    rng = np.random.default_rng(seed)
    scenario.therapist_plan = _reference(person, scenario.handle, scenario.axis, rng)
    scenario.therapist = _hand(person, scenario.axis, person["stiffness_n_per_m"], seed + 1)


def _tmkt(session, person: dict, seed: int) -> None:
    """The participant's hand on the master of the session's telerobot (`studio.session.telerobot`),
    following the same kind of reference in the drawer's space (mapped into the master's by the
    telerobot); the slave robot at the handle tracks the master, and the drawer's and the patient's
    force on it comes back to the master."""
    scenario = session.primary
    person["axis_index"] = int(np.argmax(np.abs(scenario.axis)))
    rng = np.random.default_rng(seed)
    scenario.therapist_plan = _reference(person, scenario.handle, scenario.axis, rng)
    session.telerobot.hand = _hand(person, scenario.axis, GRIP_STIFFNESS_SHARE * person["stiffness_n_per_m"], seed + 1)


def _variance_listener(variances: list, imitation: list, axis: int):
    """Keep the GMR output variance and the handle's (position, velocity) every 10 ticks."""
    count = [0]

    def listen(session):
        count[0] += 1
        element = session.assist.element if session.assist is not None else None
        if element is not None and count[0] % 10 == 0:
            variances.append(float(element.variance[0]))
            s = session.sample
            imitation.append((float(s.tool_position[axis]), float(s.tool_velocity[axis])))
    return listen


def _figures(curves: dict, means: dict) -> dict:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, modality in zip(axes, MODALITIES):
        for (p, m), (X, imitation) in curves.items():
            if m != modality:
                continue
            x0, sign = X[0, 0], (1.0 if X[-1, 0] >= X[0, 0] else -1.0)  # plotted along the opening
            ax.plot(sign * (X[:, 0] - x0) * 1000, sign * X[:, 1] * 1000, "b.", ms=1.5, alpha=0.5,
                    label="demonstrations" if p == 1 else None)
            if len(imitation):
                ax.plot(sign * (imitation[:, 0] - x0) * 1000, sign * imitation[:, 1] * 1000, "r--", lw=0.8,
                        label="imitations" if p == 1 else None)
        ax.set_title(f"Fig. 6.7: {modality}")
        ax.set_xlabel("position along the drawer (mm)")
    axes[0].set_ylabel("velocity (mm/s)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    box, bax = plt.subplots(figsize=(4, 4))
    bax.boxplot([means[m] for m in MODALITIES])
    bax.set_xticks([1, 2], MODALITIES)
    bax.set_ylabel("mean GMR velocity variance ((mm/s)^2)")
    bax.set_title("Fig. 6.8")
    box.tight_layout()
    return {"fig6_7_velocity_position": fig, "fig6_8_variance_box": box}


def _differences(quick: bool) -> list[str]:
    out = [
        "The participants are virtual therapists (a spring-damper hand along a randomised reference with force "
        "noise, studio.session.humans); the thesis's were four able-bodied people whose consistency differed "
        "from person to person in ways a noise level and a stiffness only partly capture.",
        "TMKT here is the session's telerobotic demonstration (studio.session.telerobot: haptics.teleop's "
        "HD2-like master of our own estimates, 1:1 position and force scaling as in the thesis, direct force "
        "reflection of what the slave's sensor measures, limited to the master's actuators; no passivity "
        "controller, as the thesis names none: with the patient's preloaded spring, an active source, "
        "haptics.teleop's would damp the master at its limit nearly all the time). The slave robot at the handle takes the master's "
        "motion as its input and not the sensed force (eq. 6.2 for TMKT), modelled as a coupling force at the "
        "handle that also cancels the sensed drawer and patient force (its gains are our estimates). The "
        "therapist sees the drawer only on a screen and corrects the error they saw 0.2 s ago (a visuomotor "
        "delay, our estimate); the thesis's other factors (the participants' perception, task difficulty) are "
        "not modelled.",
        "Most of our TMKT variance comes from the start of each demonstration: the patient's preloaded spring, "
        "reflected 1:1, moves the light master (and the slave with it) before the therapist's grip holds it; the "
        "thesis does not say whether its sensor was tared with the spring attached, nor how its participants "
        "gripped the HD2, so the size of this effect is ours, not a measurement.",
        "K is not given for ch. 6; we use 6 components over (position, velocity), floor 1e-8 in SI units.",
        "The imitation drives the handle at the GMR velocity through the admittance (a feedforward of its "
        "damping plus a damper on the velocity error); the thesis's controller took the GMR velocity as its "
        "desired velocity directly.",
        "Table 6.1 prints variances in 'mm/s'; we report (mm/s)^2, the unit a velocity variance has.",
        "The drawer template's admittance damping (ch. 5's 5 N s/mm) is lowered to 0.3 N s/mm for ch. 6, whose "
        "impedance controller's parameters the thesis does not give; our references open the drawer 12-20 cm "
        "in 6 s sessions so that the full protocol (48 sessions) fits in 10 minutes.",
    ]
    if quick:
        out.append("Quick protocol: two participants, two demonstrations per modality, 3 s sessions (the thesis: four "
                   "participants, five demonstrations each): the t-test has two values per group.")
    return out


CHAPTER = Chapter(name="ch6", title="RMKT vs TMKT: robotics- vs telerobotics-mediated kinesthetic teaching", run=run)
