"""The arm-posture comparison of thesis ch. 7 (robot-AR task vs the real-world task).

The hand position is the independent variable; the hand-to-elbow (H2E = hand - elbow) and
elbow-to-shoulder (E2S = elbow - shoulder) displacements are compared between conditions:

- `whole_dataset_test`: the robot recording is down-sampled evenly per trial (thesis: 1000
  points, 200 per trial); each kept robot hand position is matched to its nearest real hand
  position and the displacements at the matches form the real sample (Appendix E: kstest3d of
  the NN-matched physical data against the robot-AR data).
- `voxel_analysis`: a grid of `voxel` spacing (25 mm) spans the hand positions of both
  recordings; each point joins its nearest grid point; a cluster keeps at most 2000 points
  nearest its centre, is measurable when both conditions have >= 20 points and every one of
  the four displacement sets has more than 4 unique points, and is similar when its
  significance is below 95 % (p > 0.05; when the table look-up extrapolates outside
  0..100 %, Zn is compared with the tabulated 95 % critical value instead). Invalid clusters count as dissimilar, as in the
  thesis, but the percentage similar is over measurable clusters.

Significance is the thesis's table look-up by default, or permutation p-values from joint
relabellings of whole trials (or frames) across conditions, giving per-voxel p-values, a
max-statistic family-wise (FWER) adjustment and Benjamini-Hochberg FDR adjustment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import false_discovery_control

from studio.biomech.ff import (PERMUTATION_BLOCK, PreparedSample, check_permutations, fasano_franceschini,
                               smallest_attainable_p)
from studio.biomech.significance import table_verdict

DISPLACEMENTS = ("h2e", "e2s")


@dataclass(frozen=True)
class ArmRecording:
    """Hand, elbow and shoulder positions (N, 3) in metres, with a trial label per frame."""

    hand: np.ndarray
    elbow: np.ndarray
    shoulder: np.ndarray
    trial: np.ndarray

    def __post_init__(self):
        n = None
        for name in ("hand", "elbow", "shoulder"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.ndim != 2 or arr.shape[1] != 3:
                raise ValueError(f"{name}: must be an (N, 3) array, got shape {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}: positions must be finite")
            n = len(arr) if n is None else n
            if len(arr) != n:
                raise ValueError(f"{name}: has {len(arr)} rows, expected {n} like hand")
            object.__setattr__(self, name, arr)
        trial = np.asarray(self.trial).ravel()
        if len(trial) != n:
            raise ValueError(f"trial: has {len(trial)} labels, expected {n}")
        object.__setattr__(self, "trial", trial)

    def __len__(self) -> int:
        return len(self.hand)

    def displacement(self, which: str) -> np.ndarray:
        if which == "h2e":
            return self.hand - self.elbow
        if which == "e2s":
            return self.elbow - self.shoulder
        raise ValueError(f"which: must be one of {DISPLACEMENTS}, got {which!r}")

    def take(self, index) -> "ArmRecording":
        return ArmRecording(self.hand[index], self.elbow[index], self.shoulder[index],
                            self.trial[index])


def downsample_per_trial(recording: ArmRecording, total: int) -> np.ndarray:
    """Indices keeping about `total` frames, the same evenly spaced number from each trial."""
    trials = list(dict.fromkeys(recording.trial.tolist()))
    per_trial = max(1, total // len(trials))
    keep = []
    for t in trials:
        idx = np.flatnonzero(recording.trial == t)
        if len(idx) > per_trial:
            idx = idx[np.round(np.linspace(0, len(idx) - 1, per_trial)).astype(int)]
        keep.append(idx)
    return np.concatenate(keep)


def nearest_neighbour_match(reference_hand: np.ndarray, query_hand: np.ndarray) -> np.ndarray:
    """Index into `reference_hand` of the nearest position to each query position."""
    return cKDTree(reference_hand).query(query_hand)[1]


def _table_or_flag(n1: int, n2: int, zn: float, cc: float, alpha: float = 0.05) -> dict:
    """The thesis table's verdict; `significance_percent` only when inside the tables."""
    verdict = table_verdict(n1 * n2 / (n1 + n2), zn, cc, alpha).to_dict()
    verdict["significance_percent"] = verdict.pop("table_significance_percent")
    return verdict


