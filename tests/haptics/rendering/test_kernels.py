"""The compiled contact steps (haptics.contact._kernels, haptics._load_kernels) against references
spelled out here: penalty springs along the normal for a plane and a box face, the proxy's
constraint and friction cone, trimesh's closest points on meshes, scipy's rotations for the tool
point, scipy's matrix exponential for the 1-DOF step, and numpy forms of the task loads."""
import copy
import math

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from haptics.contact import (Box, Capsule, ContactMaterial, ContactRenderer, Coupling, Cylinder, MeshSurface, OneDof,
                             OneDofParams, Plane, PrismaticObject, Sphere, SurfaceContact, Tool, ToolState)
from haptics.task_loads import CarriedLoad, Latch, Support, TiltingBar

K = 2000.0
finite = st.floats(-1.0, 1.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
quats = st.tuples(*[st.floats(-1.0, 1.0, allow_nan=False)] * 4).filter(lambda q: np.linalg.norm(q) > 0.1)
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def tool_at(x, v=(0, 0, 0), axis=None):
    return ToolState(np.asarray(x, float), np.asarray(v, float), None if axis is None else np.asarray(axis, float))


def rotation(quat_wxyz) -> np.ndarray:
    return Rotation.from_quat(np.asarray(quat_wxyz, float)[[1, 2, 3, 0]]).as_matrix()


# --- the tool point ---------------------------------------------------------------------------

@SETTINGS
@given(pos=vec3, quat=quats, v=vec3, w=vec3, offset=vec3, roller=st.none() | vec3.filter(lambda a: np.linalg.norm(a) > 0.1))
def test_the_tool_point_is_the_rigid_body_point_of_the_flange(pos, quat, v, w, offset, roller):
    renderer = ContactRenderer([], 0.001, 30.0, Tool(offset, 0.0, roller))
    tool = renderer.tool_point(np.array(pos), np.array(quat), np.array([*v, *w]))
    lever = rotation(quat) @ np.array(offset)
    np.testing.assert_allclose(tool.position, np.array(pos) + lever, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tool.velocity, np.array(v) + np.cross(w, lever), rtol=0, atol=1e-12)
    if roller is None:
        assert tool.roller_axis is None
    else:
        np.testing.assert_allclose(tool.roller_axis, rotation(quat) @ (np.array(roller) / np.linalg.norm(roller)),
                                   rtol=0, atol=1e-12)


def test_the_tool_point_takes_tuples_and_refuses_short_vectors():
    renderer = ContactRenderer([], 0.001, 30.0, Tool((0.0, 0.0, 0.1)))
    assert np.allclose(renderer.tool_point((0, 0, 0), (1, 0, 0, 0), (0, 0, 0, 0, 0, 0)).position, [0, 0, 0.1])
    with pytest.raises(ValueError, match="flange_twist"):
        renderer.render(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3))


