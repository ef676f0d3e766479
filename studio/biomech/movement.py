"""Movement-quality metrics of one reach or trial, from sampled positions and forces.

The therapist's progress view trends these across sessions (thesis 8.2; DESIGN.md `studio/dashboard`).
Every function takes samples as rows (`(N, D)` positions in m, forces in N) and a sample rate in Hz,
and returns SI values.

- `sparc`: spectral arc length of the speed profile (Balasubramanian, Melendez-Calderon, Roby-Brami
  & Burdet 2015, "On the analysis of movement smoothness", J NeuroEng Rehabil 12:112), with the
  paper's defaults: zero padding to 2**(ceil(log2 N) + 4) points, cut-off 10 Hz, amplitude threshold
  0.05 of the peak magnitude. Smoother movements are closer to 0; a minimum-jerk reach gives about
  -1.40, added sub-movements push it more negative.
- `path_length_ratio`: travelled path over the straight line from start to end (1 for a straight
  reach).
- `movement_time`: from the first to the last sample whose speed is at least a fraction of the peak
  (5 % by default).
- `range_of_motion`: per-axis extent (max - min) of the positions.
- `force_summary`: peak and mean magnitude of a force signal.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _samples(positions, name: str = "positions") -> np.ndarray:
    x = np.asarray(positions, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or len(x) < 2:
        raise ValueError(f"{name}: must be an (N, D) array with N >= 2 samples, got shape {np.shape(positions)}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: must be finite (found NaN or inf)")
    return x


def _rate(rate_hz: float) -> float:
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz: must be a finite number > 0, got {rate_hz}")
    return float(rate_hz)


def speed(positions, rate_hz: float) -> np.ndarray:
    """Speed (m/s) at every sample: the norm of the central-difference velocity, shape (N,)."""
    x = _samples(positions)
    return np.linalg.norm(np.gradient(x, 1.0 / _rate(rate_hz), axis=0), axis=1)


def sparc(speed_profile, rate_hz: float, pad_level: int = 4, cutoff_hz: float = 10.0,
          amplitude_threshold: float = 0.05) -> float:
    """Spectral arc length (dimensionless, <= 0) of a speed profile sampled at `rate_hz`.

    The magnitude spectrum is normalised to its peak and cut at the last frequency below `cutoff_hz`
    whose magnitude is at least `amplitude_threshold` (the adaptive cut-off of the 2015 paper); the
    arc length is taken over frequencies normalised by that band.
    """
    v = np.asarray(speed_profile, dtype=float).ravel()
    if len(v) < 2 or not np.all(np.isfinite(v)):
        raise ValueError("speed_profile: must hold at least 2 finite samples")
    if not np.any(v):
        raise ValueError("speed_profile: is zero everywhere (no movement to measure)")
    fs = _rate(rate_hz)
    n_fft = int(2 ** (np.ceil(np.log2(len(v))) + pad_level))
    freq = np.arange(n_fft) * (fs / n_fft)
    magnitude = np.abs(np.fft.fft(v, n_fft))
    magnitude /= magnitude.max()
    band = freq <= cutoff_hz
    freq, magnitude = freq[band], magnitude[band]
    above = np.flatnonzero(magnitude >= amplitude_threshold)
    freq, magnitude = freq[above[0]:above[-1] + 1], magnitude[above[0]:above[-1] + 1]
    if len(freq) < 2:
        return 0.0
    df = np.diff(freq) / (freq[-1] - freq[0])
    return float(-np.sum(np.sqrt(df ** 2 + np.diff(magnitude) ** 2)))


def path_length(positions) -> float:
    """Length (m) of the polyline through the samples."""
    return float(np.linalg.norm(np.diff(_samples(positions), axis=0), axis=1).sum())


def path_length_ratio(positions) -> float:
    """Travelled path over the straight start-to-end distance (>= 1; 1 for a straight reach)."""
    x = _samples(positions)
    chord = float(np.linalg.norm(x[-1] - x[0]))
    if chord <= 1e-9:
        raise ValueError("positions: start and end coincide, so the path-length ratio is undefined")
    return path_length(x) / chord


def movement_time(positions, rate_hz: float, threshold: float = 0.05) -> float:
    """Seconds between the first and the last sample whose speed is >= `threshold` x peak speed."""
    if not 0 < threshold < 1:
        raise ValueError(f"threshold: must be between 0 and 1 (a fraction of the peak speed), got {threshold}")
    v = speed(positions, rate_hz)
    if v.max() <= 0:
        return 0.0
    moving = np.flatnonzero(v >= threshold * v.max())
    return float((moving[-1] - moving[0]) / _rate(rate_hz))


def range_of_motion(positions) -> np.ndarray:
    """Per-axis extent (max - min) of the samples, shape (D,), in the samples' unit."""
    x = _samples(positions)
    return x.max(axis=0) - x.min(axis=0)


@dataclass(frozen=True)
class ForceSummary:
    """Peak and mean magnitude (N) of a force signal."""

    peak_n: float
    mean_n: float


def force_summary(forces) -> ForceSummary:
    """Peak and mean of |F| over the samples (`(N, D)` forces in N)."""
    magnitude = np.linalg.norm(_samples(forces, "forces"), axis=1)
    return ForceSummary(float(magnitude.max()), float(magnitude.mean()))


def minimum_jerk(start, end, duration_s: float, rate_hz: float) -> np.ndarray:
    """Positions of a minimum-jerk reach (Flash & Hogan 1985) from `start` to `end`, shape (N, D)."""
    start, end = np.atleast_1d(np.asarray(start, float)), np.atleast_1d(np.asarray(end, float))
    tau = np.linspace(0.0, 1.0, int(round(duration_s * _rate(rate_hz))) + 1)[:, None]
    return start + (end - start) * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5)
