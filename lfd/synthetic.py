"""Synthetic demonstrations with known properties, for tests, benchmarks and examples.

- `minimum_jerk`: the minimum-jerk profile (Flash & Hogan 1985) of a point-to-point reach: it
  starts and ends at rest, which is what a real reach (and the LASA handwriting set) looks like.
- `lasa_like`: handwriting-like 2-D shapes in the manner of the LASA set that Khansari-Zadeh and
  Billard (2011) learn SEDS from: about 7 demonstrations per shape, each a smooth variation of the
  shape, drawn with a minimum-jerk speed profile, every one ending at rest at the origin.
Positions in m, velocities in m/s (finite differences of the sampled positions, as a recording gives).
"""

from __future__ import annotations

import numpy as np

from lfd.errors import LfdInputError


def minimum_jerk(tau: np.ndarray) -> np.ndarray:
    """Progress 10 tau^3 - 15 tau^4 + 6 tau^5 (0 to 1) at normalised times tau in [0, 1]."""
    tau = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


def _path(shape: str, u: np.ndarray) -> np.ndarray:
    """The shape's path (N, 2) at progress u in [0, 1], scaled to about 1, ending at (0, 0)."""
    r = 1 - u
    if shape == "angle":  # down, then across: a corner
        return np.stack([np.where(u < 0.5, -1.0, -2 * r), np.where(u < 0.5, 1 - 2 * u, 0.0)], axis=1)
    if shape == "arc":  # half a circle
        return np.stack([0.5 * np.cos(np.pi * r) - 0.5, 0.5 * np.sin(np.pi * r)], axis=1)
    if shape == "sine":  # a wave along x
        return np.stack([-r, 0.3 * np.sin(2 * np.pi * u)], axis=1)
    if shape == "spiral":  # one and a half turns inward
        return np.stack([r * np.cos(3 * np.pi * u), r * np.sin(3 * np.pi * u)], axis=1)
    raise LfdInputError(f"shape: must be one of {', '.join(LASA_LIKE_SHAPES)}, got {shape!r}")


LASA_LIKE_SHAPES = ("angle", "arc", "sine", "spiral")


def lasa_like(shape: str, n_demonstrations: int = 7, *, size_m: float = 0.2, samples: int = 200,
              seed: int = 0) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """(times [(T,)], positions [(T, 2)], velocities [(T, 2)]) of `n_demonstrations` drawings of
    `shape` (one of LASA_LIKE_SHAPES), each `size_m` across, lasting 2 to 4 s, ending at rest at
    the origin. Each drawing differs by a random start offset and a smooth bend that fade out
    towards the end."""
    rng = np.random.default_rng(seed)
    times, positions, velocities = [], [], []
    for _ in range(n_demonstrations):
        duration = rng.uniform(2.0, 4.0)
        t = np.linspace(0.0, duration, samples)
        u = minimum_jerk(t / duration)
        bend = np.outer(np.sin(np.pi * rng.uniform(0.5, 1.5) * u) * (1 - u), rng.normal(0, 0.08, 2))
        offset = np.outer(1 - u, rng.normal(0, 0.1, 2))
        x = (_path(shape, u) + bend + offset) * size_m
        times.append(t)
        positions.append(x)
        velocities.append(np.gradient(x, t, axis=0))
    return times, positions, velocities


def minimum_jerk_reaches(starts, target, duration_s: float = 1.5, samples: int = 150):
    """(times [(T,)], positions [(T, D)], velocities [(T, D)]) of straight minimum-jerk reaches
    from each of starts (M, D) to one target (D,)."""
    starts, target = np.atleast_2d(np.asarray(starts, dtype=np.float64)), np.asarray(target, dtype=np.float64)
    t = np.linspace(0.0, duration_s, samples)
    s = minimum_jerk(t / duration_s)[:, None]
    positions = [start + s * (target - start) for start in starts]
    return [t] * len(positions), positions, [np.gradient(x, t, axis=0) for x in positions]
