"""Surfaces felt through the proxy: closest point, outward normal and signed distance (negative
inside) of a plane, box, sphere, capsule, cylinder or closed triangle mesh, in the base frame (m)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..robot.rotations import quat_to_matrix
from .geometry import EPS, positive, unit, vec


class Surface(Protocol):
    center: np.ndarray
    bounding_radius: float  # inf for unbounded surfaces

    def closest(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(closest surface point (3,), outward unit normal (3,), signed distance m, < 0 inside)."""


@dataclass(frozen=True)
class Plane:
    """The half-space below a plane through `point` with outward `normal` (solid on the -normal side)."""

    point: np.ndarray
    normal: np.ndarray
    name: str = "plane"

    def __post_init__(self):
        object.__setattr__(self, "point", vec(self.point, 3, f"{self.name}.point"))
        object.__setattr__(self, "normal", unit(self.normal, f"{self.name}.normal"))
        object.__setattr__(self, "_floats", (*self.point.tolist(), *self.normal.tolist()))

    @property
    def center(self) -> np.ndarray:
        return self.point

    bounding_radius = math.inf

    def closest(self, x):
        x0, x1, x2 = np.asarray(x, dtype=float).tolist()
        p0, p1, p2, n0, n1, n2 = self._floats
        d = (x0 - p0) * n0 + (x1 - p1) * n1 + (x2 - p2) * n2
        return np.array([x0 - d * n0, x1 - d * n1, x2 - d * n2]), self.normal, d


