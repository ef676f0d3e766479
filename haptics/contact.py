"""Contact rendering at 1 kHz: virtual surfaces felt through a proxy (god-object), the paint roller,
and the small virtual dynamics of task objects (drawer, door, bar).

Everything is in the robot's base frame, SI units. The tool is a sphere of radius `radius_m` at
`offset_m` in the flange frame. A renderer's `render(flange_pos, flange_quat, flange_twist)` returns
the wrench (force N, torque N m about the flange origin, base axes) that the virtual world exerts
on the tool; a session adds it to the measured hand wrench before the admittance.

Proxy model (Zilles & Salisbury's god-object, Ruspini's proxy): while the tool is inside a surface,
a proxy point stays on the surface (offset by the tool radius); the rendered force is the spring
K (proxy - tool) plus a normal damper. Coulomb friction: the proxy sticks while the tangential
spring force is inside the friction cone (|F_t| <= mu_s F_n) and otherwise slides to the cone's
edge (|F_t| = mu_k F_n). Every element's stiffness and damping is checked against Colgate's bound
with the damping of the device it is coupled to (see `haptics.passivity`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
from scipy.linalg import expm

from .passivity import require_passive

_EPS = 1e-12


# ----------------------------------------------------------------------------------------------
# Small geometry helpers
# ----------------------------------------------------------------------------------------------

def _vec(value, n: int, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: must be {n} finite numbers")
    return arr


def _unit(value, field: str) -> np.ndarray:
    v = _vec(value, 3, field)
    norm = np.linalg.norm(v)
    if norm < 1e-9:
        raise ValueError(f"{field}: must be a non-zero vector")
    return v / norm


def _positive(value: float, field: str, allow_zero: bool = False) -> float:
    x = float(value)
    if not math.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise ValueError(f"{field}: must be {'>= 0' if allow_zero else '> 0'}")
    return x


def cross(a, b) -> np.ndarray:
    """3-vector cross product; numpy's general `np.cross` costs tens of microseconds per call."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def rotation_rows(quat_wxyz) -> tuple:
    """The rows of the 3x3 rotation of a unit quaternion wxyz, as tuples of floats."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=float).tolist()
    scale = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * scale, x * scale, y * scale, z * scale
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def rotation_matrix(quat_wxyz) -> np.ndarray:
    """3x3 rotation of a unit quaternion wxyz."""
    return np.array(rotation_rows(quat_wxyz))


# Float math on 3-lists for the per-tick proxy updates (numpy calls on 3-vectors cost more than the work).
def _dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _norm3(a) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _cross3(a, b) -> list:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _matvec3(rows, v) -> list:
    return [r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in rows]


# ----------------------------------------------------------------------------------------------
# Surfaces: closest point, outward normal and signed distance (negative inside)
# ----------------------------------------------------------------------------------------------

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
        object.__setattr__(self, "point", _vec(self.point, 3, f"{self.name}.point"))
        object.__setattr__(self, "normal", _unit(self.normal, f"{self.name}.normal"))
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
        object.__setattr__(self, "center", _vec(self.center, 3, f"{self.name}.center"))
        h = _vec(self.half_extents, 3, f"{self.name}.half_extents")
        if np.any(h <= 0):
            raise ValueError(f"{self.name}.half_extents: must be > 0")
        object.__setattr__(self, "half_extents", h)
        object.__setattr__(self, "quat", _vec(self.quat, 4, f"{self.name}.quat"))
        object.__setattr__(self, "_rot", rotation_matrix(self.quat))

    @property
    def bounding_radius(self) -> float:
        return float(np.linalg.norm(self.half_extents))

    def closest(self, x):
        rot, h = self._rot, self.half_extents
        p = rot.T @ (x - self.center)
        inside = np.all(np.abs(p) <= h)
        if not inside:
            q = np.clip(p, -h, h)
            diff = p - q
            d = float(np.linalg.norm(diff))
            return self.center + rot @ q, rot @ (diff / d), d
        gaps = h - np.abs(p)
        axis = int(np.argmin(gaps))
        sign = 1.0 if p[axis] >= 0 else -1.0
        q = p.copy()
        q[axis] = sign * h[axis]
        normal = np.zeros(3)
        normal[axis] = sign
        return self.center + rot @ q, rot @ normal, -float(gaps[axis])


@dataclass(frozen=True)
class Sphere:
    center: np.ndarray
    radius: float
    name: str = "sphere"

    def __post_init__(self):
        object.__setattr__(self, "center", _vec(self.center, 3, f"{self.name}.center"))
        object.__setattr__(self, "radius", _positive(self.radius, f"{self.name}.radius"))

    @property
    def bounding_radius(self) -> float:
        return self.radius

    def closest(self, x):
        diff = x - self.center
        r = float(np.linalg.norm(diff))
        n = diff / r if r > _EPS else np.array([0.0, 0.0, 1.0])
        return self.center + n * self.radius, n, r - self.radius


@dataclass(frozen=True)
class Capsule:
    """A solid capsule: the segment p0-p1 swept by `radius`."""

    p0: np.ndarray
    p1: np.ndarray
    radius: float
    name: str = "capsule"

    def __post_init__(self):
        object.__setattr__(self, "p0", _vec(self.p0, 3, f"{self.name}.p0"))
        object.__setattr__(self, "p1", _vec(self.p1, 3, f"{self.name}.p1"))
        object.__setattr__(self, "radius", _positive(self.radius, f"{self.name}.radius"))

    @property
    def center(self) -> np.ndarray:
        return (self.p0 + self.p1) / 2

    @property
    def bounding_radius(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0)) / 2 + self.radius

    def closest(self, x):
        seg = self.p1 - self.p0
        t = np.clip(np.dot(x - self.p0, seg) / max(np.dot(seg, seg), _EPS), 0.0, 1.0)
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
        object.__setattr__(self, "center", _vec(self.center, 3, f"{self.name}.center"))
        object.__setattr__(self, "radius", _positive(self.radius, f"{self.name}.radius"))
        object.__setattr__(self, "half_length", _positive(self.half_length, f"{self.name}.half_length"))
        object.__setattr__(self, "_rot", rotation_matrix(_vec(self.quat, 4, f"{self.name}.quat")))

    @property
    def bounding_radius(self) -> float:
        return math.hypot(self.radius, self.half_length)

    def closest(self, x):
        p = self._rot.T @ (x - self.center)
        rho = math.hypot(p[0], p[1])
        radial = np.array([p[0], p[1], 0.0]) / rho if rho > _EPS else np.array([1.0, 0.0, 0.0])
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

        from . import _mesh_query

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
            normal = pseudo_normal / max(math.sqrt(n0 * n0 + n1 * n1 + n2 * n2), _EPS)
        return q, normal, sign * d


# ----------------------------------------------------------------------------------------------
# Surfaces from a compiled MuJoCo model
# ----------------------------------------------------------------------------------------------

def surfaces_from_model(model, data, prefix: str = "", frame_body: str | None = None) -> list[Surface]:
    """Surfaces of every geom of `model` whose name starts with `prefix`, posed as in `data` (call
    `mujoco.mj_forward` first), in world coordinates or, with `frame_body` (e.g. "robot/base"), in
    that body's frame. Planes, boxes, spheres, capsules, cylinders and meshes; any other geom type
    selected by the prefix is rejected with a ValueError naming it."""
    import mujoco

    g = mujoco.mjtGeom
    frame_pos, frame_rot = np.zeros(3), np.eye(3)
    if frame_body is not None:
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, frame_body)
        if bid < 0:
            raise ValueError(f"frame_body: no body named {frame_body!r}")
        frame_pos, frame_rot = data.xpos[bid].copy(), data.xmat[bid].reshape(3, 3).copy()
    surfaces: list[Surface] = []
    for gid in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
        if not name.startswith(prefix) or (prefix == "" and not name):
            continue
        pos = frame_rot.T @ (data.geom_xpos[gid] - frame_pos)
        rot, size = frame_rot.T @ data.geom_xmat[gid].reshape(3, 3), model.geom_size[gid]
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, rot.reshape(-1).copy())
        kind = model.geom_type[gid]
        if kind == g.mjGEOM_PLANE:
            surfaces.append(Plane(pos, rot[:, 2], name=name))
        elif kind == g.mjGEOM_BOX:
            surfaces.append(Box(pos, size[:3], quat, name=name))
        elif kind == g.mjGEOM_SPHERE:
            surfaces.append(Sphere(pos, size[0], name=name))
        elif kind == g.mjGEOM_CAPSULE:
            surfaces.append(Capsule(pos - rot[:, 2] * size[1], pos + rot[:, 2] * size[1], size[0], name=name))
        elif kind == g.mjGEOM_CYLINDER:
            surfaces.append(Cylinder(pos, size[0], size[1], quat, name=name))
        elif kind == g.mjGEOM_MESH:
            mid = model.geom_dataid[gid]
            v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
            f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
            verts = model.mesh_vert[v0:v0 + nv] @ rot.T + pos
            surfaces.append(MeshSurface(verts, model.mesh_face[f0:f0 + nf], name=name))
        else:
            raise ValueError(f"geoms[{name}]: geom type {g(kind).name} cannot be rendered as a surface")
    return surfaces


# ----------------------------------------------------------------------------------------------
# Proxy contact with friction; the paint roller
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ContactMaterial:
    """How a surface feels: normal spring and damper, Coulomb friction coefficients (kinetic
    defaults to static), and for a roller the rolling-resistance coefficient (drag = c * F_n)."""

    stiffness_n_per_m: float = 2000.0
    damping_n_s_per_m: float = 0.0
    static_friction: float = 0.0
    kinetic_friction: float | None = None
    rolling_resistance: float = 0.0

    def __post_init__(self):
        _positive(self.stiffness_n_per_m, "stiffness_n_per_m")
        _positive(self.damping_n_s_per_m, "damping_n_s_per_m", allow_zero=True)
        _positive(self.static_friction, "static_friction", allow_zero=True)
        _positive(self.rolling_resistance, "rolling_resistance", allow_zero=True)
        if self.kinetic_friction is None:
            object.__setattr__(self, "kinetic_friction", self.static_friction)
        if not 0 <= self.kinetic_friction <= self.static_friction:
            raise ValueError("kinetic_friction: must be between 0 and static_friction")


@dataclass(frozen=True)
class Tool:
    """The tool on the flange: a sphere of `radius_m` centred at `offset_m` (flange frame). A roller
    also names its spin axis in the flange frame; it rolls freely across that axis (feeling only the
    rolling drag) and slides along it with Coulomb friction."""

    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.0
    roller_axis: tuple[float, float, float] | None = None

    def __post_init__(self):
        _vec(self.offset_m, 3, "tool.offset_m")
        _positive(self.radius_m, "tool.radius_m", allow_zero=True)
        if self.roller_axis is not None:
            _unit(self.roller_axis, "tool.roller_axis")


@dataclass
class ToolState:
    """Where the tool point is this tick (base frame)."""

    position: np.ndarray
    velocity: np.ndarray
    roller_axis: np.ndarray | None = None


class SurfaceContact:
    """One surface rendered through a proxy. State: `in_contact`, `proxy`, `normal`, `force`."""

    def __init__(self, surface: Surface, material: ContactMaterial, tool_radius: float = 0.0):
        self.surface, self.material, self.tool_radius = surface, material, float(tool_radius)
        self.reset()

    @property
    def name(self) -> str:
        return getattr(self.surface, "name", type(self.surface).__name__)

    @property
    def stiffness(self) -> float:
        return self.material.stiffness_n_per_m

    @property
    def damping(self) -> float:
        return self.material.damping_n_s_per_m

    def reset(self) -> None:
        self.in_contact = False
        self._proxy = None  # lists of 3 floats while in contact
        self._normal = None
        self.force = np.zeros(3)

    @property
    def proxy(self) -> np.ndarray | None:
        """The proxy (the tool sphere's centre held on the surface), base frame; None out of contact."""
        return None if self._proxy is None else np.array(self._proxy)

    @property
    def normal(self) -> np.ndarray | None:
        """The outward surface normal at the proxy; None out of contact."""
        return None if self._normal is None else np.array(self._normal)

    def render(self, tool: ToolState) -> np.ndarray:
        """Force (3,) on the tool from this surface."""
        x = tool.position
        if not self._may_touch(x):
            return self._release()
        q, n, sd = self.surface.closest(x)
        if sd - self.tool_radius >= 0:
            return self._release()
        x = np.asarray(x, dtype=float).tolist()
        if not self.in_contact:
            self.in_contact, self._normal = True, np.asarray(n, dtype=float).tolist()
            self._proxy = [qi + ni * self.tool_radius for qi, ni in zip(q.tolist(), self._normal)]
        else:
            self._slide_proxy(x, tool.roller_axis)
        (p0, p1, p2), (n0, n1, n2), (x0, x1, x2) = self._proxy, self._normal, x
        s0, s1, s2 = p0 - x0, p1 - x1, p2 - x2  # spring from the tool to the proxy
        depth = s0 * n0 + s1 * n1 + s2 * n2
        if depth <= 0:
            return self._release()
        v0, v1, v2 = np.asarray(tool.velocity, dtype=float).tolist()
        k, damping = self.material.stiffness_n_per_m, self.material.damping_n_s_per_m * (v0 * n0 + v1 * n1 + v2 * n2)
        f0, f1, f2 = k * s0 - damping * n0, k * s1 - damping * n1, k * s2 - damping * n2
        drag = self._rolling_drag(tool, depth)
        if drag is not None:
            f0, f1, f2 = f0 + drag[0], f1 + drag[1], f2 + drag[2]
        fn = f0 * n0 + f1 * n1 + f2 * n2
        if fn < 0:  # a surface pushes, never pulls
            f0, f1, f2 = f0 - fn * n0, f1 - fn * n1, f2 - fn * n2
        self.force = np.array([f0, f1, f2])
        return self.force

    def _may_touch(self, x) -> bool:
        reach = self.surface.bounding_radius + self.tool_radius
        return math.isinf(reach) or np.linalg.norm(x - self.surface.center) <= reach

    def _release(self) -> np.ndarray:
        self.in_contact, self._proxy, self._normal = False, None, None
        self.force = np.zeros(3)
        return self.force

    def _slide_proxy(self, x: list, roller_axis) -> None:
        (n0, n1, n2), (p0, p1, p2), (x0, x1, x2) = self._normal, self._proxy, x
        depth = (p0 - x0) * n0 + (p1 - x1) * n1 + (p2 - x2) * n2
        goal = [x0 + n0 * depth, x1 + n1 * depth, x2 + n2 * depth]  # the tool moved onto the proxy's tangent plane
        slip = [goal[0] - p0, goal[1] - p1, goal[2] - p2]
        proxy = [p0, p1, p2]
        if roller_axis is not None:  # the roller rolls freely across its axis: only the axial part sticks
            axis = np.asarray(roller_axis, dtype=float).tolist()
            along_n = _dot3(axis, self._normal)
            axial = [ai - along_n * ni for ai, ni in zip(axis, self._normal)]
            if _norm3(axial) > 1e-6:
                length = _norm3(axial)
                axial = [ai / length for ai in axial]
                along = _dot3(slip, axial)
                proxy = [pi + (si - along * ai) for pi, si, ai in zip(proxy, slip, axial)]
                slip = [along * ai for ai in axial]
        k, fn = self.material.stiffness_n_per_m, self.material.stiffness_n_per_m * max(depth, 0.0)
        slip_len = _norm3(slip)
        if k * slip_len > self.material.static_friction * fn:  # outside the cone: slide to its edge
            keep = self.material.kinetic_friction * fn / k
            proxy = [gi - si * (keep / slip_len) for gi, si in zip(goal, slip)]  # |goal - proxy| = keep
        # Back onto the surface: from the proxy (the tool sphere's centre) while it is clearly
        # outside, which gives an unambiguous normal at edges; else from its contact point (which,
        # for a tool without radius, is the proxy itself: no second query).
        r = self.tool_radius
        q, n_new, sd = self.surface.closest(np.array(proxy))
        if r > 0 and not sd > 0.5 * r:
            q, n_new, _ = self.surface.closest(np.array([proxy[0] - r * n0, proxy[1] - r * n1, proxy[2] - r * n2]))
        (q0, q1, q2), (m0, m1, m2) = q.tolist(), np.asarray(n_new, dtype=float).tolist()
        self._proxy, self._normal = [q0 + m0 * r, q1 + m1 * r, q2 + m2 * r], [m0, m1, m2]

    def _rolling_drag(self, tool: ToolState, depth: float) -> list | None:
        """The roller's rolling resistance (3,), or None without one."""
        c = self.material.rolling_resistance
        if c == 0 or tool.roller_axis is None:
            return None
        roll_dir = _cross3(self._normal, np.asarray(tool.roller_axis, dtype=float).tolist())
        length = _norm3(roll_dir)
        if length < 1e-6:
            return None
        roll_dir = [r / length for r in roll_dir]
        v_roll = _dot3(np.asarray(tool.velocity, dtype=float).tolist(), roll_dir)
        # Coulomb rolling resistance, regularised over +-1 mm/s so it does not chatter at rest.
        scale = -c * self.stiffness * depth * min(max(v_roll / 1e-3, -1.0), 1.0)
        return [scale * r for r in roll_dir]


# ----------------------------------------------------------------------------------------------
# Virtual task objects: 1-DOF dynamics with spring, damping, Coulomb friction and end stops
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class OneDofParams:
    """m s'' + b s' + k (s - rest) = u + bias - friction, within [lower, upper] (inelastic stops).

    mass (kg, or kg m^2 for a hinge), stiffness (N/m or N m/rad), damping (N s/m or N m s/rad),
    Coulomb friction static/kinetic (N or N m), a constant bias (e.g. -m g for a lifted bar).
    """

    mass: float
    stiffness: float = 0.0
    rest: float = 0.0
    damping: float = 0.0
    static_friction: float = 0.0
    kinetic_friction: float | None = None
    bias: float = 0.0
    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self):
        _positive(self.mass, "mass")
        _positive(self.stiffness, "stiffness", allow_zero=True)
        _positive(self.damping, "damping", allow_zero=True)
        _positive(self.static_friction, "static_friction", allow_zero=True)
        if self.kinetic_friction is None:
            object.__setattr__(self, "kinetic_friction", self.static_friction)
        if not 0 <= self.kinetic_friction <= self.static_friction:
            raise ValueError("kinetic_friction: must be between 0 and static_friction")
        if not self.lower <= self.rest <= self.upper and self.stiffness > 0:
            raise ValueError("rest: must be between lower and upper")
        if not self.lower < self.upper:
            raise ValueError("lower: must be < upper")


