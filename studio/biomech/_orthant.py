"""Numba kernels: weighted point counts in the open orthants around every point.

For origins o and points p, p lies in orthant k of o when every coordinate differs strictly
(p_j > o_j sets bit (d-1-j) of k); a point tied with o on any coordinate lies in no orthant.
Each kernel returns `counts[i, k]` = sum of `weights` of the points in orthant k of point i.

Three ways, all exact:
- `orthant_counts_brute`: O(N^2 d), any dimension (the reference).
- `orthant_counts_2d`: one sweep on x with a Fenwick tree on y ranks, O(N log N).
- `orthant_counts_3d`: divide and conquer on x ranks (bottom-up, CDQ style); at each level
  the two halves are merged by y and a Fenwick tree on z ranks counts the cross pairs,
  O(N log^2 N).
Ties are handled by working on dense ranks and by answering "strictly less" queries before
a group of equal values is inserted and "less or equal" queries after.

Weights are int64; callers pack two counts in one weight (low 31 bits: all points,
high bits: sample-1 points) so one pass yields both.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

PACK_SHIFT = 31
PACK_MASK = (1 << PACK_SHIFT) - 1


@intrinsic
def _popcount64(typingctx, x):
    """Hardware population count (llvm.ctpop) of a uint64."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.ctpop", [ir.IntType(64)])
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True, inline="always")
def _orthant_of(points, i, j, d):
    """Orthant of point j seen from point i (bit d-1-c set where j is above i in coordinate c),
    or -1 when they tie in any coordinate (strict inequalities: a tie is in no orthant)."""
    k = 0
    for c in range(d):
        if points[j, c] > points[i, c]:
            k |= 1 << (d - 1 - c)
        elif points[j, c] == points[i, c]:
            return -1
    return k


@njit(cache=True)
def orthant_counts_brute(points, weights):
    n, d = points.shape
    counts = np.zeros((n, 1 << d), dtype=np.int64)
    for i in range(n):
        for j in range(n):
            k = _orthant_of(points, i, j, d)
            if k >= 0:
                counts[i, k] += weights[j]
    return counts


@njit(cache=True, inline="always")
def _fenwick_add(tree, pos, value):
    pos += 1
    size = tree.shape[0]
    while pos < size:
        tree[pos] += value
        pos += pos & (-pos)


@njit(cache=True, inline="always")
def _fenwick_prefix(tree, pos):
    """Sum of entries with rank < pos."""
    total = 0
    while pos > 0:
        total += tree[pos]
        pos -= pos & (-pos)
    return total


@njit(cache=True)
def orthant_counts_2d(xr, yr, n_yr, weights):
    """xr, yr: dense ranks. Orthant bits: x is bit 1, y is bit 0 (1 means greater)."""
    n = xr.shape[0]
    counts = np.zeros((n, 4), dtype=np.int64)
    order = np.argsort(xr, kind="mergesort")
    # total weight by y rank, for the "x greater" orthants
    by_y = np.zeros(n_yr + 1, dtype=np.int64)
    for i in range(n):
        by_y[yr[i] + 1] += weights[i]
    cum_y = np.cumsum(by_y)  # cum_y[r] = weight with y rank < r
    total = cum_y[n_yr]
    tree = np.zeros(n_yr + 1, dtype=np.int64)
    inserted = 0
    start = 0
    while start < n:
        stop = start
        while stop < n and xr[order[stop]] == xr[order[start]]:
            stop += 1
        for t in range(start, stop):  # points with x strictly less are in the tree
            q = order[t]
            lt = _fenwick_prefix(tree, yr[q])
            le = _fenwick_prefix(tree, yr[q] + 1)
            counts[q, 0] = lt
            counts[q, 1] = inserted - le
        for t in range(start, stop):
            q = order[t]
            _fenwick_add(tree, yr[q], weights[q])
            inserted += weights[q]
        for t in range(start, stop):  # now the tree holds x <= q
            q = order[t]
            lt = _fenwick_prefix(tree, yr[q])
            le = _fenwick_prefix(tree, yr[q] + 1)
            counts[q, 2] = cum_y[yr[q]] - lt
            counts[q, 3] = (total - cum_y[yr[q] + 1]) - (inserted - le)
        start = stop
    return counts


