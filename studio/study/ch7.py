"""Thesis ch. 7: arm posture painting a wall through the robot-AR system vs painting a real wall.

Protocol (thesis 7.3.4): 5 trials of about 60 s per condition; the hand, elbow and shoulder
markers (MicronTracker) of the right arm; H2E and E2S displacements compared by the 3-D
Fasano-Franceschini test over the whole data set (robot hands down-sampled to 1000 points, 200
per trial, each matched to its nearest real hand) and per 25 mm voxel of hand position
(`studio.biomech.arm`, the thesis's table look-up).

Robot-AR condition: the `painting_wall` template in a practice session (`studio.session`) with
its virtual patient: up-down strokes through the admittance (M = 2 kg, B = 40 N s/m) with the
wall rendered by the robot.
Real condition (the stand-in): the same virtual patient, the same stroke plan and the same hand
(impedance, tremor, fatigue), moving a free 0.5 kg roller against the same wall surface (the
same contact model, as a physical wall), with no robot: no admittance mass or damping, and the
roller's weight held by the person. Both conditions are stepped at 1 kHz.

The virtual patient has no arm, only a hand; the arm markers come from the stated two-link arm
model of `studio.session.arm`: a shoulder at rest in front of the wall, leaning towards the hand when it
is out of easy reach and rising with effort; the elbow on the circle the upper arm (0.30 m) and
forearm (0.28 m) allow, swivelled out from hanging straight down by an amount that grows with
the force the hand gives (0.5 s low-pass). Posture thus follows the effort each condition asks.
"""
from __future__ import annotations

import numpy as np

from studio.session.arm import MARKERS, ArmModel, session_geometry
from studio.session.body import EASY_REACH, FOREARM_M, SHRUG_M_PER_N, SWIVEL_PER_N, SWIVEL_REST_RAD, UPPER_ARM_M

from .common import Chapter, Finding, StudyResult, child_seed, record_session, recordings

TEMPLATE = "painting_wall"
FULL = {"trials_per_condition": 5, "seconds_per_trial": 45.0}
QUICK = {"trials_per_condition": 1, "seconds_per_trial": 12.0}
TRACKER_HZ = 30.0
TRACKER_NOISE_M = 0.0003
VOXEL_M = 0.025
WHOLE_SET_POINTS = 1000
ROLLER_MASS_KG = 0.5
THESIS = {"p1": {"h2e": 43.85, "e2s": 28.46}, "p2": {"h2e": 46.67, "e2s": 29.33}}


class Tracker:
    """Samples the arm model at TRACKER_HZ from the hand's position and force each tick."""

    def __init__(self, arm: ArmModel, rng: np.random.Generator, dt: float = 0.001):
        self.arm, self.rng, self.dt = arm, rng, dt
        self.every = int(round(1.0 / (TRACKER_HZ * dt)))
        self.ticks, self.rows = 0, []

    def tick(self, hand: np.ndarray, force: np.ndarray) -> None:
        row = self.arm.markers(hand, force, self.dt)
        self.ticks += 1
        if self.ticks % self.every == 0:
            self.rows.append(row)

    def write(self, path) -> None:
        from studio.biomech.io import write_trc

        rows = np.asarray(self.rows) + self.rng.normal(0.0, TRACKER_NOISE_M, (len(self.rows), 9))
        write_trc(path, {name: rows[:, 3 * k:3 * k + 3] for k, name in enumerate(MARKERS)}, TRACKER_HZ, unit="mm")


def robot_trial(task, folder, seconds: float, seed: int):
    """A recorded practice session; returns the TRC path of its arm markers and the coverage."""
    trackers = []

    def prepare(session):
        up, rest = session_geometry(session)
        rng = np.random.default_rng(seed)
        trackers.append(Tracker(ArmModel(rest, up, rng), rng))
        session.listeners.append(lambda s: trackers[0].tick(s.sample.tool_position, s.sample.patient_force))

    session = record_session(task, folder, mode="practice", seconds=seconds, seed=seed, prepare=prepare,
                             parameters={"study": "ch7"})
    path = folder.with_suffix(".trc")
    trackers[0].write(path)
    return path, session.primary.grid.fraction


