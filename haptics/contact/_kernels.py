"""The per-tick math of contact rendering, compiled (numba, cached on disk): the tool point from the
flange pose, the closest point of each surface, the proxy contact with friction and roller, the
1-DOF object dynamics, and the wrench about the flange.

Imported where the objects are built (`ContactRenderer`, `SurfaceContact`, the shapes, `OneDof`), so
importing `haptics` does not load numba. Each kernel works on float64 arrays bound once at
construction (parameters, state) and writes into output buffers; the float expressions are those
of the Python they replace, in the same order (no fastmath), so the results are the same.

Layouts:
- tool buffer (TOOL_LEN,): position (3), velocity (3), roller axis (3), has a roller (1.0 / 0.0),
  lever from the flange origin to the tool point (3), as `tool_point` writes it
- surface parameters, by kind: PLANE point (3), normal (3); BOX centre (3), half extents (3),
  rotation row-major (9); SPHERE centre (3), radius; CAPSULE p0 (3), p1 (3), radius; CYLINDER
  centre (3), radius, half length, rotation row-major (9); MESH none (its arrays are passed)
- contact material (MAT_LEN,): stiffness, damping, static and kinetic friction, rolling
  resistance, tool radius, reach (bounding radius + tool radius, inf when unbounded), centre (3)
- contact state (7,): in contact (1.0 / 0.0), proxy (3), normal (3)
- 1-DOF parameters (ONE_DOF_LEN,): stiffness, rest, bias, static and kinetic friction, lower,
  upper, Ad row-major (4), Bd (2); state (2,): s, v
- prismatic parameters (8,): origin (3), axis (3), coupling stiffness, coupling damping
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, types

from .._kernel_math import py_max, py_min

from .. import _mesh_query
from .geometry import EPS

PLANE, BOX, SPHERE, CAPSULE, CYLINDER, MESH = 0, 1, 2, 3, 4, 5
MAT_LEN = 10
ONE_DOF_LEN = 13

# the mesh arrays passed for a surface without a mesh (one specialisation for every kind)
NO_TRI, NO_BOUNDS, NO_LINKS = np.zeros((1, 15)), np.zeros((1, 6)), np.zeros((1, 4), dtype=np.int64)


# --------------------------------------------------------------------------- the tool point

_IN = types.Array(types.float64, 1, "A", readonly=True)  # any 1-D float64 array; anything else is a TypeError


@njit(types.void(_IN, _IN, _IN, _IN, _IN, types.boolean, types.float64[::1]), cache=True)
def tool_point(pos, quat, twist, offset, roller, has_roller, out):
    """The tool point (position, velocity, roller axis, lever) of the flange pose into `out`
    (the tool buffer). `rotation_rows` of the quaternion, then p + R offset, v + w x (R offset)."""
    if pos.shape[0] != 3 or quat.shape[0] != 4 or twist.shape[0] != 6:
        raise ValueError("flange_pos, flange_quat, flange_twist: must be 3, 4 and 6 numbers")
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    scale = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w * scale, x * scale, y * scale, z * scale
    a00, a01, a02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    a10, a11, a12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    a20, a21, a22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    o0, o1, o2 = offset[0], offset[1], offset[2]
    r0 = a00 * o0 + a01 * o1 + a02 * o2
    r1 = a10 * o0 + a11 * o1 + a12 * o2
    r2 = a20 * o0 + a21 * o1 + a22 * o2
    p0, p1, p2 = pos[0], pos[1], pos[2]
    v0, v1, v2, w0, w1, w2 = twist[0], twist[1], twist[2], twist[3], twist[4], twist[5]
    t0, t1, t2 = p0 + r0, p1 + r1, p2 + r2
    out[0], out[1], out[2] = t0, t1, t2
    out[3], out[4], out[5] = v0 + (w1 * r2 - w2 * r1), v1 + (w2 * r0 - w0 * r2), v2 + (w0 * r1 - w1 * r0)
    if has_roller:
        e0, e1, e2 = roller[0], roller[1], roller[2]
        out[6] = a00 * e0 + a01 * e1 + a02 * e2
        out[7] = a10 * e0 + a11 * e1 + a12 * e2
        out[8] = a20 * e0 + a21 * e1 + a22 * e2
        out[9] = 1.0
    else:
        out[6] = out[7] = out[8] = 0.0
        out[9] = 0.0
    out[10], out[11], out[12] = t0 - p0, t1 - p1, t2 - p2  # the lever, as the tool point minus the flange


@njit(cache=True)
def wrench_torque(tool, wrench):
    """The torque (wrench[3:6]) about the flange origin of the summed force wrench[0:3]."""
    r0, r1, r2 = tool[10], tool[11], tool[12]
    f0, f1, f2 = wrench[0], wrench[1], wrench[2]
    wrench[3], wrench[4], wrench[5] = r1 * f2 - r2 * f1, r2 * f0 - r0 * f2, r0 * f1 - r1 * f0


@njit(cache=True)
def _add(tool, wrench, f0, f1, f2):
    """An element's force added to the sum wrench[0:3], and the torque of the sum so far (so the
    wrench is whole after the last element, whichever it is)."""
    wrench[0], wrench[1], wrench[2] = wrench[0] + f0, wrench[1] + f1, wrench[2] + f2
    wrench_torque(tool, wrench)


@njit(cache=True)
def add_force(tool, wrench, force):
    """`_add` of an element rendered in Python (its force (3,))."""
    _add(tool, wrench, force[0], force[1], force[2])


# --------------------------------------------------------------------------- closest points

@njit(cache=True)
def _plane(s, x0, x1, x2):
    p0, p1, p2, n0, n1, n2 = s[0], s[1], s[2], s[3], s[4], s[5]
    d = (x0 - p0) * n0 + (x1 - p1) * n1 + (x2 - p2) * n2
    return x0 - d * n0, x1 - d * n1, x2 - d * n2, n0, n1, n2, d


@njit(cache=True)
def _box(s, x0, x1, x2):
    c0, c1, c2, h0, h1, h2 = s[0], s[1], s[2], s[3], s[4], s[5]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13], s[14]
    d0, d1, d2 = x0 - c0, x1 - c1, x2 - c2
    p0 = r00 * d0 + r10 * d1 + r20 * d2  # rot.T @ d
    p1 = r01 * d0 + r11 * d1 + r21 * d2
    p2 = r02 * d0 + r12 * d1 + r22 * d2
    if not (abs(p0) <= h0 and abs(p1) <= h1 and abs(p2) <= h2):  # outside (or NaN)
        q0, q1, q2 = py_min(py_max(p0, -h0), h0), py_min(py_max(p1, -h1), h1), py_min(py_max(p2, -h2), h2)
        e0, e1, e2 = p0 - q0, p1 - q1, p2 - q2
        d = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        e0, e1, e2 = e0 / d, e1 / d, e2 / d
        return (c0 + r00 * q0 + r01 * q1 + r02 * q2, c1 + r10 * q0 + r11 * q1 + r12 * q2,
                c2 + r20 * q0 + r21 * q1 + r22 * q2,
                r00 * e0 + r01 * e1 + r02 * e2, r10 * e0 + r11 * e1 + r12 * e2, r20 * e0 + r21 * e1 + r22 * e2, d)
    g0, g1, g2 = h0 - abs(p0), h1 - abs(p1), h2 - abs(p2)
    axis, gap = 0, g0  # the first of equal gaps, as argmin
    if g1 < gap:
        axis, gap = 1, g1
    if g2 < gap:
        axis, gap = 2, g2
    if axis == 0:
        sign = 1.0 if p0 >= 0 else -1.0
        p0 = sign * h0
        n0, n1, n2 = sign * r00, sign * r10, sign * r20
    elif axis == 1:
        sign = 1.0 if p1 >= 0 else -1.0
        p1 = sign * h1
        n0, n1, n2 = sign * r01, sign * r11, sign * r21
    else:
        sign = 1.0 if p2 >= 0 else -1.0
        p2 = sign * h2
        n0, n1, n2 = sign * r02, sign * r12, sign * r22
    return (c0 + r00 * p0 + r01 * p1 + r02 * p2, c1 + r10 * p0 + r11 * p1 + r12 * p2,
            c2 + r20 * p0 + r21 * p1 + r22 * p2, n0, n1, n2, -gap)


@njit(cache=True)
def _ball(c0, c1, c2, radius, x0, x1, x2):
    """A sphere's closest point (centre c, radius) to x."""
    e0, e1, e2 = x0 - c0, x1 - c1, x2 - c2
    r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if r > EPS:
        n0, n1, n2 = e0 / r, e1 / r, e2 / r
    else:
        n0, n1, n2 = 0.0, 0.0, 1.0
    return c0 + n0 * radius, c1 + n1 * radius, c2 + n2 * radius, n0, n1, n2, r - radius


