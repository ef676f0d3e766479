"""Feature vectors for the interaction library's search: patient descriptors and trajectory shape.

A library row's vector is [descriptor block, trajectory block]; Euclidean distance between vectors
is descriptor distance plus trajectory dissimilarity (both blocks are scaled to comparable size).
- descriptors: age-band midpoint, affected side, ICD-10 chapter and 3-character category,
  normalised impairment scores (missing scores sit mid-scale);
- trajectory: the hand path resampled at `N_POINTS` evenly spaced times, relative to its start (m),
  plus path length (m), log10 duration (s) and peak speed (m/s).
"""

from __future__ import annotations

import hashlib

import numpy as np

from studio.clinic.models import AFFECTED_SIDES

N_POINTS = 16
TRAJECTORY_DIM = 3 * N_POINTS + 3
# score name -> full scale (the score is divided by it)
IMPAIRMENT_SCALES = {"fugl_meyer_ue": 66.0, "action_research_arm_test": 57.0, "box_and_blocks": 150.0,
                     "modified_ashworth": 4.0}
_CATEGORY_BUCKETS = 16
DESCRIPTOR_DIM = 1 + len(AFFECTED_SIDES) + 26 + _CATEGORY_BUCKETS + len(IMPAIRMENT_SCALES)
DESCRIPTOR_WEIGHT = 0.5  # a different side or diagnosis chapter weighs about as much as a 0.35 m path difference


def age_midpoint(age_band: str) -> float:
    if age_band.endswith("+"):
        return float(age_band[:-1]) + 5.0
    low, high = age_band.split("-")
    return (float(low) + float(high) + 1.0) / 2.0


def descriptor_features(descriptors: dict) -> np.ndarray:
    """(DESCRIPTOR_DIM,) float32 for {age_band, affected_side, diagnosis_code, impairment}."""
    v = np.zeros(DESCRIPTOR_DIM, dtype=np.float64)
    v[0] = age_midpoint(descriptors["age_band"]) / 100.0
    i = 1
    side = descriptors.get("affected_side", "none")
    v[i + (AFFECTED_SIDES.index(side) if side in AFFECTED_SIDES else 3)] = 1.0
    i += len(AFFECTED_SIDES)
    code = str(descriptors.get("diagnosis_code", "")).upper()
    if code[:1].isalpha():
        v[i + ord(code[0]) - ord("A")] = 1.0
    i += 26
    if len(code) >= 3:  # a stable bucket per 3-character category (I63, S42, ...)
        v[i + hashlib.sha256(code[:3].encode()).digest()[0] % _CATEGORY_BUCKETS] = 1.0
    i += _CATEGORY_BUCKETS
    scores = descriptors.get("impairment", {}) or {}
    for name, scale in IMPAIRMENT_SCALES.items():
        value = scores.get(name)
        v[i] = float(np.clip(float(value) / scale, 0.0, 1.0)) if isinstance(value, (int, float)) else 0.5
        i += 1
    return (DESCRIPTOR_WEIGHT * v).astype(np.float32)


def trajectory_features(time_s: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(TRAJECTORY_DIM,) float32 for a path `positions` (N, 3) in m sampled at `time_s` (N,) in s."""
    t = np.asarray(time_s, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64).reshape(len(t), -1)[:, :3]
    if len(t) < 2 or not np.all(np.isfinite(p)) or t[-1] <= t[0]:
        raise ValueError("trajectory: needs at least 2 finite samples over a positive duration")
    u = np.linspace(t[0], t[-1], N_POINTS)
    resampled = np.column_stack([np.interp(u, t, p[:, k]) for k in range(p.shape[1])])
    resampled -= resampled[0]
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    dt = np.diff(t)
    speed = steps[dt > 0] / dt[dt > 0]
    summary = [steps.sum(), np.log10(t[-1] - t[0]), float(np.percentile(speed, 99)) if speed.size else 0.0]
    return np.concatenate([resampled.ravel(), summary]).astype(np.float32)


def vector_bytes(vector: np.ndarray) -> bytes:
    return np.asarray(vector, dtype="<f4").tobytes()


def vector_from_bytes(data: bytes) -> np.ndarray:
    return np.frombuffer(data, dtype="<f4")