@njit(cache=True)
def _cross_pairs(order, lo, mid, hi, yr, zr, weights, tree_l, tree_r, counts):
    """Count pairs between left [lo, mid) (smaller x) and right [mid, hi) (larger x).

    Both halves are sorted by y. Orthant bits: x=4, y=2, z=1 (set means greater).
    A right point sees left points in orthants with x bit 0; a left point sees right points
    with x bit 1.
    """
    ins_l = 0
    ins_r = 0
    i = lo
    j = mid
    while i < mid or j < hi:
        if j >= hi or (i < mid and yr[order[i]] <= yr[order[j]]):
            g = yr[order[i]]
        else:
            g = yr[order[j]]
        i2 = i
        while i2 < mid and yr[order[i2]] == g:
            i2 += 1
        j2 = j
        while j2 < hi and yr[order[j2]] == g:
            j2 += 1
        # y strictly less: the trees hold the earlier groups
        for t in range(j, j2):
            q = order[t]
            lt = _fenwick_prefix(tree_l, zr[q])
            le = _fenwick_prefix(tree_l, zr[q] + 1)
            counts[q, 0] += lt
            counts[q, 1] += ins_l - le
        for t in range(i, i2):
            q = order[t]
            lt = _fenwick_prefix(tree_r, zr[q])
            le = _fenwick_prefix(tree_r, zr[q] + 1)
            counts[q, 4] += lt
            counts[q, 5] += ins_r - le
        for t in range(i, i2):
            q = order[t]
            _fenwick_add(tree_l, zr[q], weights[q])
            ins_l += weights[q]
        for t in range(j, j2):
            q = order[t]
            _fenwick_add(tree_r, zr[q], weights[q])
            ins_r += weights[q]
        # y less or equal: subtract now, add the all-y count at the end -> y strictly greater
        for t in range(j, j2):
            q = order[t]
            lt = _fenwick_prefix(tree_l, zr[q])
            le = _fenwick_prefix(tree_l, zr[q] + 1)
            counts[q, 2] -= lt
            counts[q, 3] -= ins_l - le
        for t in range(i, i2):
            q = order[t]
            lt = _fenwick_prefix(tree_r, zr[q])
            le = _fenwick_prefix(tree_r, zr[q] + 1)
            counts[q, 6] -= lt
            counts[q, 7] -= ins_r - le
        i = i2
        j = j2
    for t in range(mid, hi):
        q = order[t]
        counts[q, 2] += _fenwick_prefix(tree_l, zr[q])
        counts[q, 3] += ins_l - _fenwick_prefix(tree_l, zr[q] + 1)
    for t in range(lo, mid):
        q = order[t]
        counts[q, 6] += _fenwick_prefix(tree_r, zr[q])
        counts[q, 7] += ins_r - _fenwick_prefix(tree_r, zr[q] + 1)
    for t in range(lo, mid):
        _fenwick_add(tree_l, zr[order[t]], -weights[order[t]])
    for t in range(mid, hi):
        _fenwick_add(tree_r, zr[order[t]], -weights[order[t]])


@njit(cache=True)
def _merge_by_y(order, lo, mid, hi, yr, buffer):
    i = lo
    j = mid
    k = lo
    while i < mid and j < hi:
        if yr[order[j]] < yr[order[i]]:
            buffer[k] = order[j]
            j += 1
        else:
            buffer[k] = order[i]
            i += 1
        k += 1
    while i < mid:
        buffer[k] = order[i]
        i += 1
        k += 1
    while j < hi:
        buffer[k] = order[j]
        j += 1
        k += 1
    for t in range(lo, hi):
        order[t] = buffer[t]