@njit(cache=True)
def _capsule(s, x0, x1, x2):
    a0, a1, a2, b0, b1, b2, radius = s[0], s[1], s[2], s[3], s[4], s[5], s[6]
    g0, g1, g2 = b0 - a0, b1 - a1, b2 - a2
    t = ((x0 - a0) * g0 + (x1 - a1) * g1 + (x2 - a2) * g2) / py_max(g0 * g0 + g1 * g1 + g2 * g2, EPS)
    t = py_max(py_min(t, 1.0), 0.0) if t == t else t  # np.clip keeps a NaN
    return _ball(a0 + t * g0, a1 + t * g1, a2 + t * g2, radius, x0, x1, x2)


@njit(cache=True)
def _cylinder(s, x0, x1, x2):
    c0, c1, c2, radius, half = s[0], s[1], s[2], s[3], s[4]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12], s[13]
    d0, d1, d2 = x0 - c0, x1 - c1, x2 - c2
    p0 = r00 * d0 + r10 * d1 + r20 * d2  # rot.T @ d
    p1 = r01 * d0 + r11 * d1 + r21 * d2
    p2 = r02 * d0 + r12 * d1 + r22 * d2
    rho = math.hypot(p0, p1)
    if rho > EPS:
        u0, u1 = p0 / rho, p1 / rho
    else:
        u0, u1 = 1.0, 0.0
    dr, dz = rho - radius, abs(p2) - half
    sz = 1.0 if p2 >= 0 else -1.0
    if dr <= 0 and dz <= 0:  # inside: leave through the nearer of side wall and cap
        if dr > dz:
            q0, q1, q2, m0, m1, m2, d = u0 * radius, u1 * radius, p2, u0, u1, 0.0, dr
        else:
            q0, q1, q2, m0, m1, m2, d = p0, p1, sz * half, 0.0, 0.0, sz, dz
    else:
        reach = py_min(rho, radius)
        q0, q1 = u0 * reach, u1 * reach
        q2 = py_max(py_min(p2, half), -half) if p2 == p2 else p2
        e0, e1, e2 = p0 - q0, p1 - q1, p2 - q2
        d = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        m0, m1, m2 = e0 / d, e1 / d, e2 / d
    return (c0 + (r00 * q0 + r01 * q1 + r02 * q2), c1 + (r10 * q0 + r11 * q1 + r12 * q2),
            c2 + (r20 * q0 + r21 * q1 + r22 * q2),
            r00 * m0 + r01 * m1 + r02 * m2, r10 * m0 + r11 * m1 + r12 * m2, r20 * m0 + r21 * m1 + r22 * m2, d)