def whole_dataset_test(real: ArmRecording, robot: ArmRecording, *, max_points: int = 1000,
                       convention: str = "thesis", permutations: int = 0,
                       seed: int | None = None, alpha: float = 0.05) -> dict:
    """Thesis 7.4's first test: NN-matched displacements over the whole workspace."""
    if int(max_points) != max_points or max_points < 2:
        raise ValueError(f"max_points: must be an integer >= 2, got {max_points}")
    robot_kept = robot.take(downsample_per_trial(robot, max_points))
    matched = real.take(nearest_neighbour_match(real.hand, robot_kept.hand))
    out = {"n_real": len(matched), "n_robot": len(robot_kept), "alpha": alpha}
    for which in DISPLACEMENTS:
        r = fasano_franceschini(matched.displacement(which), robot_kept.displacement(which),
                                convention=convention, permutations=permutations, seed=seed)
        entry = r.to_dict() | _table_or_flag(r.n1, r.n2, r.Zn, r.correlation, alpha)
        entry["similar"] = _is_similar(entry, alpha)
        out[which] = entry
    return out


def _is_similar(entry: dict, alpha: float) -> bool:
    if entry.get("p_value") is not None:
        return entry["p_value"] > alpha
    return bool(entry.get("table_similar", False))


# ---------------------------------------------------------------- voxels

@dataclass
class Voxel:
    index: tuple[int, int, int]
    centre: np.ndarray
    n_robot: int
    n_real: int
    measurable: bool
    results: dict = field(default_factory=dict)  # "h2e"/"e2s" -> statistics and verdicts

    def to_dict(self) -> dict:
        return {"index": list(self.index), "centre_m": self.centre.tolist(),
                "n_robot": self.n_robot, "n_real": self.n_real, "measurable": self.measurable,
                **{k: v for k, v in self.results.items()}}


@dataclass
class VoxelAnalysis:
    voxels: list[Voxel]
    settings: dict

    @property
    def measurable(self) -> list[Voxel]:
        return [v for v in self.voxels if v.measurable]

    def percent_similar(self, which: str) -> float:
        m = self.measurable
        if not m:
            return math.nan
        return 100.0 * sum(v.results[which]["similar"] for v in m) / len(m)

    def summary(self) -> dict:
        return {"n_voxels": len(self.voxels), "n_measurable": len(self.measurable),
                **{f"percent_similar_{w}": _none_if_nan(self.percent_similar(w))
                   for w in DISPLACEMENTS}, "settings": self.settings}

    def to_dict(self) -> dict:
        return {"summary": self.summary(), "voxels": [v.to_dict() for v in self.voxels]}

    def rows(self) -> list[dict]:
        """Flat rows (one per voxel) for CSV output."""
        out = []
        for v in self.voxels:
            row = {"i": v.index[0], "j": v.index[1], "k": v.index[2],
                   "x_m": v.centre[0], "y_m": v.centre[1], "z_m": v.centre[2],
                   "n_robot": v.n_robot, "n_real": v.n_real, "measurable": int(v.measurable)}
            for w in DISPLACEMENTS:
                res = v.results.get(w, {})
                for key in ("Zn", "D", "correlation", "significance_percent", "table_level",
                            "p_value", "p_adjusted", "similar"):
                    row[f"{w}_{key}"] = res.get(key)
            out.append(row)
        return out


def _none_if_nan(x: float):
    return None if isinstance(x, float) and math.isnan(x) else x