class OneDof:
    """Exact zero-order-hold stepping of the linear part (scipy.linalg.expm), Coulomb friction with
    stiction, and end stops. State `s`, `v`."""

    def __init__(self, params: OneDofParams, dt: float, s0: float | None = None):
        self.params, self.dt = params, _positive(dt, "dt")
        p = params
        a = np.array([[0.0, 1.0], [-p.stiffness / p.mass, -p.damping / p.mass]])
        aug = np.zeros((3, 3))
        aug[:2, :2], aug[1, 2] = a, 1.0 / p.mass
        phi = expm(aug * self.dt)
        self._ad, self._bd = phi[:2, :2], phi[:2, 2]
        self.s = float(p.rest if s0 is None else s0)
        self.v = 0.0

    def step(self, force: float) -> None:
        """Advance one dt with the external `force` held constant over the step."""
        p = self.params
        drive = force + p.bias - p.stiffness * (self.s - p.rest)
        if abs(self.v) < 1e-9:
            if abs(drive) <= p.static_friction:  # stuck
                self.v = 0.0
                return
            friction = -math.copysign(p.kinetic_friction, drive)
        else:
            friction = -math.copysign(p.kinetic_friction, self.v)
        x = np.array([self.s - p.rest, self.v])
        nxt = self._ad @ x + self._bd * (force + p.bias + friction)
        s_new, v_new = nxt[0] + p.rest, nxt[1]
        if self.v != 0.0 and v_new * self.v < 0 and p.kinetic_friction > 0:
            v_new = 0.0  # friction stops the motion; it cannot reverse it within a step
        if s_new < p.lower or s_new > p.upper:
            s_new, v_new = min(max(s_new, p.lower), p.upper), 0.0
        self.s, self.v = float(s_new), float(v_new)


