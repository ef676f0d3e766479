"""Goal scoring on signals: pure functions over arrays (samples are rows), so a recorded session scores
exactly like a simulated one, plus helpers that read those signals from MuJoCo.

- paint coverage: an occupancy grid over the paintable face; a cell is painted once a roller sample
  with normal force >= min_force_n covers its centre with the roller's footprint (width x height).
- drawer opening: the largest opening reached, against the goal's distance.
- crate transfers: the carried object's height switches between support levels with hysteresis (a
  level is entered after staying `dwell_s` within `band_m` of its height, and kept until another
  level is entered); each entry of `to` after `from` counts once.
- bar hold: the longest continuous time the bar stays within tolerance of the target angle.
- gait steps: swings of the toe (height above `contact_m + hysteresis_m` until back below
  `contact_m`), each counted when its peak clearance reaches the goal's minimum.

Each scorer returns a `GoalScore(progress in [0, 1], done, details)`.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DEFAULT_CELL_M = 0.01


@dataclass
class GoalScore:
    progress: float  # 0..1 towards the goal
    done: bool
    details: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"progress": round(float(self.progress), 6), "done": bool(self.done),
                **{k: _plain(v) for k, v in self.details.items()}}


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, float):
        return round(value, 6)
    return value


def _rows(array, width: int, name: str) -> np.ndarray:
    arr = np.asarray(array, dtype=float)
    if arr.size == 0:
        return arr.reshape(0, width)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name}: must have shape (N, {width}), got {arr.shape}")
    return arr


def _series(array, name: str) -> np.ndarray:
    arr = np.asarray(array, dtype=float).ravel()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite numbers")
    return arr


# ---------------------------------------------------------------- paint coverage

class CoverageGrid:
    """An occupancy grid over a rectangular face of `size` = (width, height) m, face-centred
    coordinates (u along the width, v up). `add` paints samples; `fraction` is the painted share."""

    def __init__(self, size: tuple[float, float], footprint: tuple[float, float], cell_m: float = DEFAULT_CELL_M):
        width, height = float(size[0]), float(size[1])
        if not (width > 0 and height > 0 and cell_m > 0):
            raise ValueError("face size and cell size must be > 0")
        self.size, self.footprint, self.cell_m = (width, height), (float(footprint[0]), float(footprint[1])), cell_m
        self.nx, self.ny = max(1, math.ceil(width / cell_m - 1e-9)), max(1, math.ceil(height / cell_m - 1e-9))
        self.painted = np.zeros((self.ny, self.nx), dtype=bool)
        # cell centres, from the face's lower-left corner
        self._u = (np.arange(self.nx) + 0.5) * (width / self.nx) - width / 2
        self._v = (np.arange(self.ny) + 0.5) * (height / self.ny) - height / 2
        self._u_list, self._v_list = self._u.tolist(), self._v.tolist()

    def add(self, points_uv, forces_n, min_force_n: float) -> None:
        """Paint with samples at `points_uv` (N, 2) m pressing with `forces_n` (N,) N."""
        points = _rows(points_uv, 2, "points_uv")
        forces = _series(forces_n, "forces_n")
        if len(forces) != len(points):
            raise ValueError("forces_n: must have one value per point")
        pressed = points[forces >= min_force_n]
        if not len(pressed):
            return
        fw, fh = self.footprint[0] / 2, self.footprint[1] / 2
        # index range of cell centres inside each footprint: [i0, i1) in u, [j0, j1) in v
        i0 = np.searchsorted(self._u, pressed[:, 0] - fw - 1e-12, side="left")
        i1 = np.searchsorted(self._u, pressed[:, 0] + fw + 1e-12, side="right")
        j0 = np.searchsorted(self._v, pressed[:, 1] - fh - 1e-12, side="left")
        j1 = np.searchsorted(self._v, pressed[:, 1] + fh + 1e-12, side="right")
        keep = (i1 > i0) & (j1 > j0)
        # 2-D difference array: +1/-1 at the rectangles' corners, then a cumulative sum
        diff = np.zeros((self.ny + 1, self.nx + 1), dtype=np.int64)
        for a, b in ((j0, i0), (j1, i1)):
            np.add.at(diff, (a[keep], b[keep]), 1)
        for a, b in ((j0, i1), (j1, i0)):
            np.add.at(diff, (a[keep], b[keep]), -1)
        self.painted |= np.cumsum(np.cumsum(diff, axis=0), axis=1)[:-1, :-1] > 0

    def paint(self, u: float, v: float) -> None:
        """Paint one pressing sample at face coordinates (u, v) m: the cells whose centres lie in
        the footprint around it (as `add`, without arrays: cheap enough for every 1 kHz tick)."""
        fw, fh = self.footprint[0] / 2, self.footprint[1] / 2
        i0, i1 = bisect_left(self._u_list, u - fw - 1e-12), bisect_right(self._u_list, u + fw + 1e-12)
        j0, j1 = bisect_left(self._v_list, v - fh - 1e-12), bisect_right(self._v_list, v + fh + 1e-12)
        if i1 > i0 and j1 > j0:
            self.painted[j0:j1, i0:i1] = True

    @property
    def fraction(self) -> float:
        return float(self.painted.mean())


def paint_coverage(points_uv, forces_n, face_size, footprint, min_force_n: float, min_fraction: float,
                   cell_m: float = DEFAULT_CELL_M) -> GoalScore:
    """Coverage of a face of `face_size` (w, h) m by roller samples (see `CoverageGrid`)."""
    grid = CoverageGrid(face_size, footprint, cell_m)
    grid.add(points_uv, forces_n, min_force_n)
    return coverage_score(grid, min_fraction)


def coverage_score(grid: CoverageGrid, min_fraction: float) -> GoalScore:
    fraction = grid.fraction
    progress = 1.0 if min_fraction <= 0 else min(1.0, fraction / min_fraction)
    return GoalScore(progress, fraction >= min_fraction, {"coverage": fraction, "cells": int(grid.painted.size)})


# ---------------------------------------------------------------- drawer

def drawer_score(max_opening_m: float, final_opening_m: float, min_distance_m: float) -> GoalScore:
    return GoalScore(max(0.0, min(1.0, max_opening_m / min_distance_m)), max_opening_m >= min_distance_m,
                     {"max_opening_m": max_opening_m, "final_opening_m": final_opening_m})


def drawer_open(positions_m, min_distance_m: float) -> GoalScore:
    """`positions_m` (N,): the drawer's opening over time (0 = closed)."""
    pos = _series(positions_m, "positions_m")
    return drawer_score(float(pos.max()) if pos.size else 0.0, float(pos[-1]) if pos.size else 0.0, min_distance_m)