def voxel_grid(hand_positions: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid origin and per-axis point counts spanning the positions at multiples of `voxel`."""
    lo = np.floor(hand_positions.min(axis=0) / voxel) * voxel
    hi = np.ceil(hand_positions.max(axis=0) / voxel) * voxel
    return lo, np.round((hi - lo) / voxel).astype(int) + 1


def voxel_analysis(real: ArmRecording, robot: ArmRecording, *, voxel: float = 0.025,
                   min_points: int = 20, max_points: int = 2000, min_unique: int = 5,
                   convention: str = "thesis", permutations: int = 0,
                   permute_by: str = "trial", correction: str = "none", alpha: float = 0.05,
                   seed: int | None = None, progress: bool = False) -> VoxelAnalysis:
    """Voxel-wise Fasano-Franceschini comparison of H2E and E2S displacements.

    permutations = 0: significance from the thesis's tables (`similar` when < 95 %).
    permutations > 0: joint relabelling of trials (`permute_by="trial"`) or frames across the
    two conditions; per-voxel p-values and, with correction "fwer" (max statistic) or "fdr"
    (Benjamini-Hochberg), adjusted p-values decide `similar` (p_adjusted > alpha).
    """
    if not voxel > 0:
        raise ValueError(f"voxel: must be > 0 m, got {voxel}")
    permutations = check_permutations(permutations)
    if min_points < 2 or max_points < 2 * min_points:
        raise ValueError(f"min_points, max_points: need 2 <= min_points and 2 min_points <= "
                         f"max_points, got {min_points} and {max_points}")
    if correction not in ("none", "fwer", "fdr"):
        raise ValueError(f"correction: must be 'none', 'fwer' or 'fdr', got {correction!r}")
    if permute_by not in ("trial", "frame"):
        raise ValueError(f"permute_by: must be 'trial' or 'frame', got {permute_by!r}")
    if correction != "none" and permutations == 0:
        raise ValueError("correction: needs permutations > 0")
    hand = np.vstack([robot.hand, real.hand])
    is_robot = np.zeros(len(hand), dtype=bool)
    is_robot[: len(robot)] = True
    disp = {w: np.vstack([robot.displacement(w), real.displacement(w)]) for w in DISPLACEMENTS}
    lo, shape = voxel_grid(hand, voxel)
    ijk = np.clip(np.round((hand - lo) / voxel).astype(int), 0, shape - 1)
    linear = ijk[:, 0] + shape[0] * (ijk[:, 1] + shape[1] * ijk[:, 2])
    voxels, members = [], []
    for key in np.unique(linear):
        idx = np.flatnonzero(linear == key)
        index = tuple(int(v) for v in ijk[idx[0]])
        centre = lo + voxel * np.array(index)
        if len(idx) > max_points:
            dist = np.linalg.norm(hand[idx] - centre, axis=1)
            idx = idx[np.argsort(dist, kind="stable")[:max_points]]
        n_robot = int(is_robot[idx].sum())
        n_real = len(idx) - n_robot
        measurable = n_robot >= min_points and n_real >= min_points and all(
            len(np.unique(disp[w][idx][mask], axis=0)) >= min_unique
            for w in DISPLACEMENTS for mask in (is_robot[idx], ~is_robot[idx]))
        voxels.append(Voxel(index, centre, n_robot, n_real, measurable))
        members.append(idx)
    for v, idx in zip(voxels, members):
        if not v.measurable:
            v.results = {w: {"similar": False} for w in DISPLACEMENTS}
            continue
        for w in DISPLACEMENTS:
            r = fasano_franceschini(disp[w][idx][is_robot[idx]], disp[w][idx][~is_robot[idx]],
                                    convention=convention)
            entry = {"Zn": r.Zn, "D": r.D, "correlation": _none_if_nan(r.correlation)}
            entry |= _table_or_flag(r.n1, r.n2, r.Zn, r.correlation, alpha)
            v.results[w] = entry
    settings = dict(voxel_m=voxel, min_points=min_points, max_points=max_points,
                    min_unique=min_unique, convention=convention, permutations=permutations,
                    permute_by=permute_by, correction=correction, alpha=alpha, seed=seed)
    if permutations:
        blocks = _blocks(robot, real, permute_by)
        k_robot = len(np.unique(blocks[is_robot]))
        settings["smallest_attainable_p"] = smallest_attainable_p(k_robot, blocks.max() + 1 - k_robot,
                                                                  permutations)
        settings["exchangeable_units"] = {"robot": k_robot, "real": int(blocks.max() + 1 - k_robot),
                                          "kind": "trials" if permute_by == "trial" else "frames"}
        _permutation_inference(voxels, members, disp, is_robot, blocks, convention,
                               permutations, correction, seed, progress)
    for v in voxels:
        if v.measurable:
            for w in DISPLACEMENTS:
                e = v.results[w]
                if permutations:
                    e["similar"] = e["p_adjusted"] > alpha
                else:
                    e["similar"] = _is_similar(e, alpha)
    return VoxelAnalysis(voxels, settings)


def _blocks(robot: ArmRecording, real: ArmRecording, permute_by: str) -> np.ndarray:
    """Exchangeable unit of each pooled frame: (condition, trial) or the frame itself."""
    n = len(robot) + len(real)
    if permute_by == "frame":
        return np.arange(n)
    keys = [("robot", t) for t in robot.trial.tolist()] + [("real", t) for t in real.trial.tolist()]
    _, ids = np.unique(np.array([f"{c}\x1f{t}" for c, t in keys]), return_inverse=True)
    return ids.ravel()


def _permutation_inference(voxels, members, disp, is_robot, blocks, convention, permutations,
                           correction, seed, progress):
    from tqdm import tqdm

    measured = [(v, idx) for v, idx in zip(voxels, members) if v.measurable]
    if not measured:
        return
    # Every voxel sees the same relabellings of the exchangeable blocks (needed for the
    # max-statistic FWER). They are drawn and scored in blocks of PERMUTATION_BLOCK, so memory
    # stays bounded for any B: per voxel only the count of null Zn >= observed is kept, and per
    # relabelling only the maximum over voxels.
    n_blocks = blocks.max() + 1
    n_robot_blocks = len(np.unique(blocks[is_robot]))
    rng = np.random.default_rng(seed)
    prepared = {w: [PreparedSample(disp[w][idx], convention) for _, idx in measured] for w in DISPLACEMENTS}
    observed = {w: np.array([v.results[w]["Zn"] for v, _ in measured]) for w in DISPLACEMENTS}
    at_least = {w: np.zeros(len(measured), dtype=np.int64) for w in DISPLACEMENTS}
    maxima = {w: np.full(permutations, -np.inf) for w in DISPLACEMENTS}
    n_chunks = -(-permutations // PERMUTATION_BLOCK)
    with tqdm(total=n_chunks * len(measured), desc="voxel permutations", unit="voxel",
              disable=not progress) as bar:
        for start in range(0, permutations, PERMUTATION_BLOCK):
            chosen = np.zeros((min(PERMUTATION_BLOCK, permutations - start), n_blocks), dtype=bool)
            for b in range(len(chosen)):
                chosen[b, rng.permutation(n_blocks)[:n_robot_blocks]] = True
            rows = slice(start, start + len(chosen))
            for m, (_, idx) in enumerate(measured):
                relabelled = chosen[:, blocks[idx]]
                for w in DISPLACEMENTS:
                    z = prepared[w][m].zn_many(relabelled)
                    at_least[w][m] += np.sum(z >= observed[w][m] - 1e-12)
                    maxima[w][rows] = np.fmax(maxima[w][rows], z)
                bar.update(1)
    for w in DISPLACEMENTS:
        p = (1 + at_least[w]) / (1 + permutations)
        if correction == "fwer":
            adjusted = (1 + np.sum(maxima[w][:, None] >= observed[w][None, :] - 1e-12, axis=0)) / (
                1 + permutations)
        elif correction == "fdr":
            adjusted = false_discovery_control(p, method="bh")
        else:
            adjusted = p
        for (v, _), pv, pa in zip(measured, p, adjusted):
            v.results[w]["p_value"] = float(pv)
            v.results[w]["p_adjusted"] = float(pa)
