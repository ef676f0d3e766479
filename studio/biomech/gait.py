"""Gait curves (thesis ch. 4): toe clearance, cycle segmentation, normalisation, summaries.

Toe clearance is the height of the toe marker above the treadmill surface, the surface being the
least-squares plane through the treadmill markers. Cycles start at toe-off (the clearance rising
through a threshold), so each normalised cycle shows swing first and stance second, as in
Fig. 4.4. Each cycle is resampled to `n_samples` points (thesis: 5000) with a cubic spline.
Lengths are metres inside; `max_clearance_table` reports millimetres like Table 4.1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

THESIS_SAMPLES = 5000


def _positions(values, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise ValueError(f"{name}: must be an (N, 3) array of positions, got shape {arr.shape}")
    return arr


def treadmill_plane(treadmill_markers, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit normal) of the least-squares plane through markers (M, 3) or (T, M, 3).

    With fewer than 3 distinct markers the plane is horizontal (normal `up`) through their
    mean. The normal is oriented to have a positive component along `up`.
    """
    pts = np.asarray(treadmill_markers, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        raise ValueError("treadmill_markers: no finite marker positions")
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    centre = pts.mean(axis=0)
    if len(np.unique(np.round(pts, 9), axis=0)) < 3:
        return centre, up
    _, _, vt = np.linalg.svd(pts - centre)
    normal = vt[-1]
    if normal @ up < 0:
        normal = -normal
    return centre, normal


def toe_clearance(toe, treadmill_markers, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Height (m) of each toe position (T, 3) above the treadmill plane."""
    toe = _positions(toe, "toe")
    centre, normal = treadmill_plane(treadmill_markers, up)
    return (toe - centre) @ normal


def segment_cycles(clearance, *, threshold: float | None = None, min_length: int = 10,
                   min_swing_m: float = 0.005) -> list[tuple[int, int]]:
    """Gait cycles as (start, stop) index pairs between consecutive toe-offs.

    A toe-off is where the clearance rises through `threshold` (default: 20 % of the way from
    its 5th to its 95th percentile); cycles shorter than `min_length` samples are merged away.
    With the default threshold, a clearance whose 5th-95th percentile range is below
    `min_swing_m` (5 mm: even the thesis's foot-drop swing lifts the toe 30 mm) has no swing
    to find, and is refused rather than cut at noise.
    """
    c = np.asarray(clearance, dtype=float).ravel()
    if c.size < 2 * min_length:
        raise ValueError(f"clearance: too short for gait cycles ({c.size} samples)")
    if threshold is None:
        lo, hi = np.nanpercentile(c, [5, 95])
        if not hi - lo >= min_swing_m:
            raise ValueError(f"clearance: the toe rises only {1000 * (hi - lo):.3g} mm "
                             f"(5th-95th percentile), no swing phase to segment")
        threshold = lo + 0.2 * (hi - lo)
    above = c > threshold
    rises = np.flatnonzero(~above[:-1] & above[1:]) + 1
    starts = []
    for r in rises:
        if not starts or r - starts[-1] >= min_length:
            starts.append(int(r))
    return list(zip(starts[:-1], starts[1:]))


def normalize_cycle(signal, n_samples: int = THESIS_SAMPLES) -> np.ndarray:
    """Resample one cycle (T,) or (T, k) to n_samples points over 0..100 % by cubic spline."""
    y = np.asarray(signal, dtype=float)
    if len(y) < 4:
        raise ValueError(f"signal: a cycle needs at least 4 samples, got {len(y)}")
    t = np.linspace(0.0, 1.0, len(y))
    return CubicSpline(t, y, axis=0)(np.linspace(0.0, 1.0, n_samples))


def normalize_cycles(signal, cycles, n_samples: int = THESIS_SAMPLES) -> np.ndarray:
    """(n_cycles, n_samples[, k]) array of the normalised cycles of `signal`."""
    y = np.asarray(signal, dtype=float)
    if not cycles:
        raise ValueError("cycles: no gait cycles to normalise")
    return np.stack([normalize_cycle(y[start:stop + 1], n_samples) for start, stop in cycles])


@dataclass(frozen=True)
class CurveSummary:
    mean: np.ndarray
    sd: np.ndarray
    n_cycles: int


def mean_sd(curves) -> CurveSummary:
    """Mean and sample standard deviation (n - 1, like MATLAB's std) across cycles."""
    c = np.asarray(curves, dtype=float)
    return CurveSummary(c.mean(axis=0), c.std(axis=0, ddof=1) if len(c) > 1 else np.zeros(c.shape[1:]),
                        len(c))


def max_clearance_table(curves_by_condition: dict[str, np.ndarray]) -> list[dict]:
    """Rows of Table 4.1: mean and SD (mm) of each cycle's maximum clearance per condition."""
    rows = []
    for name, curves in curves_by_condition.items():
        peaks = np.max(np.asarray(curves, dtype=float), axis=1) * 1000.0
        sd = float(np.std(peaks, ddof=1)) if len(peaks) > 1 else 0.0
        rows.append({"condition": name, "mean_mm": float(np.mean(peaks)), "sd_mm": sd,
                     "n_cycles": int(len(peaks))})
    return rows


def clearance_curves(toe, treadmill_markers, *, n_samples: int = THESIS_SAMPLES,
                     up=(0.0, 0.0, 1.0), threshold: float | None = None) -> np.ndarray:
    """Toe clearance, segmented into cycles and normalised: (n_cycles, n_samples), metres."""
    clearance = toe_clearance(toe, treadmill_markers, up)
    return normalize_cycles(clearance, segment_cycles(clearance, threshold=threshold), n_samples)


# ---------------------------------------------------------------- overground walking (no treadmill markers)

def _height_and_progress(marker, up) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Height along `up`, horizontal position, and the unit direction of travel of a marker (T, 3)."""
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    height = marker @ up
    horizontal = marker - np.outer(height, up)
    travel = horizontal[-1] - horizontal[0]
    norm = np.linalg.norm(travel)
    direction = travel / norm if norm > 1e-9 else np.zeros(3)
    return height, horizontal @ direction, direction


def floor_line(heel, up=(0.0, 0.0, 1.0), stance_quantile: float = 30.0) -> tuple[float, float, np.ndarray]:
    """The floor under an overground walk as (height at progress 0, slope, direction of travel).

    A line is fitted to the heel's height against its progress along the walk, three times over, each
    time through the samples whose residual is in the lowest `stance_quantile` percent: the heel is on
    the floor for most of stance (about 60 % of a cycle), so these are stance samples. Overground the
    stance points lie along one line, so a slope across the walk cannot be seen and is taken as level;
    a walk with under 5 cm of travel (a treadmill) gets a level floor.
    """
    heel = _positions(heel, "heel")
    height, progress, direction = _height_and_progress(heel, up)
    ok = np.isfinite(height)
    if not ok.any():
        raise ValueError("heel: no finite positions to place the floor")
    if np.ptp(progress[ok]) < 0.05:
        return float(np.percentile(height[ok], stance_quantile / 2)), 0.0, direction
    mask = ok
    for _ in range(3):
        slope, offset = np.polyfit(progress[mask], height[mask], 1)
        residual = height - (offset + slope * progress)
        mask = ok & (residual <= np.percentile(residual[ok], stance_quantile))
    return float(offset), float(slope), direction


def height_above_floor(marker, floor: tuple[float, float, np.ndarray], up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Distance (m) of each position (T, 3) above the floor line of `floor_line`."""
    offset, slope, direction = floor
    height, _, _ = _height_and_progress(_positions(marker, "marker"), up)
    unit_up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    marker = np.asarray(marker, dtype=float)
    progress = (marker - np.outer(height, unit_up)) @ direction
    return (height - (offset + slope * progress)) / np.sqrt(1.0 + slope * slope)


def heel_strikes(heel, rate_hz: float, up=(0.0, 0.0, 1.0), *, threshold: float | None = None,
                 min_stride_s: float = 0.4, min_swing_m: float = 0.01,
                 landing_speed: float = 0.05) -> np.ndarray:
    """Frames of heel strike, from the heel marker's trajectory alone.

    The rule: the heel's height above the floor (`floor_line`) falls through `threshold` (default: 20 %
    of the way from its 5th to its 95th percentile, the mirror of `segment_cycles`'s toe-off rule);
    the strike is the first frame after that, within 0.2 s, where the heel has stopped descending
    (downward speed below `landing_speed`, m/s), else the crossing itself. A fall within
    `min_stride_s` of the previous strike is a bounce and is dropped. A heel that rises less than
    `min_swing_m` (5th-95th percentile) has no swing to find, and is refused.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: must be > 0, got {rate_hz}")
    height = height_above_floor(heel, floor_line(heel, up), up)
    if threshold is None:
        lo, hi = np.nanpercentile(height, [5, 95])
        if not hi - lo >= min_swing_m:
            raise ValueError(f"heel: rises only {1000 * (hi - lo):.3g} mm (5th-95th percentile), "
                             "no swing phase to find heel strikes in")
        threshold = lo + 0.2 * (hi - lo)
    below = height <= threshold
    falls = np.flatnonzero(~below[:-1] & below[1:]) + 1
    landed = np.gradient(height, 1.0 / rate_hz) >= -landing_speed
    horizon = max(1, int(round(0.2 * rate_hz)))
    strikes: list[int] = []
    for f in falls:
        after = np.flatnonzero(landed[f:f + horizon])
        if not len(after) and f + horizon > len(height):
            continue  # the recording ends before this landing
        f = int(f + after[0]) if len(after) else int(f)
        if not strikes or f - strikes[-1] >= min_stride_s * rate_hz:
            strikes.append(f)
    return np.asarray(strikes, dtype=int)


def overground_clearance_curves(toe, heel, rate_hz: float, *, n_samples: int = THESIS_SAMPLES,
                                up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Toe clearance over the floor of `floor_line`, cut at `heel_strikes` and normalised:
    (n_cycles, n_samples) metres. Cycles run heel strike to heel strike (stance first, then swing),
    the clinical convention; the treadmill pipeline starts its cycles at toe-off."""
    toe, heel = _positions(toe, "toe"), _positions(heel, "heel")
    if len(toe) != len(heel):
        raise ValueError(f"toe and heel: need the same frames, got {len(toe)} and {len(heel)}")
    strikes = heel_strikes(heel, rate_hz, up)
    clearance = height_above_floor(toe, floor_line(heel, up), up)
    cycles = [(int(a), int(b)) for a, b in zip(strikes[:-1], strikes[1:])]
    return normalize_cycles(clearance, cycles, n_samples)
