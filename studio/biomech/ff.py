"""The Fasano-Franceschini two-sample test in 2, 3 (or any) dimensions.

Two conventions share one counting engine (see `_orthant`):

- ``"r"``: identical to the R package fasano.franceschini.test 2.2.x. Every point of both samples
  is an origin; a point is counted in an orthant only when all its coordinates differ strictly
  from the origin's (the origin itself and ties count nowhere). With c1, c2 the counts of each
  sample in an orthant, D1 = max over sample-1 origins of |c1/n1 - c2/n2|, D2 likewise over
  sample-2 origins, and the statistic is the integer T = n1 n2 (D1 + D2) (the R package's
  ``statistic``). D = (D1 + D2) / 2 and Zn = sqrt(n1 n2 / (n1 + n2)) D.
- ``"thesis"``: as kstest3d in the thesis's Appendix E: around a sample-1 origin the sample-1
  fractions are normalised by n1 - 1 (the origin excluded) and the sample-2 fractions by n2, and
  symmetrically; D = mean(D1, D2), Zn = sqrt(n1 n2 / (n1 + n2)) D; the statistic is D.

In both, `correlation` is the thesis's rr = sqrt((r1^2 + r2^2) / 2), r_i the mean pairwise
Pearson correlation between coordinates of sample i (what `thesis_table_significance` wants).

Permutation p-values follow the R package: with B relabellings of the pooled points,
p = (#greater + (1 + #equal) U) / (1 + B), U uniform from the same seeded generator, which makes
the test exact; `p_value_conservative` = (1 + #greater + #equal) / (1 + B) is reported too.
Block permutation relabels whole blocks (trials, participants) instead of single frames.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from fractions import Fraction

import numpy as np

from studio.biomech import _orthant

CONVENTIONS = ("r", "thesis")
MAX_PERMUTATIONS = 1_000_000  # far beyond any p-value's need; permutations stream in blocks
PERMUTATION_BLOCK = 10_000  # relabellings held in memory at once
_BITSET_MAX_POINTS = 6000
_BITSET_MAX_BYTES = 256 * 1024 * 1024
_BRUTE_MAX_POINTS = 64


@dataclass(frozen=True)
class FFResult:
    """Result of `fasano_franceschini`. `statistic` is T (integer) for "r", D for "thesis"."""

    statistic: float
    D: float
    D1: float
    D2: float
    Zn: float
    correlation: float
    n1: int
    n2: int
    convention: str
    p_value: float | None = None
    p_value_conservative: float | None = None
    permutations: int = 0
    n_greater: int | None = None
    n_equal: int | None = None
    block_permutation: bool = False

    @property
    def n(self) -> float:
        """The effective sample size n1 n2 / (n1 + n2) used by the significance tables."""
        return self.n1 * self.n2 / (self.n1 + self.n2)

    def to_dict(self) -> dict:
        out = asdict(self)
        out["n"] = self.n
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in out.items()}


# ---------------------------------------------------------------- input checking

def as_sample(values, name: str) -> np.ndarray:
    """A finite float array (n, d), n >= 1; `name` appears in error messages."""
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"{name}: must be a non-empty (n, d) array, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"{name}[{row}, {col}]: must be finite, got {arr[row, col]}")
    return np.ascontiguousarray(arr)


def _check_pair(a, b, convention):
    a = as_sample(a, "a")
    b = as_sample(b, "b")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"b: must have the same number of columns as a ({a.shape[1]}), "
                         f"got {b.shape[1]}")
    if convention not in CONVENTIONS:
        raise ValueError(f"convention: must be one of {CONVENTIONS}, got {convention!r}")
    if convention == "thesis" and min(len(a), len(b)) < 2:
        raise ValueError("a, b: the thesis convention needs at least 2 points per sample")
    if len(a) + len(b) > _orthant.PACK_MASK:
        raise ValueError(f"a, b: at most {_orthant.PACK_MASK} points in all")
    return a, b


# ---------------------------------------------------------------- counting

def dense_ranks(column: np.ndarray) -> tuple[np.ndarray, int]:
    """Ranks 0..m-1 of the distinct values of `column` (equal values share a rank)."""
    uniq, inverse = np.unique(column, return_inverse=True)
    return inverse.astype(np.int64).ravel(), len(uniq)


class OrthantCounter:
    """The geometry of a pooled sample, prepared once and counted with any weights."""

    def __init__(self, points: np.ndarray, method: str = "auto"):
        self.points = np.ascontiguousarray(points, dtype=float)
        n, d = self.points.shape
        if method == "auto":
            method = "brute" if (n <= _BRUTE_MAX_POINTS or d > 3 or d == 1) else "fast"
        if method not in ("brute", "fast"):
            raise ValueError(f"method: must be 'auto', 'fast' or 'brute', got {method!r}")
        if method == "fast" and d not in (2, 3):
            raise ValueError(f"method: 'fast' supports 2-D and 3-D data, got {d}-D")
        self.method = method
        self.dim = d
        if method == "fast":
            ranks = [dense_ranks(self.points[:, c]) for c in range(d)]
            self._ranks = ranks
            if d == 3:
                (xr, nx), (yr, _), (zr, nz) = ranks
                self._order = np.lexsort((yr, xr)).astype(np.int64)
                self._rank_start = np.searchsorted(xr[self._order], np.arange(nx + 1)).astype(np.int64)
                self._nx, self._nz, self._yr, self._zr = nx, nz, yr, zr

    def counts(self, weights: np.ndarray) -> np.ndarray:
        """(N, 2^d) sums of `weights` over the points in each open orthant of each point."""
        weights = np.ascontiguousarray(weights, dtype=np.int64)
        if self.method == "brute":
            return _orthant.orthant_counts_brute(self.points, weights)
        if self.dim == 2:
            (xr, _), (yr, ny) = self._ranks
            return _orthant.orthant_counts_2d(xr, yr, ny, weights)
        return _orthant.orthant_counts_3d(self._order, self._rank_start, self._nx, self._yr,
                                          self._nz, self._zr, weights)


def _coefficients(n1: int, n2: int, convention: str) -> tuple[int, int, int, int]:
    """(a1, b1, a2, b2): sample-1 origins score |a1 c1 - b1 c2| / (a1 b1), sample-2 likewise."""
    if convention == "thesis":
        return n2, n1 - 1, n2 - 1, n1
    return n2, n1, n2, n1


def _d_values(k1: int, k2: int, n1: int, n2: int, convention: str) -> tuple[Fraction, Fraction]:
    a1, b1, a2, b2 = _coefficients(n1, n2, convention)
    d1 = Fraction(int(k1), a1 * b1) if n1 and a1 * b1 else Fraction(0)
    d2 = Fraction(int(k2), a2 * b2) if n2 and a2 * b2 else Fraction(0)
    return d1, d2


def _zn_squared(k1, k2, n1, n2, convention) -> Fraction:
    d1, d2 = _d_values(k1, k2, n1, n2, convention)
    return Fraction(n1 * n2, n1 + n2) * ((d1 + d2) / 2) ** 2


def mean_correlation(sample: np.ndarray) -> float:
    """Mean Pearson correlation over all coordinate pairs (NaN for 1-D or constant columns)."""
    d = sample.shape[1]
    if d < 2 or len(sample) < 2:
        return math.nan
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.corrcoef(sample, rowvar=False)
    return float(np.mean(r[np.triu_indices(d, 1)]))


def thesis_correlation(a: np.ndarray, b: np.ndarray) -> float:
    r1, r2 = mean_correlation(a), mean_correlation(b)
    return math.sqrt(0.5 * (r1 * r1 + r2 * r2))


# ---------------------------------------------------------------- the test

def fasano_franceschini(a, b, *, permutations: int = 0, seed: int | None = None,
                        convention: str = "r", blocks=None, method: str = "auto",
                        progress: bool = False) -> FFResult:
    """Two-sample Fasano-Franceschini test of `a` (n1, d) against `b` (n2, d).

    permutations: number B of random relabellings for a p-value (0: statistic only).
    seed: seeds numpy's default generator, so p-values are reproducible.
    convention: "r" (the R package 2.2.x) or "thesis" (Appendix E, kstest3d).
    blocks: optional pair (blocks_a, blocks_b) of per-row block labels (trial or participant);
        permutations then relabel whole blocks, keeping the number of blocks per sample.
    method: "auto", "fast" (O(N log^2 N), 2-D/3-D) or "brute" (O(N^2 d)); same results.
    """
    a, b = _check_pair(a, b, convention)
    permutations = check_permutations(permutations)
    n1, n2 = len(a), len(b)
    pooled = np.vstack([a, b])
    is_one = np.zeros(n1 + n2, dtype=bool)
    is_one[:n1] = True
    counter = OrthantCounter(pooled, method)
    packed = counter.counts(1 + (is_one.astype(np.int64) << _orthant.PACK_SHIFT))
    n_all = packed & _orthant.PACK_MASK
    n_one = packed >> _orthant.PACK_SHIFT
    k1, k2 = _orthant.max_scaled_differences(n_all, n_one, is_one,
                                             *_coefficients(n1, n2, convention))
    d1, d2 = _d_values(k1, k2, n1, n2, convention)
    d = (d1 + d2) / 2
    statistic = int(k1 + k2) if convention == "r" else float(d)
    fields = dict(statistic=statistic, D=float(d), D1=float(d1), D2=float(d2),
                  Zn=math.sqrt(n1 * n2 / (n1 + n2)) * float(d),
                  correlation=thesis_correlation(a, b), n1=n1, n2=n2, convention=convention)
    if permutations == 0:
        return FFResult(**fields)

    from tqdm import tqdm

    rng = np.random.default_rng(seed)
    observed = _zn_squared(k1, k2, n1, n2, convention)
    greater = equal = 0
    with tqdm(total=permutations, desc="permutations", unit="perm", disable=not progress) as bar:
        for labels in _permuted_label_blocks(rng, n1, n2, permutations, blocks):
            for n1p, k1p, k2p in _permutation_maxima(counter, n_all, labels, convention, bar).tolist():
                z = _zn_squared(k1p, k2p, n1p, len(pooled) - n1p, convention)
                greater += z > observed
                equal += z == observed
    u = float(rng.random())
    return FFResult(**fields, permutations=permutations, n_greater=greater, n_equal=equal,
                    p_value=(greater + (1 + equal) * u) / (1 + permutations),
                    p_value_conservative=(1 + greater + equal) / (1 + permutations),
                    block_permutation=blocks is not None)


def check_permutations(permutations) -> int:
    """B as an int in 0..MAX_PERMUTATIONS, else ValueError naming the limit."""
    if int(permutations) != permutations or not 0 <= permutations <= MAX_PERMUTATIONS:
        raise ValueError(f"permutations: must be a whole number between 0 and {MAX_PERMUTATIONS}, "
                         f"got {permutations}")
    return int(permutations)


def smallest_attainable_p(k1: int, k2: int, permutations: int) -> float:
    """The smallest conservative p-value a permutation test of k1 + k2 exchangeable units
    (frames, or whole trials) can give with B random relabellings: 1/(B + 1) by counting, and
    s / C(k1 + k2, k1) since only that many distinct relabellings exist (s = 2 when k1 = k2:
    swapping the two samples leaves the statistic unchanged)."""
    distinct = math.comb(k1 + k2, k1)
    return max(1 / (permutations + 1), (2 if k1 == k2 else 1) / distinct)


def block_counts(blocks, n1: int, n2: int) -> tuple[int, int]:
    """Number of distinct blocks in each sample (every row its own block when `blocks` is None)."""
    if blocks is None:
        return n1, n2
    return tuple(len(np.unique(np.asarray(x).ravel())) for x in blocks)


def _permuted_labels(rng, n1, n2, permutations, blocks) -> np.ndarray:
    """All (B, N) relabellings of `_permuted_label_blocks` in one array."""
    parts = list(_permuted_label_blocks(rng, n1, n2, permutations, blocks))
    return np.vstack(parts) if parts else np.zeros((0, n1 + n2), dtype=bool)


def _permuted_label_blocks(rng, n1, n2, permutations, blocks):
    """(≤ PERMUTATION_BLOCK, N) booleans per block of relabellings, True where a pooled point
    goes to sample 1; the same sequence for a seed whatever the block size."""
    n = n1 + n2
    if blocks is None:
        for start in range(0, permutations, PERMUTATION_BLOCK):
            labels = np.zeros((min(PERMUTATION_BLOCK, permutations - start), n), dtype=bool)
            for p in range(len(labels)):
                labels[p, rng.permutation(n)[:n1]] = True
            yield labels
        return
    block_a, block_b = (np.asarray(x).ravel() for x in blocks)
    if len(block_a) != n1 or len(block_b) != n2:
        raise ValueError(f"blocks: need one label per row ({n1} for a, {n2} for b), "
                         f"got {len(block_a)} and {len(block_b)}")
    _, ids_a = np.unique(block_a, return_inverse=True)
    _, ids_b = np.unique(block_b, return_inverse=True)
    k_a = ids_a.max() + 1
    block_of_point = np.concatenate([ids_a, ids_b + k_a])
    k = block_of_point.max() + 1
    if k < 2 or k_a == k:
        raise ValueError("blocks: each sample needs at least one block")
    for start in range(0, permutations, PERMUTATION_BLOCK):
        labels = np.zeros((min(PERMUTATION_BLOCK, permutations - start), n), dtype=bool)
        for p in range(len(labels)):
            chosen = np.zeros(k, dtype=bool)
            chosen[rng.permutation(k)[:k_a]] = True
            labels[p] = chosen[block_of_point]
        yield labels


def _pack_bits(labels: np.ndarray) -> np.ndarray:
    n = labels.shape[1]
    n_words = (n + 63) // 64
    padded = np.zeros((labels.shape[0], n_words * 64), dtype=bool)
    padded[:, :n] = labels
    return np.packbits(padded, axis=1, bitorder="little").view(np.uint64).copy()


def _permutation_maxima(counter, n_all, labels, convention, bar=None) -> np.ndarray:
    """(B, 3) rows of (n1, K1, K2) for each relabelling; `bar` (tqdm) counts them."""
    n, d = counter.points.shape
    n_perm = len(labels)
    out = np.zeros((n_perm, 3), dtype=np.int64)
    thesis = convention == "thesis"
    bitset_bytes = n * (1 << d) * ((n + 63) // 64) * 8
    if n <= _BITSET_MAX_POINTS and bitset_bytes <= _BITSET_MAX_BYTES:
        bits = _orthant.orthant_bitsets(counter.points)
        words = _pack_bits(labels)
        chunk = max(1, min(n_perm, 20_000_000 // max(1, bits.size)))
        for start in range(0, n_perm, chunk):
            stop = min(n_perm, start + chunk)
            out[start:stop] = _orthant.permutation_maxima(bits, n_all, words[start:stop], thesis)
            if bar is not None:
                bar.update(stop - start)
    else:
        for p, lab in enumerate(labels):
            n_one = counter.counts(lab.astype(np.int64))
            n1 = int(lab.sum())
            out[p] = (n1, *_orthant.max_scaled_differences(
                n_all, n_one, lab, *_coefficients(n1, n - n1, convention)))
            if bar is not None:
                bar.update(1)
    return out


class PreparedSample:
    """A pooled sample whose geometry is counted once; `zn_many(labels)` scores relabellings.

    Used where the same points are relabelled many times (voxel-wise joint permutations): all
    relabellings of one cluster go through the bitset kernel in one call.
    """

    def __init__(self, pooled: np.ndarray, convention: str = "r", method: str = "auto"):
        if convention not in CONVENTIONS:
            raise ValueError(f"convention: must be one of {CONVENTIONS}, got {convention!r}")
        self.convention = convention
        self.counter = OrthantCounter(as_sample(pooled, "pooled"), method)
        self.n_all = self.counter.counts(np.ones(len(pooled), dtype=np.int64))

    def zn_many(self, labels: np.ndarray) -> np.ndarray:
        """Zn for each row of `labels` (B, N) booleans (True: sample 1); NaN where a sample
        is too small for the convention."""
        labels = np.atleast_2d(np.asarray(labels, dtype=bool))
        maxima = _permutation_maxima(self.counter, self.n_all, labels, self.convention)
        n = labels.shape[1]
        n1 = maxima[:, 0].astype(float)
        n2 = n - n1
        a1, b1, a2, b2 = _coefficients(n1, n2, self.convention)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = 0.5 * (maxima[:, 1] / (a1 * b1) + maxima[:, 2] / (a2 * b2))
            zn = np.sqrt(n1 * n2 / n) * d
        zn[np.minimum(n1, n2) < (2 if self.convention == "thesis" else 1)] = np.nan
        return zn

    def zn(self, is_one: np.ndarray) -> float:
        return float(self.zn_many(np.asarray(is_one, dtype=bool)[None])[0])
