"""Surfaces felt through the proxy: closest point, outward normal and signed distance (negative
inside) of a plane, box, sphere, capsule, cylinder or closed triangle mesh, in the base frame (m)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..robot.rotations import quat_to_matrix
from .geometry import positive, unit, vec

_PLANE, _BOX, _SPHERE, _CAPSULE, _CYLINDER, _MESH = range(6)  # the kinds of `_kernels`
_K = None  # `_kernels`, imported by the first shape built (importing haptics does not load numba)


def _k():
    global _K
    if _K is None:
        from . import _kernels

        _K = _kernels
    return _K


def _bind(shape, kind: int, params: list) -> None:
    """A shape's parameters as the float64 array its compiled closest-point query reads."""
    object.__setattr__(shape, "_kind", kind)
    object.__setattr__(shape, "_params", np.array(params, dtype=float))
    _closest(shape, shape._params[:3])  # compile (or load numba's disk cache) here, not on the first haptic tick


def _mesh_arrays(shape) -> tuple:
    k = _k()
    return shape.kernel_arrays() if shape._kind == _MESH else (k.NO_TRI, k.NO_BOUNDS, k.NO_LINKS)


def _closest(shape, x) -> tuple:
    """The compiled query: (q0, q1, q2, n0, n1, n2, signed distance) of the point x (3,)."""
    x0, x1, x2 = np.asarray(x, dtype=float).tolist()
    return _k().closest(shape._kind, shape._params, *_mesh_arrays(shape), x0, x1, x2)


def _closest_arrays(shape, x):
    """`Surface.closest` of a shape through its compiled query."""
    q0, q1, q2, n0, n1, n2, d = _closest(shape, x)
    return np.array([q0, q1, q2]), np.array([n0, n1, n2]), d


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
        _bind(self, _PLANE, [*self.point.tolist(), *self.normal.tolist()])

    @property
    def center(self) -> np.ndarray:
        return self.point

    bounding_radius = math.inf

    def closest(self, x):
        q0, q1, q2, _, _, _, d = _closest(self, x)
        return np.array([q0, q1, q2]), self.normal, d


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
        object.__setattr__(self, "_bounding_radius", float(np.linalg.norm(h)))
        _bind(self, _BOX, [*self.center.tolist(), *h.tolist(), *self._rot.reshape(-1).tolist()])

    @property
    def bounding_radius(self) -> float:
        return self._bounding_radius

    def closest(self, x):
        q0, q1, q2, n0, n1, n2, d = _closest(self, x)
        return np.array([q0, q1, q2]), np.array([n0, n1, n2]), d

    def closest_floats(self, x0: float, x1: float, x2: float) -> tuple[tuple, tuple, float]:
        """`closest` of the point (x0, x1, x2) as floats: (point, normal, signed distance)."""
        q0, q1, q2, n0, n1, n2, d = _closest(self, (x0, x1, x2))
        return (q0, q1, q2), (n0, n1, n2), d


@dataclass(frozen=True)
class Sphere:
    center: np.ndarray
    radius: float
    name: str = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", vec(self.center, 3, f"{self.name}.center"))
        object.__setattr__(self, "radius", positive(self.radius, f"{self.name}.radius"))
        _bind(self, _SPHERE, [*self.center.tolist(), self.radius])

    @property
    def bounding_radius(self) -> float:
        return self.radius

    closest = _closest_arrays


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
        _bind(self, _CAPSULE, [*self.p0.tolist(), *self.p1.tolist(), self.radius])

    @property
    def center(self) -> np.ndarray:
        return (self.p0 + self.p1) / 2

    @property
    def bounding_radius(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0)) / 2 + self.radius

    closest = _closest_arrays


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
        _bind(self, _CYLINDER, [*self.center.tolist(), self.radius, self.half_length, *self._rot.reshape(-1).tolist()])

    @property
    def bounding_radius(self) -> float:
        return math.hypot(self.radius, self.half_length)

    closest = _closest_arrays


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
        self._kind, self._params = _MESH, np.zeros(1)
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
        return _closest_arrays(self, x)

    def kernel_arrays(self) -> tuple:
        """The arrays of the compiled closest-point query: triangles, node bounds, node links."""
        return self._tri, self._bounds, self._links