def real_trial(task, path, seconds: float, seed: int):
    """The same virtual patient painting the same wall with a free roller (no robot); the arm
    markers go to `path` (TRC)."""
    import studio.session as session_api
    from haptics.contact import ToolState

    session = session_api.build(task, mode="practice", seed=seed)  # for the patient, their plan and the wall
    scenario, dt = session.primary, session.loop.dt
    up, rest = session_geometry(session)
    rng = np.random.default_rng(seed)
    tracker = Tracker(ArmModel(rest, up, rng), rng, dt)
    x = np.asarray(scenario.plan.reference(0.0)[0], float).copy()  # where the robot's tool starts
    v = np.zeros(3)
    weight = -ROLLER_MASS_KG * 9.81 * up
    for i in range(int(round(seconds / dt))):
        t = (i + 1) * dt
        contact = sum((el.render(ToolState(x, v, scenario.u)) for el in scenario.elements), np.zeros(3))
        hand = scenario.patient_force(t, x, v) - weight  # the person holds the roller's weight up
        v = v + dt * (hand + contact + weight) / ROLLER_MASS_KG
        x = x + dt * v
        tracker.tick(x.copy(), hand)
        if i % 10 == 0:
            scenario.update(t)
    session.close()
    tracker.write(path)
    return scenario.grid.fraction


def _load(paths):
    from studio.biomech.arm import ArmRecording
    from studio.biomech.io import read_markers

    parts = []
    for k, path in enumerate(paths):
        data, _ = read_markers(path)
        parts.append((data["hand"], data["elbow"], data["shoulder"], np.full(len(data["hand"]), str(k))))
    return ArmRecording(*(np.vstack([p[j] for p in parts]) for j in range(3)), np.concatenate([p[3] for p in parts]))


def run(out_dir, *, quick: bool, seed: int) -> StudyResult:
    from tasks import templates

    protocol = QUICK if quick else FULL
    n, seconds = protocol["trials_per_condition"], protocol["seconds_per_trial"]
    task = templates.make(TEMPLATE)
    rec = recordings(out_dir)
    robot_paths, real_paths, coverage = [], [], {"robot_ar": [], "real": []}
    for i in range(n):
        path, covered = robot_trial(task, rec / f"robot_ar_{i + 1}", seconds, child_seed(seed, "robot", i))
        robot_paths.append(path)
        coverage["robot_ar"].append(covered)
        real_paths.append(rec / f"real_{i + 1}.trc")
        coverage["real"].append(real_trial(task, real_paths[-1], seconds, child_seed(seed, "real", i)))
    real, robot = _load(real_paths), _load(robot_paths)
    result = _result(out_dir, real, robot, protocol)
    result.ours |= {f"coverage_{c}_mean": float(np.mean(v)) for c, v in coverage.items()}
    return result


def whole_set_points(real, robot, max_points: int = WHOLE_SET_POINTS) -> list[dict]:
    """The whole-set test's samples as rows: each kept robot frame and its nearest real frame
    (`studio.biomech.arm.whole_dataset_test`'s selection), H2E and E2S in metres."""
    from studio.biomech.arm import downsample_per_trial, nearest_neighbour_match

    kept = robot.take(downsample_per_trial(robot, max_points))
    matched = real.take(nearest_neighbour_match(real.hand, kept.hand))
    rows = []
    for condition, r in (("real", matched), ("robot_ar", kept)):
        for h2e, e2s in zip(r.displacement("h2e"), r.displacement("e2s")):
            rows.append({"condition": condition, **{f"h2e_{a}_m": h2e[j] for j, a in enumerate("xyz")},
                         **{f"e2s_{a}_m": e2s[j] for j, a in enumerate("xyz")}})
    return rows