# ---------------------------------------------------------------- crate transfers

class LevelVisits:
    """The support level an object's height rests at, sample by sample, with hysteresis: a level is
    entered when the height stays within `band_m` of it for `dwell_s`, and kept until another level
    is entered. `add` returns the level just entered, else None. Fixed-size state."""

    def __init__(self, levels_m: dict[str, float], band_m: float = 0.03, dwell_s: float = 0.25):
        self.levels = [(name, float(h)) for name, h in levels_m.items()]
        self.band_m, self.dwell_s = float(band_m), float(dwell_s)
        self.reset()

    def reset(self) -> None:
        self.last: str | None = None
        self.candidate: str | None = None
        self.since = 0.0

    def add(self, t: float, height: float) -> str | None:
        near, best = None, math.inf
        for name, level in self.levels:  # the nearest level (the first of equals)
            dist = abs(level - height)
            if dist < best:
                near, best = name, dist
        if best > self.band_m:
            near = None
        if near != self.candidate:
            self.candidate, self.since = near, t
        if self.candidate is not None and t - self.since >= self.dwell_s and self.last != self.candidate:
            self.last = self.candidate
            return self.candidate
        return None


def level_sequence(times_s, heights_m, levels_m: dict[str, float], band_m: float = 0.03,
                   dwell_s: float = 0.25) -> list[str]:
    """The support levels the object rests at, in order, with hysteresis (see `LevelVisits`):
    carrying it past a level does not count."""
    t, heights = _series(times_s, "times_s"), _series(heights_m, "heights_m")
    if len(t) != len(heights):
        raise ValueError("heights_m: must have one value per time")
    visits = LevelVisits(levels_m, band_m, dwell_s)
    entered = (visits.add(float(ti), float(h)) for ti, h in zip(t, heights))
    return [level for level in entered if level is not None]


def transfers_score(count: int, repetitions: int) -> GoalScore:
    return GoalScore(min(1.0, count / repetitions), count >= repetitions, {"transfers": count})


def crate_transfers(times_s, heights_m, from_height_m: float, to_height_m: float, repetitions: int,
                    band_m: float = 0.03, dwell_s: float = 0.25) -> GoalScore:
    """Count moves from the `from` level to the `to` level in the object's height signal (N,)
    (its base's height; see `level_sequence`)."""
    visits = level_sequence(times_s, heights_m, {"from": from_height_m, "to": to_height_m}, band_m, dwell_s)
    return transfers_score(sum(1 for a, b in zip(visits, visits[1:]) if a == "from" and b == "to"), repetitions)


# ---------------------------------------------------------------- bar hold

class LongestHold:
    """The longest continuous stretch of samples within `tolerance` of `target`, sample by sample;
    a stretch lasts from its first sample's time to the last one's. Fixed-size state."""

    def __init__(self, target: float, tolerance: float):
        self.target, self.tolerance = float(target), float(tolerance)
        self.reset()

    def reset(self) -> None:
        self.best = 0.0
        self.start: float | None = None

    def add(self, t: float, value: float) -> None:
        if abs(value - self.target) <= self.tolerance:
            if self.start is None:
                self.start = t
            if t - self.start > self.best:
                self.best = t - self.start
        else:
            self.start = None


def bar_hold_score(longest_hold_s: float, seconds: float) -> GoalScore:
    return GoalScore(min(1.0, longest_hold_s / seconds), longest_hold_s >= seconds, {"longest_hold_s": longest_hold_s})