def test_each_tick_gives_fresh_arrays():
    """Whoever keeps last tick's tool state, force or wrench keeps last tick's values."""
    plane = SurfaceContact(Plane((0, 0, 0), (0, 0, 1)), ContactMaterial(K))
    renderer = ContactRenderer([plane], 0.001, 30.0)
    first = renderer.render(np.array([0, 0, -0.001]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    tool, force = renderer.tool_state, plane.force
    renderer.render(np.array([0, 0, -0.002]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    assert first[2] == pytest.approx(K * 0.001) and force[2] == pytest.approx(K * 0.001)
    assert tool.position[2] == -0.001 and renderer.tool_state.position[2] == -0.002


class Halved:
    """A wrapper that delegates every other attribute to its element (as a crossfade does)."""

    def __init__(self, element):
        self.element, self.calls = element, 0

    def __getattr__(self, name):
        return getattr(self.__dict__["element"], name)

    def render(self, tool):
        self.calls += 1
        self.force = 0.5 * self.element.render(tool)
        return self.force


class Doubled(SurfaceContact):
    def render(self, tool):
        return 2.0 * super().render(tool)


def test_a_wrapper_or_a_subclass_is_rendered_through_its_own_render():
    wall = SurfaceContact(Plane((0, 0, 0), (0, 0, 1)), ContactMaterial(K))
    wrapped, doubled = Halved(wall), Doubled(Plane((0, 0, 0), (0, 0, 1)), ContactMaterial(K))
    renderer = ContactRenderer([wrapped, doubled], 0.001, 30.0)
    wrench = renderer.render(np.array([0, 0, -0.001]), np.array([1.0, 0, 0, 0]), np.zeros(6))
    assert wrapped.calls == 1 and wrench[2] == pytest.approx((0.5 + 2.0) * K * 0.001)


# --- penalty springs: a plane and a box face ------------------------------------------------------

@SETTINGS
@given(point=vec3, normal=vec3.filter(lambda n: np.linalg.norm(n) > 0.1), x=vec3, v=vec3,
       damping=st.floats(0.0, 20.0))
def test_first_touch_of_a_plane_is_the_spring_along_its_normal_that_never_pulls(point, normal, x, v, damping):
    n = np.array(normal) / np.linalg.norm(normal)
    contact = SurfaceContact(Plane(point, normal), ContactMaterial(K, damping))
    force = contact.render(tool_at(x, v))
    depth = float(np.dot(np.array(point) - x, n))
    if not contact.in_contact:
        assert depth <= 1e-12 and np.array_equal(force, np.zeros(3))
        return
    expected = (K * depth - damping * float(np.dot(v, n))) * n
    expected = np.maximum(np.dot(expected, n), 0.0) * n
    np.testing.assert_allclose(force, expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(contact.proxy, np.array(x) + depth * n, rtol=0, atol=1e-12)  # on the plane


@SETTINGS
@given(quat=quats, half=st.tuples(*[st.floats(0.05, 0.3)] * 3), local=st.tuples(*[st.floats(-0.99, 0.99)] * 3),
       radius=st.sampled_from([0.0, 0.01]))
def test_first_touch_of_a_box_is_the_spring_out_of_its_nearest_face(quat, half, local, radius):
    centre = np.array([0.4, -0.1, 0.2])
    rot, h = rotation(quat), np.array(half)
    p = np.array(local) * h  # inside the box, in its frame
    gaps = h - np.abs(p)
    assume(np.sort(gaps)[1] - np.sort(gaps)[0] > 1e-6)  # one nearest face
    axis = int(np.argmin(gaps))
    assume(abs(p[axis]) > 1e-6)  # nearer one of its two sides
    outward = rot[:, axis] * (1.0 if p[axis] >= 0 else -1.0)
    contact = SurfaceContact(Box(centre, half, quat), ContactMaterial(K), radius)
    x = centre + rot @ p
    force = contact.render(tool_at(x))
    np.testing.assert_allclose(force, K * (gaps[axis] + radius) * outward, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(contact.normal, outward, rtol=0, atol=1e-12)


def test_out_of_reach_of_a_bounded_surface_nothing_is_felt_and_the_proxy_lets_go():
    contact = SurfaceContact(Sphere((0, 0, 0), 0.1), ContactMaterial(K), 0.02)
    assert contact.render(tool_at((0.0, 0.0, 0.11)))[2] == pytest.approx(K * 0.01)
    assert contact.in_contact
    assert np.array_equal(contact.render(tool_at((0.0, 0.0, 0.5))), np.zeros(3)) and contact.proxy is None


# --- the proxy's constraint: on the surface, inside the friction cone ------------------------------

SURFACES = {
    "plane": lambda: Plane((0.0, 0.0, 0.0), (0.1, -0.2, 1.0)),
    "box": lambda: Box((0.0, 0.0, -0.1), (0.3, 0.2, 0.1), (0.95, 0.1, -0.2, 0.2)),
    "sphere": lambda: Sphere((0.0, 0.0, -0.2), 0.2),
    "capsule": lambda: Capsule((-0.2, 0.0, -0.1), (0.2, 0.05, -0.1), 0.1),
    "cylinder": lambda: Cylinder((0.0, 0.0, -0.15), 0.3, 0.15, (0.9, 0.3, 0.1, 0.0)),
}


@pytest.mark.parametrize("name", SURFACES)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31), radius=st.sampled_from([0.0, 0.01]), roller=st.booleans())
def test_the_proxy_stays_on_the_surface_and_the_force_inside_the_friction_cone(name, seed, radius, roller):
    mu_s, mu_k = 0.5, 0.3
    surface = SURFACES[name]()
    contact = SurfaceContact(surface, ContactMaterial(K, 0.0, mu_s, mu_k), radius)
    rng = np.random.default_rng(seed)
    x = surface.closest(np.array([0.0, 0.0, 0.3]))[0] + rng.normal(scale=0.003, size=3)
    axis = np.array([0.0, 1.0, 0.0]) if roller else None
    for _ in range(60):
        x = x + rng.normal(scale=0.002, size=3)
        force = contact.render(tool_at(x, axis=axis))
        if not contact.in_contact:
            assert np.array_equal(force, np.zeros(3))
            continue
        proxy, n = contact.proxy, contact.normal
        assert surface.closest(proxy)[2] == pytest.approx(radius, abs=1e-9)  # the sphere's centre a radius off
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(force, K * (proxy - x) - min(0.0, K * float(np.dot(proxy - x, n))) * n, atol=1e-9)
        fn = float(np.dot(force, n))
        assert fn > 0
        if name == "plane" and not roller:  # flat, and no free rolling: the force is inside the static cone
            tangential = np.linalg.norm(force - fn * n)
            assert tangential <= mu_s * fn * (1 + 1e-9) + 1e-12


# --- closest points on meshes: trimesh ------------------------------------------------------------

@pytest.mark.parametrize("make", [lambda: trimesh.creation.icosphere(2, 0.1),
                                  lambda: trimesh.creation.box((0.2, 0.1, 0.3)),
                                  lambda: trimesh.creation.annulus(0.05, 0.1, 0.05)])
def test_a_mesh_surfaces_closest_point_and_signed_distance_are_trimeshs(make):
    mesh = make()
    surface = MeshSurface(mesh.vertices, mesh.faces)
    points = np.random.default_rng(4).uniform(-0.2, 0.2, size=(120, 3))
    _, distance, _ = trimesh.proximity.closest_point(mesh, points)
    inside = mesh.contains(points)
    differ = 0
    for p, d, is_in in zip(points, distance, inside):
        q, n, sd = surface.closest(p)
        assert abs(sd) <= d + 1e-12  # trimesh's search is never nearer (it may stop at a farther face)
        differ += abs(sd) < d - 1e-9
        assert (sd < 0) == is_in
        assert trimesh.proximity.closest_point(mesh, q[None])[1][0] < 1e-9  # on the surface
        np.testing.assert_allclose(n, (p - q) / sd, atol=1e-9)  # outward, along the offset
    assert differ <= 0.05 * len(points)


def test_proxy_contact_on_a_mesh_is_the_penalty_spring_on_first_touch():
    mesh = trimesh.creation.box((0.2, 0.2, 0.2))
    contact = SurfaceContact(MeshSurface(mesh.vertices, mesh.faces), ContactMaterial(K))
    assert np.allclose(contact.render(tool_at((0.02, -0.03, 0.097))), [0, 0, K * 0.003], atol=1e-9)


# --- the analytic shapes against their numpy forms (as they were written) ------------------------

def numpy_closest(shape, x):
    if isinstance(shape, Sphere):
        diff = x - shape.center
        r = float(np.linalg.norm(diff))
        n = diff / r if r > 1e-12 else np.array([0.0, 0.0, 1.0])
        return shape.center + n * shape.radius, n, r - shape.radius
    if isinstance(shape, Capsule):
        seg = shape.p1 - shape.p0
        t = np.clip(np.dot(x - shape.p0, seg) / max(np.dot(seg, seg), 1e-12), 0.0, 1.0)
        return numpy_closest(Sphere(shape.p0 + t * seg, shape.radius), x)
    rot = rotation(shape.quat)
    p = rot.T @ (x - shape.center)
    rho = math.hypot(p[0], p[1])
    radial = np.array([p[0], p[1], 0.0]) / rho if rho > 1e-12 else np.array([1.0, 0.0, 0.0])
    dr, dz = rho - shape.radius, abs(p[2]) - shape.half_length
    sz = 1.0 if p[2] >= 0 else -1.0
    if dr <= 0 and dz <= 0:
        if dr > dz:
            q, n, d = np.array([*(radial[:2] * shape.radius), p[2]]), radial, dr
        else:
            q, n, d = np.array([p[0], p[1], sz * shape.half_length]), np.array([0, 0, sz]), dz
    else:
        q = np.array([*(radial[:2] * min(rho, shape.radius)), np.clip(p[2], -shape.half_length, shape.half_length)])
        d = float(np.linalg.norm(p - q))
        n = (p - q) / d
    return shape.center + rot @ q, rot @ n, float(d)


@pytest.mark.parametrize("name", ["sphere", "capsule", "cylinder"])
def test_sphere_capsule_and_cylinder_closest_equal_their_numpy_forms(name):
    shape = SURFACES[name]()
    for x in np.random.default_rng(6).normal(scale=0.3, size=(300, 3)):
        for got, want in zip(shape.closest(x), numpy_closest(shape, x)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


# --- 1-DOF objects -------------------------------------------------------------------------------

def test_a_frictionless_one_dof_step_is_the_matrix_exponential_of_the_oscillator():
    m, k, b, dt, force = 2.0, 50.0, 3.0, 0.001, 1.5
    dof = OneDof(OneDofParams(mass=m, stiffness=k, damping=b, rest=0.1), dt=dt, s0=0.2)
    x = np.array([0.1, 0.0, 1.0])  # [s - rest, v, 1]
    step = expm(np.array([[0.0, 1.0, 0.0], [-k / m, -b / m, force / m], [0.0, 0.0, 0.0]]) * dt)
    for _ in range(500):
        dof.step(force)
        x = step @ x
        assert dof.s - 0.1 == pytest.approx(x[0], abs=1e-12) and dof.v == pytest.approx(x[1], abs=1e-12)


def test_a_one_dof_with_friction_sticks_inside_stiction_stops_at_its_ends_and_friction_never_reverses_it():
    dof = OneDof(OneDofParams(mass=1.0, static_friction=2.0, kinetic_friction=1.0, lower=0.0, upper=0.01), dt=0.001)
    dof.step(1.9)
    assert dof.s == 0.0 and dof.v == 0.0  # stuck
    for _ in range(2000):
        dof.step(3.0)
    assert dof.s == 0.01 and dof.v == 0.0  # on the upper stop
    dof.s, dof.v = 0.005, 0.01
    dof.step(0.0)  # kinetic friction 1 N on 1 kg for 1 ms takes 1 mm/s off: the sign does not flip
    assert dof.v == pytest.approx(0.01 - 0.001, abs=1e-12)
    dof.v = 0.0005
    dof.step(0.0)
    assert dof.v == 0.0


@SETTINGS
@given(x=vec3, v=vec3, s=st.floats(0.0, 0.4), sv=st.floats(-1.0, 1.0), axis=vec3.filter(lambda a: np.linalg.norm(a) > 0.1))
def test_a_rail_pulls_the_tool_to_its_handle_and_the_handle_gets_the_axial_part(x, v, s, sv, axis):
    drawer = PrismaticObject.drawer((0.1, 0.2, 0.3), axis, coupling=Coupling(K, 5.0))
    twin = OneDof(drawer.dynamics.params, 0.001)
    drawer.dynamics.s, drawer.dynamics.v, twin.s, twin.v = s, sv, s, sv
    a = np.array(axis) / np.linalg.norm(axis)
    on_handle = K * (np.array(x) - (np.array([0.1, 0.2, 0.3]) + a * s)) + 5.0 * (np.array(v) - a * sv)
    force = drawer.render(tool_at(x, v))
    twin.step(float(on_handle @ a))
    np.testing.assert_allclose(force, -on_handle, rtol=1e-12, atol=1e-9)
    assert drawer.dynamics.s == pytest.approx(twin.s, abs=1e-12) and drawer.dynamics.v == pytest.approx(twin.v, abs=1e-9)


def test_state_lives_outside_the_instance_dict_and_copies_are_independent():
    """`studio.session.difficulty.carry` carries what differs in an element's instance dict (the
    level's parameters) and keeps its state: the compiled state is not in the dict."""
    drawer = PrismaticObject.drawer((0, 0, 0), (1, 0, 0))
    wall = SurfaceContact(Plane((0, 0, 0), (0, 0, 1)), ContactMaterial(K))
    wall.render(tool_at((0, 0, -0.001)))
    drawer.render(tool_at((0.05, 0, 0)))
    assert {"s", "v"}.isdisjoint(vars(drawer.dynamics)) and not any(np.shares_memory(drawer.dynamics._state, a)
                                                                       for a in vars(drawer.dynamics).values()
                                                                       if isinstance(a, np.ndarray))
    assert {"in_contact", "_state"}.isdisjoint(vars(wall))
    twin_drawer, twin_wall = copy.deepcopy(drawer), copy.deepcopy(wall)
    assert twin_drawer.dynamics.s == drawer.dynamics.s and twin_wall.in_contact
    twin_drawer.render(tool_at((0.2, 0, 0)))
    twin_wall.render(tool_at((0, 0, 1.0)))
    assert twin_drawer.dynamics.s != drawer.dynamics.s and wall.in_contact and not twin_wall.in_contact


# --- task loads against numpy forms ----------------------------------------------------------------

class NumpyCarriedLoad:
    def __init__(self, load):
        self.load, self.p, self.w = load, load.start.copy(), np.zeros(3)

    def render(self, x, u):
        ld, g = self.load, np.array([0.0, 0.0, -9.81 * self.load.mass])
        f = ld.coupling.stiffness_n_per_m * (x - self.p) + ld.coupling.damping_n_s_per_m * (u - self.w)
        before = self.p[2] - ld.offset
        w = self.w + (f + g) * (ld.dt / ld.mass)
        p = self.p + w * ld.dt
        tops = [s.height_m for s in ld.supports if s.under(p[0], p[1]) and s.height_m <= before + 1e-6]
        floor = max(tops) if tops else -math.inf
        if p[2] - ld.offset <= floor:
            p[2], w[2] = floor + ld.offset, max(w[2], 0.0)
            slow = ld.mu * max(0.0, 9.81 * ld.mass - f[2]) * ld.dt / ld.mass
            speed = math.hypot(w[0], w[1])
            w[:2] *= 0.0 if speed <= slow else 1.0 - slow / speed
            p[:2] = self.p[:2] + w[:2] * ld.dt
        self.p, self.w = p, w
        return -f


def test_the_carried_load_equals_its_numpy_form_along_a_lift_and_set_down():
    supports = [Support(0.0), Support(0.4, (0.5, 0.0), (0.2, 0.3), (0.8, 0.6))]
    load = CarriedLoad((0.1, 0.0, 0.1), 4.0, supports, 0.1, 0.001, Coupling(3000.0, 30.0), friction=0.6)
    ref = NumpyCarriedLoad(load)
    latch = Latch(load, gap_m=0.02)
    rng = np.random.default_rng(3)
    path = [np.array([0.1, 0.0, 0.1]) + [0.0, 0.0, 0.5 * t] for t in np.linspace(0, 1, 400)]
    path += [path[-1] + [0.4 * t, 0.0, 0.0] for t in np.linspace(0, 1, 400)]
    path += [path[-1] + [0.0, 0.0, -0.15 * t] for t in np.linspace(0, 1, 400)]
    rested = 0
    for x in path:
        x = x + rng.normal(scale=1e-4, size=3)
        u = rng.normal(scale=0.05, size=3)
        np.testing.assert_allclose(latch.render(tool_at(x, u)), ref.render(x, u), rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(load.position, ref.p, rtol=0, atol=1e-12)
        rested += load.resting
    assert load.position[2] == pytest.approx(0.5, abs=0.01) and 50 < rested < len(path)  # on the table


def test_the_tilting_bar_equals_its_numpy_form():
    bar = TiltingBar((0.0, 0.0, 0.5), (1.0, 0.2, 0.0), 0.8, 2.0, 1.0, 30.0, 0.2, 0.001, angle0_rad=0.15,
                     angle_limit_rad=0.6, rest_angle_rad=0.15, slider_damping_n_s_per_m=2.0, coupling=Coupling(3000.0, 20.0))
    d = bar.direction
    angle, rate, slider, slider_rate = 0.15, 0.0, 0.0, 0.0
    rng = np.random.default_rng(1)
    renderer = ContactRenderer([bar], 0.001, 30.0)
    x = bar.handle_position()
    for i in range(1500):
        bar.set_pivot_height(0.5 + 0.05 * math.sin(i / 200))
        x = x + [0.0, 0.0, 0.0002] + rng.normal(scale=1e-4, size=3)
        u = rng.normal(scale=0.05, size=3)
        along = d * math.cos(angle) - np.array([0.0, 0.0, math.sin(angle)])
        tangent = -d * math.sin(angle) - np.array([0.0, 0.0, math.cos(angle)])
        grip = bar.pivot + bar.length * along
        f = 3000.0 * (x - grip) + 20.0 * (u - bar.length * rate * tangent)
        r = bar.length / 2 + slider
        torque = bar.length * (f[0] * tangent[0] + f[1] * tangent[1] + f[2] * tangent[2])
        torque += math.cos(angle) * 9.81 * (2.0 * bar.length / 2 + 1.0 * r)
        rate += torque / (2.0 * bar.length * bar.length / 3 + 1.0 * r * r) * 0.001
        angle += rate * 0.001
        if not -0.6 <= angle <= 0.15:
            angle, rate = min(max(angle, -0.6), 0.15), 0.0
        slider_rate += (1.0 * 9.81 * math.sin(angle) - 60.0 * slider - 2.0 * slider_rate) / 1.0 * 0.001
        slider += slider_rate * 0.001
        if abs(slider) > 0.2:
            slider, slider_rate = math.copysign(0.2, slider), 0.0
        wrench = renderer.render(x, (1.0, 0.0, 0.0, 0.0), np.concatenate([u, np.zeros(3)]))
        np.testing.assert_allclose(wrench[:3], -f, rtol=1e-12, atol=1e-8)
        assert bar.angle == pytest.approx(angle, abs=1e-12) and bar.slider == pytest.approx(slider, abs=1e-12)
    assert bar.angle < 0.1  # lifted off its rest


# --- NUMBA_DISABLE_JIT: the kernels run as Python, with the same answers ---------------------------

SCRIPT = """
import json, numpy as np
from haptics.contact import Box, ContactMaterial, ContactRenderer, PrismaticObject, SurfaceContact, Tool
from haptics.task_loads import TiltingBar
box = SurfaceContact(Box((0.3, 0.0, 0.0), (0.05, 0.1, 0.2), (0.9, 0.1, 0.3, 0.2)), ContactMaterial(2000.0, 10.0, 0.5, 0.3, 0.1), 0.01)
drawer = PrismaticObject.drawer((0.2, 0.0, 0.0), (1.0, 0.0, 0.0))
bar = TiltingBar((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.5, 2.0, 1.0, 30.0, 0.2, 0.001)
renderer = ContactRenderer([box, drawer, bar], 0.001, 30.0, Tool((0.0, 0.0, 0.05), 0.01, (0.0, 1.0, 0.0)))
rng, pos, out = np.random.default_rng(2), np.array([0.2, 0.0, 0.0]), []
for i in range(300):
    twist = rng.normal(scale=0.1, size=6) + [0.1, 0, 0, 0, 0, 0]
    pos = pos + twist[:3] * 0.003
    out.append(renderer.render(pos, np.array([0.98, 0.1, -0.1, 0.1]), twist).tolist())
print(json.dumps(out))
"""


def test_the_kernels_run_without_the_jit_and_agree(compiled_and_python):
    runs = compiled_and_python(SCRIPT)
    assert np.count_nonzero(np.any(runs[0][:, :3] != 0, axis=1)) > 100
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-12, atol=1e-12)