@dataclass(frozen=True)
class Box:
    """A solid box: centre, half extents (m) and orientation quaternion wxyz."""

    center: np.ndarray
    half_extents: np.ndarray
    quat: np.ndarray = (1.0, 0.0, 0.0, 0.0)
    name: str = "box"

    def __post_init__(self):
        object.__setattr__(self, "center", vec(self.center, 3, f"{self.name}.center"))
        h = vec(self.half_extents, 3, f"{self.name}.half_extents")
        if np.any(h <= 0):
            raise ValueError(f"{self.name}.half_extents: must be > 0")
        object.__setattr__(self, "half_extents", h)
        object.__setattr__(self, "quat", vec(self.quat, 4, f"{self.name}.quat"))
        object.__setattr__(self, "_rot", quat_to_matrix(self.quat))
        # per-query constants as floats: on 3-vectors each numpy call costs more than its arithmetic
        object.__setattr__(self, "_rows", tuple(tuple(r) for r in self._rot.tolist()))
        object.__setattr__(self, "_floats", (tuple(self.center.tolist()), tuple(h.tolist())))
        object.__setattr__(self, "_bounding_radius", float(np.linalg.norm(h)))

    @property
    def bounding_radius(self) -> float:
        return self._bounding_radius

    def closest(self, x):
        q, n, d = self.closest_floats(*np.asarray(x, dtype=float).tolist())
        return np.array(q), np.array(n), d

    def closest_floats(self, x0: float, x1: float, x2: float) -> tuple[tuple, tuple, float]:
        """`closest` of the point (x0, x1, x2) as floats: (point, normal, signed distance)."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._rows
        (c0, c1, c2), (h0, h1, h2) = self._floats
        d0, d1, d2 = x0 - c0, x1 - c1, x2 - c2
        p = [r00 * d0 + r10 * d1 + r20 * d2, r01 * d0 + r11 * d1 + r21 * d2, r02 * d0 + r12 * d1 + r22 * d2]  # rot.T @ d
        h = (h0, h1, h2)
        if not (abs(p[0]) <= h0 and abs(p[1]) <= h1 and abs(p[2]) <= h2):  # outside (or NaN)
            q0, q1, q2 = (min(max(pi, -hi), hi) for pi, hi in zip(p, h))
            e0, e1, e2 = p[0] - q0, p[1] - q1, p[2] - q2
            d = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            e0, e1, e2 = e0 / d, e1 / d, e2 / d
            return ((c0 + r00 * q0 + r01 * q1 + r02 * q2, c1 + r10 * q0 + r11 * q1 + r12 * q2,
                     c2 + r20 * q0 + r21 * q1 + r22 * q2),
                    (r00 * e0 + r01 * e1 + r02 * e2, r10 * e0 + r11 * e1 + r12 * e2, r20 * e0 + r21 * e1 + r22 * e2), d)
        gaps = [h0 - abs(p[0]), h1 - abs(p[1]), h2 - abs(p[2])]
        axis = gaps.index(min(gaps))  # the first of equal gaps, as argmin
        sign = 1.0 if p[axis] >= 0 else -1.0
        p[axis] = sign * h[axis]
        q0, q1, q2 = p
        return ((c0 + r00 * q0 + r01 * q1 + r02 * q2, c1 + r10 * q0 + r11 * q1 + r12 * q2,
                 c2 + r20 * q0 + r21 * q1 + r22 * q2),
                (sign * r00, sign * r10, sign * r20) if axis == 0 else
                (sign * r01, sign * r11, sign * r21) if axis == 1 else (sign * r02, sign * r12, sign * r22),
                -gaps[axis])


@dataclass(frozen=True)
class Sphere:
    center: np.ndarray
    radius: float
    name: str = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", vec(self.center, 3, f"{self.name}.center"))
        object.__setattr__(self, "radius", positive(self.radius, f"{self.name}.radius"))

    @property
    def bounding_radius(self) -> float:
        return self.radius

    def closest(self, x):
        diff = x - self.center
        r = float(np.linalg.norm(diff))
        n = diff / r if r > EPS else np.array([0.0, 0.0, 1.0])
        return self.center + n * self.radius, n, r - self.radius


@dataclass(frozen=True)
class Capsule:
    """A solid capsule: the segment p0-p1 swept by `radius`."""

    p0: np.ndarray
    p1: np.ndarray
    radius: float
    name: str = "capsule"

    def __post_init__(self):
        object.__setattr__(self, "p0", vec(self.p0, 3, f"{self.name}.p0"))
        object.__setattr__(self, "p1", vec(self.p1, 3, f"{self.name}.p1"))
        object.__setattr__(self, "radius", positive(self.radius, f"{self.name}.radius"))

    @property
    def center(self) -> np.ndarray:
        return (self.p0 + self.p1) / 2

    @property
    def bounding_radius(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0)) / 2 + self.radius

    def closest(self, x):
        seg = self.p1 - self.p0
        t = np.clip(np.dot(x - self.p0, seg) / max(np.dot(seg, seg), EPS), 0.0, 1.0)
        core = self.p0 + t * seg
        return Sphere(core, self.radius).closest(x)


@dataclass(frozen=True)
class Cylinder:
    """A solid cylinder of `radius` and half length along the local z axis of `quat`."""

    center: np.ndarray
    radius: float
    half_length: float
    quat: np.ndarray = (1.0, 0.0, 0.0, 0.0)
    name: str = "cylinder"

    def __post_init__(self):
        object.__setattr__(self, "center", vec(self.center, 3, f"{self.name}.center"))
        object.__setattr__(self, "radius", positive(self.radius, f"{self.name}.radius"))
        object.__setattr__(self, "half_length", positive(self.half_length, f"{self.name}.half_length"))
        object.__setattr__(self, "_rot", quat_to_matrix(vec(self.quat, 4, f"{self.name}.quat")))

    @property
    def bounding_radius(self) -> float:
        return math.hypot(self.radius, self.half_length)

    def closest(self, x):
        p = self._rot.T @ (x - self.center)
        rho = math.hypot(p[0], p[1])
        radial = np.array([p[0], p[1], 0.0]) / rho if rho > EPS else np.array([1.0, 0.0, 0.0])
        dr, dz = rho - self.radius, abs(p[2]) - self.half_length
        sz = 1.0 if p[2] >= 0 else -1.0
        if dr <= 0 and dz <= 0:  # inside: leave through the nearer of side wall and cap
            if dr > dz:
                q, n, d = np.array([*(radial[:2] * self.radius), p[2]]), radial, dr
            else:
                q, n, d = np.array([p[0], p[1], sz * self.half_length]), np.array([0, 0, sz]), dz
        else:
            q = np.array([*(radial[:2] * min(rho, self.radius)), np.clip(p[2], -self.half_length, self.half_length)])
            diff = p - q
            d = float(np.linalg.norm(diff))
            n = diff / d
        return self.center + self._rot @ q, self._rot @ n, float(d)


class MeshSurface:
    """A closed triangle mesh (world-frame vertices (V, 3), faces (F, 3)) with exact closest-point
    queries at haptic rates: one compiled call (`haptics._mesh_query`, numba) walks a bounding-volume
    hierarchy of the triangles' boxes nearest first and tests each reached triangle with Ericson's
    region method on edge vectors precomputed here. Small meshes are one leaf: every face is tested.
    Inside/outside from the angle-weighted pseudo-normal of the closest feature (face, edge or vertex;
    Baerentzen & Aanaes), which gives the right sign for any closed, consistently oriented mesh."""

    BRUTE_FORCE_FACES = 256  # up to this many faces, all are tested (one leaf: no tree to walk)

    def __init__(self, vertices, faces, name: str = "mesh"):
        import trimesh

        from .. import _mesh_query

        mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, int), process=True)
        if len(mesh.faces) == 0:
            raise ValueError(f"{name}: mesh has no faces")
        if not mesh.is_watertight:
            raise ValueError(f"{name}: mesh must be closed (watertight) to have an inside")
        trimesh.repair.fix_normals(mesh)
        self.name = name
        self._query = _mesh_query
        leaf = len(mesh.faces) if len(mesh.faces) <= self.BRUTE_FORCE_FACES else _mesh_query.LEAF_SIZE
        self._tri, self._bounds, self._links, self._order = _mesh_query.build(
            np.asarray(mesh.triangles, float), np.asarray(mesh.face_normals, float), leaf)
        self.center = mesh.bounding_sphere.primitive.center.copy()
        self.bounding_radius = float(mesh.bounding_sphere.primitive.radius)
        self.closest(self.center)  # compile (or load numba's disk cache) here, not on the first haptic tick

    @property
    def face_count(self) -> int:
        return len(self._tri)

    def candidates(self, x) -> np.ndarray:
        """Indices (sorted, into the input faces) of the triangles tested for the closest point to
        x: those in the tree's leaves within the closest distance (all, for a small mesh)."""
        x = np.asarray(x, dtype=float)
        dist = self._query.closest(x, self._tri, self._bounds, self._links)[2]
        return np.sort(self._order[self._query.reachable(x, self._bounds, self._links, dist + 1e-9)])

    def closest(self, x):
        x = np.asarray(x, dtype=float)
        q, _, d, pseudo_normal = self._query.closest(x, self._tri, self._bounds, self._links)
        p0, p1, p2 = x.tolist()
        (q0, q1, q2), (n0, n1, n2) = q.tolist(), pseudo_normal.tolist()
        diff = (p0 - q0, p1 - q1, p2 - q2)
        sign = 1.0 if diff[0] * n0 + diff[1] * n1 + diff[2] * n2 >= 0 else -1.0
        if d > 1e-9:
            normal = np.array(diff) * (sign / d)
        else:
            normal = pseudo_normal / max(math.sqrt(n0 * n0 + n1 * n1 + n2 * n2), EPS)
        return q, normal, sign * d
