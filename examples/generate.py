"""Writes the small example recordings the README's commands use (deterministic: seed 0).

    python examples/generate.py

learn/demo1..3.csv        simultaneous mode: the patient's hand and the therapist's hand (mm)
learn/assisted1..2.csv    consecutive mode: robot position (mm) and sensed force (N), therapist helping
learn/unassisted1..2.csv  the same recorded by the patient alone
compare/A.csv, B.csv      two samples of 3-D points, 6 trials each (A in mm, B in m)
compare/real.csv, robot.csv   arm markers (hand, elbow, shoulder in m) per trial, real task vs robot-AR
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def _write(path: Path, header: list[str], rows: np.ndarray, fmt: str = "%.6g") -> None:
    path.parent.mkdir(exist_ok=True)
    formats = ["%d" if name == "trial" else fmt for name in header]
    lines = [",".join(header)] + [",".join(f % v for f, v in zip(formats, row)) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def simultaneous_demos(rng) -> None:
    """The therapist leads the patient's hand along a 20 cm reach, a little ahead of it."""
    t = np.linspace(0, 2, 80)
    for k in range(1, 4):
        s = 10 * (t / 2) ** 3 - 15 * (t / 2) ** 4 + 6 * (t / 2) ** 5  # minimum jerk 0 -> 1
        patient = np.c_[200 * s, 30 * np.sin(np.pi * s)] + rng.normal(0, 1.0, (len(t), 2))
        therapist = patient + np.c_[15 * np.sin(np.pi * s), np.full(len(t), 5.0)] + rng.normal(0, 0.5, (len(t), 2))
        _write(HERE / "learn" / f"demo{k}.csv",
               ["time (s)", "patient.position[0] (mm)", "patient.position[1] (mm)",
                "therapist.position[0] (mm)", "therapist.position[1] (mm)"], np.c_[t, patient, therapist])


def consecutive_demos(rng) -> None:
    """Opening a drawer (thesis ch. 5): f = K (x_goal - x), K = 100 N/m alone, 100 + 400 N/m helped."""
    t = np.linspace(0, 4, 100)
    goal = np.array([0.0, 0.2, 0.0])
    for name, stiffness, reach in (("assisted", 500.0, 0.2), ("unassisted", 100.0, 0.15)):
        for k in range(1, 3):
            x = np.c_[0.004 * np.sin(t + k), reach * (1 - np.exp(-1.5 * t)), 0.003 * np.cos(t + k)]
            x += rng.normal(0, 0.0005, x.shape)
            force = stiffness * (goal - x) + rng.normal(0, 0.05, x.shape)
            _write(HERE / "learn" / f"{name}{k}.csv",
                   ["time (s)", *(f"robot.position[{i}] (mm)" for i in range(3)),
                    *(f"sensor.force[{i}] (N)" for i in range(3))], np.c_[t, 1000 * x, force])


def point_samples(rng) -> None:
    """Hand positions of 6 trials per condition, the same distribution; A written in mm, B in m."""
    for name, unit, scale in (("A", "mm", 1000.0), ("B", "m", 1.0)):
        rows = []
        for trial in range(1, 7):
            centre = rng.normal([0.3, 0.45, 1.2], 0.01)
            rows += [[trial, *(scale * p)] for p in rng.normal(centre, [0.05, 0.01, 0.05], (25, 3))]
        _write(HERE / "compare" / f"{name}.csv", ["trial", f"x ({unit})", f"y ({unit})", f"z ({unit})"],
               np.array(rows), "%.7g")


def arm_recordings(rng) -> None:
    """Painting a 20 x 20 cm patch of wall: elbow and shoulder follow the hand with noise."""
    header = ["trial"] + [f"{j}_{a}" for j in ("hand", "elbow", "shoulder") for a in "xyz"]
    for name in ("real", "robot"):
        rows = []
        for trial in range(1, 5):
            hand = np.c_[rng.uniform(0, 0.2, 120), 0.45 + 0.003 * rng.standard_normal(120), 1.0 + rng.uniform(0, 0.2, 120)]
            shoulder = np.array([0.1, 0.0, 1.4]) + 0.01 * rng.standard_normal((120, 3))
            elbow = 0.5 * (hand + shoulder) + [0.08, 0.0, -0.12] + 0.012 * rng.standard_normal((120, 3))
            rows += [[trial, *h, *e, *s] for h, e, s in zip(hand, elbow, shoulder)]
        _write(HERE / "compare" / f"{name}.csv", header, np.array(rows), "%.5f")


def main() -> None:
    rng = np.random.default_rng(0)
    simultaneous_demos(rng)
    consecutive_demos(rng)
    point_samples(rng)
    arm_recordings(rng)


if __name__ == "__main__":
    main()