@njit(cache=True)
def _closest(kind, s, tri, bounds, links, x0, x1, x2):
    if kind == PLANE:
        return _plane(s, x0, x1, x2)
    if kind == BOX:
        return _box(s, x0, x1, x2)
    if kind == SPHERE:
        return _ball(s[0], s[1], s[2], s[3], x0, x1, x2)
    if kind == CAPSULE:
        return _capsule(s, x0, x1, x2)
    if kind == CYLINDER:
        return _cylinder(s, x0, x1, x2)
    return _mesh_query.closest_signed(x0, x1, x2, tri, bounds, links)


@njit(cache=True)
def closest(kind, s, tri, bounds, links, x0, x1, x2):
    """(closest point (3 floats), outward normal (3 floats), signed distance) of surface `kind`
    with parameters `s` (and, for a mesh, its arrays) to the point x."""
    return _closest(kind, s, tri, bounds, links, x0, x1, x2)


# --------------------------------------------------------------------------- proxy contact

@njit(cache=True)
def _release(st, tool, force, wrench):
    st[0] = 0.0
    force[0] = force[1] = force[2] = 0.0
    _add(tool, wrench, 0.0, 0.0, 0.0)


@njit(cache=True)
def _slide_proxy(kind, s, tri, bounds, links, m, st, x0, x1, x2, tool):
    """The proxy slides on the surface, held by friction (and the roller's free rolling)."""
    n0, n1, n2, p0, p1, p2 = st[4], st[5], st[6], st[1], st[2], st[3]
    depth = (p0 - x0) * n0 + (p1 - x1) * n1 + (p2 - x2) * n2
    g0, g1, g2 = x0 + n0 * depth, x1 + n1 * depth, x2 + n2 * depth  # the tool moved onto the proxy's tangent plane
    s0, s1, s2 = g0 - p0, g1 - p1, g2 - p2
    if tool[9] != 0.0:  # the roller rolls freely across its axis: only the axial part sticks
        a0, a1, a2 = tool[6], tool[7], tool[8]
        along_n = a0 * n0 + a1 * n1 + a2 * n2
        e0, e1, e2 = a0 - along_n * n0, a1 - along_n * n1, a2 - along_n * n2
        if math.sqrt(e0 * e0 + e1 * e1 + e2 * e2) > 1e-6:
            length = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            e0, e1, e2 = e0 / length, e1 / length, e2 / length
            along = s0 * e0 + s1 * e1 + s2 * e2
            p0, p1, p2 = p0 + (s0 - along * e0), p1 + (s1 - along * e1), p2 + (s2 - along * e2)
            s0, s1, s2 = along * e0, along * e1, along * e2
    k = m[0]
    fn = k * py_max(depth, 0.0)
    slip_len = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    if k * slip_len > m[2] * fn:  # outside the cone: slide to its edge
        keep = m[3] * fn / k
        p0, p1, p2 = g0 - s0 * (keep / slip_len), g1 - s1 * (keep / slip_len), g2 - s2 * (keep / slip_len)
    # Back onto the surface: from the proxy (the tool sphere's centre) while it is clearly outside,
    # which gives an unambiguous normal at edges; else from its contact point (which, for a tool
    # without radius, is the proxy itself: no second query).
    r = m[5]
    q0, q1, q2, m0, m1, m2, sd = _closest(kind, s, tri, bounds, links, p0, p1, p2)
    if r > 0 and not sd > 0.5 * r:
        q0, q1, q2, m0, m1, m2, _ = _closest(kind, s, tri, bounds, links, p0 - r * n0, p1 - r * n1, p2 - r * n2)
    st[1], st[2], st[3] = q0 + m0 * r, q1 + m1 * r, q2 + m2 * r
    st[4], st[5], st[6] = m0, m1, m2