@njit(cache=True)
def orthant_counts_3d(order0, rank_start, n_xr, yr, n_zr, zr, weights):
    """order0: point indices sorted by (x rank, y rank); rank_start[r]: first position of x
    rank r in order0 (length n_xr + 1). Returns counts (N, 8)."""
    n = order0.shape[0]
    order = order0.copy()
    buffer = np.empty_like(order)
    counts = np.zeros((n, 8), dtype=np.int64)
    tree_l = np.zeros(n_zr + 1, dtype=np.int64)
    tree_r = np.zeros(n_zr + 1, dtype=np.int64)
    width = 1
    while width < n_xr:
        for left_rank in range(0, n_xr, 2 * width):
            mid_rank = min(left_rank + width, n_xr)
            hi_rank = min(left_rank + 2 * width, n_xr)
            lo = rank_start[left_rank]
            mid = rank_start[mid_rank]
            hi = rank_start[hi_rank]
            if mid < hi:
                _cross_pairs(order, lo, mid, hi, yr, zr, weights, tree_l, tree_r, counts)
                _merge_by_y(order, lo, mid, hi, yr, buffer)
        width *= 2
    return counts


@njit(cache=True)
def orthant_bitsets(points):
    """bits[i, k, w]: bit set for each point j in orthant k of point i (words of 64 points)."""
    n, d = points.shape
    n_words = (n + 63) // 64
    bits = np.zeros((n, 1 << d, n_words), dtype=np.uint64)
    for i in range(n):
        for j in range(n):
            k = _orthant_of(points, i, j, d)
            if k >= 0:
                bits[i, k, j >> 6] |= np.uint64(1) << np.uint64(j & 63)
    return bits


@njit(cache=True)
def max_scaled_differences(n_all, n_one, is_one, a1, b1, a2, b2):
    """K1 = max over sample-1 origins and orthants of |a1 c1 - b1 c2|, K2 likewise over
    sample-2 origins with (a2, b2); c1 = sample-1 count, c2 = n_all - c1."""
    k1 = 0
    k2 = 0
    n, m = n_all.shape
    for i in range(n):
        for k in range(m):
            c1 = n_one[i, k]
            c2 = n_all[i, k] - c1
            if is_one[i]:
                v = abs(a1 * c1 - b1 * c2)
                if v > k1:
                    k1 = v
            else:
                v = abs(a2 * c1 - b2 * c2)
                if v > k2:
                    k2 = v
    return k1, k2


@njit(cache=True)
def permutation_maxima(bits, n_all, label_words, thesis):
    """For each row of label_words (bit j set: point j in sample 1) return n1, K1, K2."""
    n_perm = label_words.shape[0]
    n, m, n_words = bits.shape
    out = np.zeros((n_perm, 3), dtype=np.int64)
    counts = np.zeros((n, m), dtype=np.int64)
    is_one = np.zeros(n, dtype=np.bool_)
    for p in range(n_perm):
        lab = label_words[p]
        n1 = 0
        for w in range(n_words):
            n1 += np.int64(_popcount64(lab[w]))
        n2 = n - n1
        for i in range(n):
            is_one[i] = ((lab[i >> 6] >> np.uint64(i & 63)) & np.uint64(1)) == np.uint64(1)
            for k in range(m):
                c = 0
                row = bits[i, k]
                for w in range(n_words):
                    c += np.int64(_popcount64(row[w] & lab[w]))
                counts[i, k] = c
        if thesis:
            k1, k2 = max_scaled_differences(n_all, counts, is_one, n2, n1 - 1, n2 - 1, n1)
        else:
            k1, k2 = max_scaled_differences(n_all, counts, is_one, n2, n1, n2, n1)
        out[p, 0] = n1
        out[p, 1] = k1
        out[p, 2] = k2
    return out