@dataclass(frozen=True)
class Coupling:
    """The virtual spring-damper between the tool and a grasped handle (N/m, N s/m)."""

    stiffness_n_per_m: float = 2000.0
    damping_n_s_per_m: float = 5.0

    def __post_init__(self):
        _positive(self.stiffness_n_per_m, "coupling.stiffness_n_per_m")
        _positive(self.damping_n_s_per_m, "coupling.damping_n_s_per_m", allow_zero=True)


class _GraspedObject:
    """A handle moved by 1-DOF dynamics; the tool holds it through a `Coupling`."""

    def __init__(self, params: OneDofParams, coupling: Coupling, dt: float, name: str):
        self.dynamics = OneDof(params, dt)
        self.coupling, self.name = coupling, name
        self.force = np.zeros(3)

    stiffness = property(lambda self: self.coupling.stiffness_n_per_m)
    damping = property(lambda self: self.coupling.damping_n_s_per_m)

    def reset(self) -> None:
        self.dynamics.s, self.dynamics.v = self.dynamics.params.rest, 0.0
        self.force = np.zeros(3)

    def render(self, tool: ToolState) -> np.ndarray:
        h, hv = self.handle_position(), self.handle_velocity()
        on_handle = self.coupling.stiffness_n_per_m * (tool.position - h) + self.coupling.damping_n_s_per_m * (tool.velocity - hv)
        self.dynamics.step(self._generalized(on_handle))
        self.force = -on_handle
        return self.force