def _result(out_dir, real, robot, protocol) -> StudyResult:
    from studio.biomech import arm, report
    from studio.study.common import write_csv

    whole = arm.whole_dataset_test(real, robot, max_points=WHOLE_SET_POINTS, convention="thesis")
    voxels = arm.voxel_analysis(real, robot, voxel=VOXEL_M, convention="thesis")
    write_csv(out_dir / "whole_set_points.csv", whole_set_points(real, robot))
    summary = voxels.summary()
    ours = {"frames_real": len(real), "frames_robot": len(robot), "voxels_measurable": summary["n_measurable"],
            "whole_set_n_real": whole["n_real"], "whole_set_n_robot": whole["n_robot"]}
    rows = []
    for w in arm.DISPLACEMENTS:
        entry = whole[w]
        for k in ("statistic", "D", "Zn", "correlation"):
            ours[f"whole_set_{w}_{k}"] = entry[k]
        ours[f"whole_set_{w}_similar"] = entry["similar"]
        ours[f"whole_set_{w}_significance_percent"] = entry.get("significance_percent")
        pct = voxels.percent_similar(w)
        ours[f"voxels_{w}_percent_similar"] = pct
        rows.append({"quantity": f"whole data set, {w.upper()}", "thesis_p1": "different (p < 0.05)",
                     "thesis_p2": "different (p < 0.05)",
                     "ours": "similar" if entry["similar"] else "different", "unit": ""})
        rows.append({"quantity": f"25 mm voxels similar, {w.upper()}", "thesis_p1": THESIS["p1"][w],
                     "thesis_p2": THESIS["p2"][w], "ours": pct, "unit": "% of measurable clusters"})
    rows.append({"quantity": "measurable clusters", "thesis_p1": None, "thesis_p2": None,
                 "ours": summary["n_measurable"], "unit": "clusters"})
    thesis = {"whole_set_similar": False, **{f"voxels_{w}_percent_similar_{p}": THESIS[p][w] for p in THESIS
                                             for w in arm.DISPLACEMENTS}}
    e2s_lower = bool(np.nan_to_num(voxels.percent_similar("e2s")) < np.nan_to_num(voxels.percent_similar("h2e")))
    findings = [
        Finding("the whole-set comparison finds the two conditions' arm postures different",
                not (whole["h2e"]["similar"] and whole["e2s"]["similar"]),
                f"H2E Zn {whole['h2e']['Zn']:.3g} ({'similar' if whole['h2e']['similar'] else 'different'}), "
                f"E2S Zn {whole['e2s']['Zn']:.3g} ({'similar' if whole['e2s']['similar'] else 'different'}) "
                f"on {whole['n_robot']} + {whole['n_real']} points, thesis table at alpha 0.05"),
        Finding("E2S is similar in fewer voxels than H2E (the upper arm compensates)", e2s_lower,
                f"H2E {voxels.percent_similar('h2e'):.2f} %, E2S {voxels.percent_similar('e2s'):.2f} % of "
                f"{summary['n_measurable']} measurable 25 mm clusters"),
    ]
    figures = {"fig7_4_voxels": report.voxel_map_figure(
        voxels, f"Voxel-wise 3-D Fasano-Franceschini, {1000 * VOXEL_M:g} mm voxels, thesis table look-up")}
    differences = [
        "The real condition is a stand-in: the same virtual patient and stroke plan moving a free 0.5 kg "
        "roller against the same rendered wall without the robot (no admittance mass or damping; the roller's "
        "weight held by the person). The thesis's participants painted a physical wall with a physical roller.",
        "The virtual patient has a hand, not an arm: elbow and shoulder come from a stated two-link arm model "
        "(upper arm 0.30 m, forearm 0.28 m; the shoulder leans in beyond 90 % reach and rises with effort; the "
        "elbow swivels out with the hand's force). The only thing that differs between the conditions is the "
        "force each asks of the hand, so the comparison measures the admittance's effect on effort, through "
        "this model, not a person's own choice of posture.",
        "One virtual person, the same stroke plan in every trial: hand paths overlap far more than two "
        "participants' free painting did, so more clusters are measurable.",
        "Tracker simulated at 30 Hz with 0.3 mm noise and no occlusions; one trial per condition is a "
        "different seed (stance, elbow habit, tremor).",
    ]
    if protocol is QUICK:
        differences.append(f"Quick protocol: {QUICK['trials_per_condition']} trial of "
                           f"{QUICK['seconds_per_trial']:g} s per condition (the thesis: 5 of about 60 s), so "
                           "only part of the wall is painted and few clusters are measurable.")
    else:
        differences.append(f"Trials of {FULL['seconds_per_trial']:g} s (the thesis: about 60 s), to keep the full "
                           "run within 10 minutes on a shared machine.")
    protocol_out = {**protocol, "template": TEMPLATE, "tracker_hz": TRACKER_HZ, "tracker_noise_m": TRACKER_NOISE_M,
                    "voxel_m": VOXEL_M, "whole_set_points": WHOLE_SET_POINTS, "convention": "thesis",
                    "significance": "thesis table look-up (Appendix E), alpha 0.05",
                    "real_condition": "free roller, same patient and plan, no robot",
                    "arm_model": {"upper_arm_m": UPPER_ARM_M, "forearm_m": FOREARM_M, "easy_reach": EASY_REACH,
                                  "swivel_rest_rad": SWIVEL_REST_RAD, "swivel_per_n": SWIVEL_PER_N,
                                  "shrug_m_per_n": SHRUG_M_PER_N}}
    return StudyResult(ours=ours, thesis=thesis, rows=rows, figures=figures, differences=differences,
                       findings=findings, tables={"voxels": voxels.rows()}, protocol=protocol_out)


CHAPTER = Chapter(name="ch7", title="Arm posture: robot-AR painting vs real painting", run=run)
