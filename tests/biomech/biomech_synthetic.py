"""Synthetic recordings with known answers for the biomechanics tests."""

from __future__ import annotations

import numpy as np

from studio.biomech.arm import ArmRecording


def arm_recording(rng, *, trials=5, frames=400, elbow_shift=0.0, wall=(0.10, 0.10)):
    """Painting on a wall: hand sweeps a patch of `wall` metres; elbow and shoulder follow the
    hand with noise. `elbow_shift` (m) moves the elbow sideways (a changed posture)."""
    hand, elbow, shoulder, trial = [], [], [], []
    for t in range(trials):
        u = rng.uniform(0, wall[0], frames)
        w = rng.uniform(0, wall[1], frames)
        h = np.column_stack([u, 0.45 + 0.003 * rng.standard_normal(frames), 1.0 + w])
        s = np.array([0.1, 0.0, 1.4]) + 0.01 * rng.standard_normal((frames, 3))
        e = 0.5 * (h + s) + np.array([0.08 + elbow_shift, 0.0, -0.12]) \
            + 0.012 * rng.standard_normal((frames, 3))
        hand.append(h)
        elbow.append(e)
        shoulder.append(s)
        trial += [t] * frames
    return ArmRecording(np.vstack(hand), np.vstack(elbow), np.vstack(shoulder), np.array(trial))


def gait_markers(rng, *, cycles=8, rate=100.0, peak=0.10, peak_at=0.25, period=1.1):
    """Toe and three treadmill markers (metres) over `cycles` gait cycles. The toe rises to
    about `peak` at `peak_at` of each cycle (swing first), then rests on the belt (stance)."""
    t = np.arange(0, cycles * period + 0.5, 1 / rate)
    phase = (t / period) % 1.0
    heights = peak * (1 + 0.1 * rng.standard_normal(int(cycles) + 2))
    cycle = np.floor(t / period).astype(int)
    swing = phase < 0.45
    # sin^2 bump over the swing, its time warped so the peak falls at `peak_at`
    warp = np.log(0.5) / np.log(peak_at / 0.45)
    bump = np.where(swing, np.sin(np.pi * np.clip(phase / 0.45, 0, 1) ** warp) ** 2, 0.0)
    z = 0.02 + heights[cycle] * bump + 0.001 * rng.standard_normal(len(t))
    toe = np.column_stack([0.3 * np.sin(2 * np.pi * phase), 0.1 + 0 * t, z])
    treadmill = {f"tm{k}": np.tile(p, (len(t), 1)) + 0.0005 * rng.standard_normal((len(t), 3))
                 for k, p in enumerate([[0, 0, 0.02], [1, 0, 0.02], [0, 0.5, 0.02]])}
    return {"toe": toe, **treadmill}, rate


OVERGROUND_PERIOD_S, OVERGROUND_STANCE, OVERGROUND_STEP_M, OVERGROUND_SLOPE = 1.1, 0.6, 0.7, 0.02


def overground_walk(rate_hz: float, strides: int = 8, peaks=None, slope: float = OVERGROUND_SLOPE, heel_rise: float = 0.08):
    """Heel and toe markers (metres) of an overground walk up a ramp of `slope`, one foot:
    (heel, toe, true heel-strike frames, the toe's swing peak over the floor per stride)."""
    peaks = np.linspace(0.03, 0.05, strides) if peaks is None else np.asarray(peaks)
    period, stance, step = OVERGROUND_PERIOD_S, OVERGROUND_STANCE, OVERGROUND_STEP_M
    t = np.arange(0.0, strides * period, 1.0 / rate_hz)
    k = np.minimum((t // period).astype(int), strides - 1)
    phase = (t - k * period) / period
    swing = np.clip((phase - stance) / (1 - stance), 0.0, 1.0)
    x_heel = step * (k + 10 * swing ** 3 - 15 * swing ** 4 + 6 * swing ** 5)
    x_toe = x_heel + 0.2
    bump = np.sin(np.pi * swing) ** 2 * (phase > stance)
    heel = np.column_stack([x_heel, 0.1 * np.ones_like(t), slope * x_heel + heel_rise * bump])
    toe_clearance = peaks[k] * bump
    toe = np.column_stack([x_toe, 0.1 * np.ones_like(t), slope * x_toe + toe_clearance * np.sqrt(1 + slope ** 2)])
    strikes_true = np.round(np.arange(1, strides + 1) * period * rate_hz).astype(int)
    strikes_true = strikes_true[strikes_true < len(t)]
    return heel, toe, strikes_true, peaks