class PrismaticObject(_GraspedObject):
    """A drawer (spring, friction, mass on rails along `axis`) or a lifted bar (gravity as `bias`,
    the support as the lower stop). Handle at `origin + axis * s`."""

    def __init__(self, origin, axis, params: OneDofParams, coupling: Coupling = Coupling(), dt: float = 0.001,
                 name: str = "prismatic"):
        super().__init__(params, coupling, dt, name)
        self.origin, self.axis = _vec(origin, 3, f"{name}.origin"), _unit(axis, f"{name}.axis")

    @classmethod
    def drawer(cls, origin, pull_direction, mass_kg=2.0, spring_n_per_m=50.0, friction_n=2.0, travel_m=0.4,
               **kw) -> "PrismaticObject":
        """A self-closing drawer (thesis ch. 5): spring toward closed, Coulomb friction of the rails."""
        params = OneDofParams(mass=mass_kg, stiffness=spring_n_per_m, rest=0.0, static_friction=friction_n,
                              lower=0.0, upper=travel_m)
        return cls(origin, pull_direction, params, name="drawer", **kw)

    @classmethod
    def bar(cls, rest_point, mass_kg=5.0, lift_m=1.0, **kw) -> "PrismaticObject":
        """A bar resting on a support at `rest_point`, lifted straight up: weight plus inertia."""
        params = OneDofParams(mass=mass_kg, bias=-9.81 * mass_kg, lower=0.0, upper=lift_m)
        return cls(rest_point, (0, 0, 1), params, name="bar", **kw)

    def handle_position(self):
        return self.origin + self.axis * self.dynamics.s

    def handle_velocity(self):
        return self.axis * self.dynamics.v

    def _generalized(self, force_on_handle):
        return float(np.dot(force_on_handle, self.axis))


