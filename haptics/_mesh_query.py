"""Closest point on a triangle mesh in one compiled call (numba, cached on disk): a bounding-volume
hierarchy of triangle boxes is walked nearest box first, and each triangle in a reached leaf is
tested with Ericson's region method (Real-Time Collision Detection, 5.1.5).

Imported by `haptics.contact.MeshSurface` on construction, so importing `haptics` does not load numba.

Layouts (built by `build`):
- triangles (F, 15): a (3), b - a (3), c - a (3), outward unit normal (3), interior angles at a, b, c (3)
- bounds (N, 6): box min (3), max (3) of each node
- links (N, 4): first child (-1 for a leaf), second child, first triangle, triangle count
The triangles are stored in leaf order; `order[i]` is the input face index of stored triangle i.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

LEAF_SIZE = 8
TIE_M = 1e-9  # faces whose closest point lies this close to the best one share its feature


def build(triangles: np.ndarray, normals: np.ndarray, max_leaf: int = LEAF_SIZE):
    """(tri_data (F, 15), bounds (N, 6), links (N, 4), order (F,)) for triangles (F, 3, 3)."""
    lo, hi = triangles.min(axis=1), triangles.max(axis=1)
    centroid = triangles.mean(axis=1)
    order = np.arange(len(triangles))
    bounds, links = [], []

    def node(start: int, stop: int) -> int:
        ids = order[start:stop]
        index = len(bounds)
        bounds.append(np.concatenate([lo[ids].min(axis=0), hi[ids].max(axis=0)]))
        links.append([-1, -1, start, stop - start])
        if stop - start > max_leaf:
            spread = np.ptp(centroid[ids], axis=0)
            axis = int(np.argmax(spread))
            order[start:stop] = ids[np.argsort(centroid[ids, axis], kind="stable")]
            middle = (start + stop) // 2
            links[index][:2] = node(start, middle), node(middle, stop)
        return index

    node(0, len(triangles))
    tri = triangles[order]
    ab, ac = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    data = np.hstack([tri[:, 0], ab, ac, normals[order], _angles(tri)])
    return (np.ascontiguousarray(data), np.array(bounds), np.array(links, dtype=np.int64), order)


def _angles(tri: np.ndarray) -> np.ndarray:
    """Interior angles (F, 3) at each corner: the weights of the angle-weighted pseudo-normal."""
    out = np.empty((len(tri), 3))
    for k in range(3):
        u, v = tri[:, (k + 1) % 3] - tri[:, k], tri[:, (k + 2) % 3] - tri[:, k]
        cos = np.einsum("ij,ij->i", u, v) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1), 1e-300)
        out[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    return out


@njit(cache=True, fastmath=False, error_model="numpy")
def _triangle_closest(t, x0, x1, x2):
    """Ericson's closest point on triangle row t to x: (q0, q1, q2, feature), feature 0-2 a vertex
    (a, b, c), 3 edge ab, 4 edge ac, 5 edge bc, 6 the face."""
    a0, a1, a2, ab0, ab1, ab2, ac0, ac1, ac2 = t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], t[8]
    ap0, ap1, ap2 = x0 - a0, x1 - a1, x2 - a2
    d1 = ab0 * ap0 + ab1 * ap1 + ab2 * ap2
    d2 = ac0 * ap0 + ac1 * ap1 + ac2 * ap2
    if d1 <= 0.0 and d2 <= 0.0:
        return a0, a1, a2, 0
    bp0, bp1, bp2 = ap0 - ab0, ap1 - ab1, ap2 - ab2
    d3 = ab0 * bp0 + ab1 * bp1 + ab2 * bp2
    d4 = ac0 * bp0 + ac1 * bp1 + ac2 * bp2
    if d3 >= 0.0 and d4 <= d3:
        return a0 + ab0, a1 + ab1, a2 + ab2, 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return a0 + v * ab0, a1 + v * ab1, a2 + v * ab2, 3
    cp0, cp1, cp2 = ap0 - ac0, ap1 - ac1, ap2 - ac2
    d5 = ab0 * cp0 + ab1 * cp1 + ab2 * cp2
    d6 = ac0 * cp0 + ac1 * cp1 + ac2 * cp2
    if d6 >= 0.0 and d5 <= d6:
        return a0 + ac0, a1 + ac1, a2 + ac2, 2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return a0 + w * ac0, a1 + w * ac1, a2 + w * ac2, 4
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        b0, b1, b2 = a0 + ab0, a1 + ab1, a2 + ab2
        return b0 + w * (ac0 - ab0), b1 + w * (ac1 - ab1), b2 + w * (ac2 - ab2), 5
    denom = 1.0 / (va + vb + vc)
    v, w = vb * denom, vc * denom
    return a0 + ab0 * v + ac0 * w, a1 + ab1 * v + ac1 * w, a2 + ab2 * v + ac2 * w, 6


@njit(cache=True, error_model="numpy")
def _box_distance2(b, x0, x1, x2):
    d0 = b[0] - x0 if x0 < b[0] else (x0 - b[3] if x0 > b[3] else 0.0)
    d1 = b[1] - x1 if x1 < b[1] else (x1 - b[4] if x1 > b[4] else 0.0)
    d2 = b[2] - x2 if x2 < b[2] else (x2 - b[5] if x2 > b[5] else 0.0)
    return d0 * d0 + d1 * d1 + d2 * d2


@njit(cache=True, error_model="numpy")
def closest(x, tri, bounds, links):
    """(closest point (3,), stored index of its triangle, distance, angle-weighted pseudo-normal (3,)
    of the feature holding it (unnormalised)) for the point x (3,)."""
    q0, q1, q2, best_id, dist, m0, m1, m2 = _closest(x[0], x[1], x[2], tri, bounds, links)
    normal = np.empty(3)
    normal[0], normal[1], normal[2] = m0, m1, m2
    return np.array([q0, q1, q2]), best_id, dist, normal


@njit(cache=True, error_model="numpy")
def closest_signed(x0, x1, x2, tri, bounds, links):
    """(closest point (3 floats), outward unit normal (3 floats), signed distance, < 0 inside) of
    the mesh to the point x: the sign from the pseudo-normal, the normal along x - q (off the
    surface) or the normalised pseudo-normal (on it). `MeshSurface.closest`."""
    q0, q1, q2, _, d, n0, n1, n2 = _closest(x0, x1, x2, tri, bounds, links)
    e0, e1, e2 = x0 - q0, x1 - q1, x2 - q2
    sign = 1.0 if e0 * n0 + e1 * n1 + e2 * n2 >= 0 else -1.0
    if d > 1e-9:
        scale = sign / d
        return q0, q1, q2, e0 * scale, e1 * scale, e2 * scale, sign * d
    length = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    length = 1e-12 if 1e-12 > length else length  # max(length, EPS)
    return q0, q1, q2, n0 / length, n1 / length, n2 / length, sign * d


@njit(cache=True, error_model="numpy")
def _closest(x0, x1, x2, tri, bounds, links):
    stack = np.empty(128, dtype=np.int64)
    best, best_id, q0, q1, q2 = np.inf, -1, 0.0, 0.0, 0.0
    top = 0
    stack[0] = 0
    while top >= 0:  # pass 1: the nearest triangle, nearer child box first
        n = stack[top]
        top -= 1
        if _box_distance2(bounds[n], x0, x1, x2) >= best:
            continue
        first, second = links[n, 0], links[n, 1]
        if first < 0:
            for i in range(links[n, 2], links[n, 2] + links[n, 3]):
                p0, p1, p2, _ = _triangle_closest(tri[i], x0, x1, x2)
                d2 = (p0 - x0) ** 2 + (p1 - x1) ** 2 + (p2 - x2) ** 2
                if d2 < best:
                    best, best_id, q0, q1, q2 = d2, i, p0, p1, p2
            continue
        if _box_distance2(bounds[first], x0, x1, x2) < _box_distance2(bounds[second], x0, x1, x2):
            first, second = second, first
        stack[top + 1], stack[top + 2] = first, second  # the nearer one on top
        top += 2
    dist = math.sqrt(best)
    reach = (dist + TIE_M) ** 2
    m0, m1, m2 = 0.0, 0.0, 0.0
    top = 0
    stack[0] = 0
    while top >= 0:  # pass 2: every face whose closest point is the same feature point
        n = stack[top]
        top -= 1
        if _box_distance2(bounds[n], x0, x1, x2) > reach:
            continue
        if links[n, 0] >= 0:
            stack[top + 1], stack[top + 2] = links[n, 0], links[n, 1]
            top += 2
            continue
        for i in range(links[n, 2], links[n, 2] + links[n, 3]):
            t = tri[i]
            p0, p1, p2, feature = _triangle_closest(t, x0, x1, x2)
            if (p0 - q0) ** 2 + (p1 - q1) ** 2 + (p2 - q2) ** 2 > TIE_M * TIE_M:
                continue
            weight = t[12 + feature] if feature < 3 else (math.pi if feature < 6 else 2.0 * math.pi)
            m0 += weight * t[9]
            m1 += weight * t[10]
            m2 += weight * t[11]
    return q0, q1, q2, best_id, dist, m0, m1, m2


@njit(cache=True, error_model="numpy")
def reachable(x, bounds, links, radius):
    """Stored indices of the triangles in the leaves whose boxes come within `radius` of x."""
    out = np.empty(links[0, 3], dtype=np.int64)
    count, top = 0, 0
    stack = np.empty(128, dtype=np.int64)
    stack[0] = 0
    r2 = radius * radius
    while top >= 0:
        n = stack[top]
        top -= 1
        if _box_distance2(bounds[n], x[0], x[1], x[2]) > r2:
            continue
        if links[n, 0] >= 0:
            stack[top + 1], stack[top + 2] = links[n, 0], links[n, 1]
            top += 2
            continue
        for i in range(links[n, 2], links[n, 2] + links[n, 3]):
            out[count] = i
            count += 1
    return out[:count]