def bar_hold(times_s, angles_rad, angle_rad: float, tolerance_rad: float, seconds: float) -> GoalScore:
    """Longest continuous stretch of `angles_rad` (N,) within tolerance of `angle_rad` (see `LongestHold`)."""
    t, a = _series(times_s, "times_s"), _series(angles_rad, "angles_rad")
    if len(t) != len(a):
        raise ValueError("angles_rad: must have one value per time")
    hold = LongestHold(angle_rad, tolerance_rad)
    for ti, ai in zip(t.tolist(), a.tolist()):
        hold.add(ti, ai)
    return bar_hold_score(hold.best, seconds)


# ---------------------------------------------------------------- gait

class Swings:
    """Swings of one toe, sample by sample: a swing starts above `contact_m + hysteresis_m` and ends
    back below `contact_m`; `add` returns its peak height when one ends, else None."""

    def __init__(self, contact_m: float = 0.01, hysteresis_m: float = 0.005):
        self.contact_m, self.hysteresis_m = float(contact_m), float(hysteresis_m)
        self.reset()

    def reset(self) -> None:
        self.in_swing, self.peak = False, 0.0

    def add(self, height: float) -> float | None:
        if not self.in_swing:
            if height > self.contact_m + self.hysteresis_m:
                self.in_swing, self.peak = True, height
            return None
        if height > self.peak:
            self.peak = height
        if height < self.contact_m:
            self.in_swing = False
            return float(self.peak)
        return None


def swings(toe_heights_m, contact_m: float = 0.01, hysteresis_m: float = 0.005) -> list[float]:
    """Peak toe height of each complete swing in a toe-height signal (N,) (height above the belt)."""
    h = _series(toe_heights_m, "toe_heights_m")
    counter = Swings(contact_m, hysteresis_m)
    peaks = (counter.add(value) for value in h.tolist())
    return [p for p in peaks if p is not None]


def gait_score(peaks: int, good: int, peak_sum_m: float, steps: int) -> GoalScore:
    """The gait goal's score from its swing counts: `good` of `peaks` swings cleared the minimum."""
    return GoalScore(min(1.0, good / steps), good >= steps,
                     {"steps": peaks, "steps_with_clearance": good,
                      "mean_peak_clearance_m": peak_sum_m / peaks if peaks else 0.0})


def gait_steps(toe_heights_m, steps: int, min_toe_clearance_m: float, contact_m: float = 0.01,
               hysteresis_m: float = 0.005) -> GoalScore:
    """Steps (complete swings) whose peak toe clearance reaches `min_toe_clearance_m`. `toe_heights_m`
    is (N,) for one foot or (N, F) for several (each column scored, the counts added)."""
    arr = np.asarray(toe_heights_m, dtype=float)
    columns = arr.reshape(len(arr), -1).T if arr.ndim > 1 else [arr]
    peaks = [p for col in columns for p in swings(col, contact_m, hysteresis_m)]
    good = sum(1 for p in peaks if p >= min_toe_clearance_m)
    return gait_score(len(peaks), good, float(np.sum(peaks)) if peaks else 0.0, steps)


# ---------------------------------------------------------------- signals from MuJoCo

def contact_samples(model, data, geoms_a: set[int], geoms_b: set[int]) -> tuple[np.ndarray, np.ndarray]:
    """World contact points (k, 3) and normal forces (k,) N of the active contacts between a geom in
    `geoms_a` and one in `geoms_b`."""
    import mujoco

    points, forces = [], []
    wrench = np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        g1, g2 = int(contact.geom[0]), int(contact.geom[1])
        if not ((g1 in geoms_a and g2 in geoms_b) or (g2 in geoms_a and g1 in geoms_b)):
            continue
        mujoco.mj_contactForce(model, data, i, wrench)
        points.append(contact.pos.copy())
        forces.append(abs(wrench[0]))  # the contact frame's first axis is the normal
    if not points:
        return np.zeros((0, 3)), np.zeros(0)
    return np.array(points), np.array(forces)


def face_coordinates(points_world, face_frame_world: np.ndarray) -> np.ndarray:
    """(k, 3) world points -> (k, 2) face coordinates (u along the face's x, v along its y), m."""
    pts = _rows(points_world, 3, "points_world")
    local = (pts - face_frame_world[:3, 3]) @ face_frame_world[:3, :3]
    return local[:, :2]


def joint_value(model, data, joint: str) -> float:
    return float(data.qpos[model.jnt_qposadr[model.joint(joint).id]])


def body_height(model, data, body: str) -> float:
    return float(data.xpos[model.body(body).id][2])


# ---------------------------------------------------------------- in words

def describe(goal, score: dict) -> str:
    """One line a therapist reads: what was reached against the goal, e.g. "drawer opened up to
    18.3 cm of the 28 cm goal". `goal` is the document's goal (a dict or its typed `GoalSpec`),
    `score` a `GoalScore.to_json()`; the words come from the goal's type (`tasks.goals`)."""
    from tasks.goals.registry import goal_type

    kind = goal_type(goal["type"] if isinstance(goal, dict) else goal.type)
    return kind.describe(kind.spec.from_json(goal) if isinstance(goal, dict) else goal, score)