class HingeObject(_GraspedObject):
    """A door on a hinge through `hinge_point` along `axis`, handle at `handle_offset` from the
    hinge (perpendicular to the axis) when closed; `params` in rotational units (kg m^2, N m/rad)."""

    def __init__(self, hinge_point, axis, handle_offset, params: OneDofParams, coupling: Coupling = Coupling(),
                 dt: float = 0.001, name: str = "hinge"):
        super().__init__(params, coupling, dt, name)
        self.hinge, self.axis = _vec(hinge_point, 3, f"{name}.hinge_point"), _unit(axis, f"{name}.axis")
        r0 = _vec(handle_offset, 3, f"{name}.handle_offset")
        self.r0 = r0 - np.dot(r0, self.axis) * self.axis
        if np.linalg.norm(self.r0) < 1e-6:
            raise ValueError(f"{name}.handle_offset: must have a component perpendicular to the axis")

    @classmethod
    def door(cls, hinge_point, axis, handle_offset, inertia_kg_m2=1.5, spring_nm_per_rad=5.0,
             damping_nm_s_per_rad=0.5, max_angle_rad=math.pi / 2, **kw) -> "HingeObject":
        """A self-closing door: torsional spring and damper, closed at 0, opening to `max_angle_rad`."""
        params = OneDofParams(mass=inertia_kg_m2, stiffness=spring_nm_per_rad, damping=damping_nm_s_per_rad,
                              lower=0.0, upper=max_angle_rad)
        return cls(hinge_point, axis, handle_offset, params, name="door", **kw)

    def _arm(self):
        rot = _axis_angle(self.axis, self.dynamics.s)
        return rot @ self.r0

    def handle_position(self):
        return self.hinge + self._arm()

    def handle_velocity(self):
        return cross(self.axis * self.dynamics.v, self._arm())

    def _generalized(self, force_on_handle):
        return float(np.dot(cross(self._arm(), force_on_handle), self.axis))


