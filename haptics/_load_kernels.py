"""The per-tick math of the task loads (`haptics.task_loads`), compiled (numba, cached on disk): the
carried box on its supports and the ch. 3 tilting bar. The float expressions are those of the
Python they replace, in the same order (no fastmath), so the results are the same.

Imported by the loads on construction, so importing `haptics` does not load numba. The tool comes
as the contact kernels' tool buffer (`haptics.contact._kernels`: position, velocity, ...); each
kernel writes the force on the tool into `force` (3,) and adds it to the wrench (`_add`: the force
to wrench[0:3], and the torque of the sum).

Layouts:
- carried load parameters (6,): coupling stiffness, coupling damping, mass, dt, bottom offset, friction
- supports (S, 7): top height, centre x, y, half sizes (2), axis_x (2)
- tilting bar parameters (14,): coupling stiffness, coupling damping, length, dt, direction (3), bar
  mass, slider mass, spring (both), slider travel, slider damping, the stops (2)
"""
from __future__ import annotations

import math

from numba import njit

from ._kernel_math import py_max, py_min
from .contact._kernels import _add

GRAVITY = 9.81  # as task_loads.GRAVITY


@njit(cache=True)
def _support_height(supports, x, y, below):
    """The highest support top under (x, y) not above `below`; -inf without one."""
    found, best = False, -math.inf
    for i in range(supports.shape[0]):
        h, cx, cy, hx, hy, ax, ay = (supports[i, 0], supports[i, 1], supports[i, 2], supports[i, 3], supports[i, 4],
                                     supports[i, 5], supports[i, 6])
        dx, dy = x - cx, y - cy
        if abs(dx * ax + dy * ay) <= hx and abs(-dx * ay + dy * ax) <= hy and h <= below + 1e-6:
            if not found:
                found, best = True, h
            elif h > best:
                best = h
    return best


@njit(cache=True)
def carried_load(p, supports, position, velocity, tool, new_position, new_velocity, force, wrench):
    """One tick of the carried box: the point mass under gravity and the coupling steps from
    (position, velocity) to (new_position, new_velocity), resting on the highest support under it.
    Returns whether it rests."""
    k, b, m, dt, offset, mu = p[0], p[1], p[2], p[3], p[4], p[5]
    x0, x1, x2, u0, u1, u2 = tool[0], tool[1], tool[2], tool[3], tool[4], tool[5]
    p0, p1, p2, w0, w1, w2 = position[0], position[1], position[2], velocity[0], velocity[1], velocity[2]
    f0, f1, f2 = k * (x0 - p0) + b * (u0 - w0), k * (x1 - p1) + b * (u1 - w1), k * (x2 - p2) + b * (u2 - w2)  # on the load
    before = p2 - offset
    step = dt / m
    v0, v1, v2 = w0 + (f0 + 0.0) * step, w1 + (f1 + 0.0) * step, w2 + (f2 + -m * GRAVITY) * step
    q0, q1, q2 = p0 + v0 * dt, p1 + v1 * dt, p2 + v2 * dt
    floor = _support_height(supports, q0, q1, before)
    resting = q2 - offset <= floor
    if resting:  # on the support: no falling through; friction against sliding
        q2, v2 = floor + offset, py_max(v2, 0.0)
        normal = py_max(0.0, m * GRAVITY - f2)
        speed = math.hypot(v0, v1)
        slow = mu * normal * dt / m
        scale = 0.0 if speed <= slow else 1.0 - slow / speed
        v0, v1 = v0 * scale, v1 * scale
        q0, q1 = p0 + v0 * dt, p1 + v1 * dt
    new_position[0], new_position[1], new_position[2] = q0, q1, q2
    new_velocity[0], new_velocity[1], new_velocity[2] = v0, v1, v2
    force[0], force[1], force[2] = -f0, -f1, -f2
    _add(tool, wrench, -f0, -f1, -f2)
    return resting


@njit(cache=True)
def tilting_bar(p, pivot, angle, rate, slider, slider_rate, tool, force, wrench):
    """One tick of the tilting bar held at the grip: returns the new (angle, rate, slider, slider rate)."""
    k, b, L, dt = p[0], p[1], p[2], p[3]
    d0, d1, d2 = p[4], p[5], p[6]
    bar_mass, slider_mass, spring, travel, slider_damping, lo, hi = p[7], p[8], p[9], p[10], p[11], p[12], p[13]
    th = angle
    c, s = math.cos(th), math.sin(th)
    q0, q1, q2 = pivot[0], pivot[1], pivot[2]
    x0, x1, x2, v0, v1, v2 = tool[0], tool[1], tool[2], tool[3], tool[4], tool[5]
    # d(grip)/d(theta) = L * (-dir sin - z cos): the tangent, and the grip's velocity along it
    t0, t1, t2 = -d0 * s - 0.0, -d1 * s - 0.0, -d2 * s - c
    lr = L * rate
    g0, g1, g2 = q0 + L * (d0 * c - 0.0), q1 + L * (d1 * c - 0.0), q2 + L * (d2 * c - s)  # handle_position()
    f0 = k * (x0 - g0) + b * (v0 - lr * t0)
    f1 = k * (x1 - g1) + b * (v1 - lr * t1)
    f2 = k * (x2 - g2) + b * (v2 - lr * t2)
    r = L / 2 + slider  # the slider's distance from the pivot
    torque = L * (f0 * t0 + f1 * t1 + f2 * t2)  # of the grip force about the pivot axis
    torque += c * GRAVITY * (bar_mass * L / 2 + slider_mass * r)  # weight lowers the grip
    inertia = bar_mass * L * L / 3 + slider_mass * r * r
    rate += torque / inertia * dt
    angle += rate * dt
    if not lo <= angle <= hi:
        angle, rate = py_min(py_max(angle, lo), hi), 0.0
    # the slider along the bar: gravity's component down the slope, springs, damping, end stops
    pull = slider_mass * GRAVITY * math.sin(angle) - spring * slider - slider_damping * slider_rate
    slider_rate += pull / slider_mass * dt
    slider += slider_rate * dt
    if abs(slider) > travel:
        slider, slider_rate = math.copysign(travel, slider), 0.0
    force[0], force[1], force[2] = -f0, -f1, -f2
    _add(tool, wrench, -f0, -f1, -f2)
    return angle, rate, slider, slider_rate