@njit(cache=True)
def surface_contact(kind, s, tri, bounds, links, m, st, tool, force, wrench):
    """One tick of proxy contact on a surface: the state `st` steps, the force on the tool goes
    into `force` (3,) and is added to the wrench (`_add`)."""
    x0, x1, x2 = tool[0], tool[1], tool[2]
    reach = m[6]
    if not math.isinf(reach) and not math.sqrt((x0 - m[7]) ** 2 + (x1 - m[8]) ** 2 + (x2 - m[9]) ** 2) <= reach:
        _release(st, tool, force, wrench)
        return
    q0, q1, q2, c0, c1, c2, sd = _closest(kind, s, tri, bounds, links, x0, x1, x2)
    r = m[5]
    if sd - r >= 0:
        _release(st, tool, force, wrench)
        return
    if st[0] == 0.0:
        st[0] = 1.0
        st[4], st[5], st[6] = c0, c1, c2
        st[1], st[2], st[3] = q0 + c0 * r, q1 + c1 * r, q2 + c2 * r
    else:
        _slide_proxy(kind, s, tri, bounds, links, m, st, x0, x1, x2, tool)
    p0, p1, p2, n0, n1, n2 = st[1], st[2], st[3], st[4], st[5], st[6]
    s0, s1, s2 = p0 - x0, p1 - x1, p2 - x2  # spring from the tool to the proxy
    depth = s0 * n0 + s1 * n1 + s2 * n2
    if depth <= 0:
        _release(st, tool, force, wrench)
        return
    v0, v1, v2 = tool[3], tool[4], tool[5]
    k, damping = m[0], m[1] * (v0 * n0 + v1 * n1 + v2 * n2)
    f0, f1, f2 = k * s0 - damping * n0, k * s1 - damping * n1, k * s2 - damping * n2
    c = m[4]
    if not (c == 0 or tool[9] == 0.0):  # the roller's rolling resistance
        a0, a1, a2 = tool[6], tool[7], tool[8]
        d0, d1, d2 = n1 * a2 - n2 * a1, n2 * a0 - n0 * a2, n0 * a1 - n1 * a0
        length = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if not length < 1e-6:
            d0, d1, d2 = d0 / length, d1 / length, d2 / length
            v_roll = v0 * d0 + v1 * d1 + v2 * d2
            # Coulomb rolling resistance, regularised over +-1 mm/s so it does not chatter at rest.
            scale = -c * k * depth * py_min(py_max(v_roll / 1e-3, -1.0), 1.0)
            f0, f1, f2 = f0 + scale * d0, f1 + scale * d1, f2 + scale * d2
    fn = f0 * n0 + f1 * n1 + f2 * n2
    if fn < 0:  # a surface pushes, never pulls
        f0, f1, f2 = f0 - fn * n0, f1 - fn * n1, f2 - fn * n2
    force[0], force[1], force[2] = f0, f1, f2
    _add(tool, wrench, f0, f1, f2)