def _axis_angle(axis, angle):
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + s * k + (1 - c) * (k @ k)


# ----------------------------------------------------------------------------------------------
# The renderer: tool kinematics in, wrench out
# ----------------------------------------------------------------------------------------------

class ContactElement(Protocol):
    name: str
    stiffness: float
    damping: float
    force: np.ndarray

    def render(self, tool: ToolState) -> np.ndarray: ...
    def reset(self) -> None: ...


class ContactRenderer:
    """Sum of contact elements (surfaces, grasped objects) felt at the tool.

    dt: the rendering period (s). device_damping: the translational damping (N s/m) of the device the
    environment is coupled to (the admittance damping); every element must satisfy Colgate's bound
    device_damping > K dt/2 + |B| or the constructor raises `PassivityError` naming it.
    """

    def __init__(self, elements: Sequence[ContactElement], dt: float, device_damping: float, tool: Tool = Tool()):
        self.elements = list(elements)
        self.dt, self.tool = _positive(dt, "dt"), tool
        self.device_damping = _positive(device_damping, "device_damping", allow_zero=True)
        for i, el in enumerate(self.elements):
            require_passive(el.stiffness, el.damping, self.dt, self.device_damping, where=f"contacts[{i}] ({el.name})")
        self._offset = np.asarray(tool.offset_m, dtype=float)
        self._offset_floats = self._offset.tolist()
        self._roller = None if tool.roller_axis is None else _unit(tool.roller_axis, "tool.roller_axis")
        self.tool_state = ToolState(np.zeros(3), np.zeros(3))

    @classmethod
    def for_surfaces(cls, surfaces: Sequence[Surface], material: ContactMaterial, dt: float, device_damping: float,
                     tool: Tool = Tool()) -> "ContactRenderer":
        return cls([SurfaceContact(s, material, tool.radius_m) for s in surfaces], dt, device_damping, tool)

    @classmethod
    def from_model(cls, model, data, prefix: str, material: ContactMaterial, dt: float, device_damping: float,
                   tool: Tool = Tool(), frame_body: str | None = "robot/base") -> "ContactRenderer":
        """Render the surfaces of the geoms of a compiled MuJoCo model whose names start with
        `prefix`, expressed in the arm's base frame (`frame_body`) as the driver's state is."""
        surfaces = surfaces_from_model(model, data, prefix, frame_body)
        return cls.for_surfaces(surfaces, material, dt, device_damping, tool)

    def reset(self) -> None:
        for el in self.elements:
            el.reset()

    def tool_point(self, flange_pos, flange_quat, flange_twist) -> ToolState:
        rot = rotation_rows(flange_quat)
        r0, r1, r2 = _matvec3(rot, self._offset_floats)
        p0, p1, p2 = np.asarray(flange_pos, dtype=float).tolist()
        v0, v1, v2, w0, w1, w2 = np.asarray(flange_twist, dtype=float).tolist()
        pos = np.array([p0 + r0, p1 + r1, p2 + r2])
        vel = np.array([v0 + (w1 * r2 - w2 * r1), v1 + (w2 * r0 - w0 * r2), v2 + (w0 * r1 - w1 * r0)])
        axis = None if self._roller is None else np.array(_matvec3(rot, self._roller.tolist()))
        return ToolState(pos, vel, axis)

    def render(self, flange_pos, flange_quat, flange_twist) -> np.ndarray:
        """Wrench (6,) on the tool: force (N) and torque (N m) about the flange origin, base axes.
        flange_twist: (6,) linear (m/s) then angular (rad/s) velocity of the flange, base axes."""
        tool = self.tool_point(flange_pos, flange_quat, flange_twist)
        self.tool_state = tool
        f0 = f1 = f2 = 0.0
        for el in self.elements:
            e0, e1, e2 = el.render(tool).tolist()
            f0, f1, f2 = f0 + e0, f1 + e1, f2 + e2
        (t0, t1, t2), (p0, p1, p2) = tool.position.tolist(), np.asarray(flange_pos, dtype=float).tolist()
        r0, r1, r2 = t0 - p0, t1 - p1, t2 - p2  # lever from the flange origin
        return np.array([f0, f1, f2, r1 * f2 - r2 * f1, r2 * f0 - r0 * f2, r0 * f1 - r1 * f0])

    @property
    def in_contact(self) -> bool:
        return any(getattr(el, "in_contact", False) or np.any(el.force) for el in self.elements)