# --------------------------------------------------------------------------- 1-DOF objects

@njit(cache=True)
def _one_dof(p, st, force):
    k, rest, bias, mu_s, mu_k, lower, upper = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    s, v = st[0], st[1]
    drive = force + bias - k * (s - rest)
    if abs(v) < 1e-9:
        if abs(drive) <= mu_s:  # stuck
            st[1] = 0.0
            return
        friction = -math.copysign(mu_k, drive)
    else:
        friction = -math.copysign(mu_k, v)
    x0, x1 = s - rest, v  # [s - rest, v]' = Ad [s - rest, v] + Bd u
    u = force + bias + friction
    s_new, v_new = (p[7] * x0 + p[8] * x1) + p[11] * u + rest, (p[9] * x0 + p[10] * x1) + p[12] * u
    if v != 0.0 and v_new * v < 0 and mu_k > 0:
        v_new = 0.0  # friction stops the motion; it cannot reverse it within a step
    if s_new < lower or s_new > upper:
        s_new, v_new = py_min(py_max(s_new, lower), upper), 0.0
    st[0], st[1] = s_new, v_new


@njit(cache=True)
def one_dof(p, st, force):
    """One zero-order-hold step of the 1-DOF dynamics (parameters p, state st = [s, v]) under `force`."""
    _one_dof(p, st, force)


@njit(cache=True)
def prismatic(g, p, st, tool, force, wrench):
    """One tick of a handle on a straight rail (handle = origin + axis s) held by the coupling:
    the force on the handle steps the 1-DOF state; its opposite, on the tool, into `force` and the wrench (`_add`)."""
    o0, o1, o2, a0, a1, a2, k, b = g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7]
    x0, x1, x2, v0, v1, v2 = tool[0], tool[1], tool[2], tool[3], tool[4], tool[5]
    s, sv = st[0], st[1]
    f0 = k * (x0 - (o0 + a0 * s)) + b * (v0 - a0 * sv)
    f1 = k * (x1 - (o1 + a1 * s)) + b * (v1 - a1 * sv)
    f2 = k * (x2 - (o2 + a2 * s)) + b * (v2 - a2 * sv)
    _one_dof(p, st, f0 * a0 + f1 * a1 + f2 * a2)
    force[0], force[1], force[2] = -f0, -f1, -f2
    _add(tool, wrench, -f0, -f1, -f2)
