"""Contact rendering: surfaces, proxy with friction, roller, virtual objects, model surfaces."""
import math

import mujoco
import numpy as np
import pytest
import trimesh

from haptics.contact import (
    Box, Capsule, ContactMaterial, ContactRenderer, Coupling, Cylinder, HingeObject, MeshSurface, OneDof,
    OneDofParams, Plane, PrismaticObject, Sphere, SurfaceContact, Tool, ToolState, surfaces_from_model,
)
from haptics.passivity import PassivityError

K = 2000.0
IDENTITY = (1.0, 0.0, 0.0, 0.0)
ZERO6 = np.zeros(6)


def tool_at(x, v=(0, 0, 0), axis=None):
    return ToolState(np.asarray(x, float), np.asarray(v, float), None if axis is None else np.asarray(axis, float))


def test_plane_force_is_hookes_law_along_the_normal():
    contact = SurfaceContact(Plane((0, 0, 0), (0, 0, 1)), ContactMaterial(K))
    assert np.allclose(contact.render(tool_at((0.1, 0.2, 0.01))), 0)  # outside
    f = contact.render(tool_at((0.1, 0.2, -0.003)))
    assert np.allclose(f, [0, 0, K * 0.003])


def test_damping_acts_on_the_normal_velocity_and_never_pulls():
    contact = SurfaceContact(Plane((0, 0, 0), (0, 0, 1)), ContactMaterial(K, damping_n_s_per_m=20.0))
    contact.render(tool_at((0, 0, -0.001)))
    f_in = contact.render(tool_at((0, 0, -0.002), v=(0, 0, -0.1)))
    assert np.isclose(f_in[2], K * 0.002 + 20 * 0.1)
    f_out = contact.render(tool_at((0, 0, -0.0001), v=(0, 0, 1.0)))  # leaving fast: damper would pull
    assert f_out[2] == pytest.approx(0.0, abs=1e-12)


def test_proxy_sticks_inside_the_friction_cone_and_slides_on_its_edge():
    mu_s, mu_k, depth = 0.5, 0.3, 0.004
    contact = SurfaceContact(Plane((0, 0, 0), (0, 0, 1)), ContactMaterial(K, static_friction=mu_s, kinetic_friction=mu_k))
    contact.render(tool_at((0, 0, -depth)))
    # Small lateral motion: stuck, so the tangential force is the proxy spring K * dx.
    dx = 0.5 * mu_s * depth
    f = contact.render(tool_at((dx, 0, -depth)))
    assert np.allclose(f, [-K * dx, 0, K * depth])
    # Large lateral motion: slides, tangential force on the kinetic cone edge, opposing the motion.
    for x in np.linspace(dx, 0.05, 50):
        f = contact.render(tool_at((x, 0.0, -depth)))
    assert f[0] < 0 and abs(f[0]) / f[2] == pytest.approx(mu_k, rel=1e-9)
    assert contact.proxy[0] == pytest.approx(0.05 - mu_k * depth, rel=1e-9)


def test_god_object_does_not_pop_through_a_thin_box():
    """A closest-point penalty would push the tool out of the nearer bottom face once it is past
    the middle of a thin plate; the proxy stays on the face it entered."""
    contact = SurfaceContact(Box((0, 0, 0), (0.2, 0.2, 0.01)), ContactMaterial(K))
    for z in np.linspace(0.011, -0.004, 16):  # from above, through the top face, past the middle plane
        f = contact.render(tool_at((0, 0, z)))
    assert f[2] == pytest.approx(K * 0.014, rel=1e-9)
    assert Box((0, 0, 0), (0.2, 0.2, 0.01)).closest(np.array([0, 0, -0.004]))[1][2] == -1.0  # the naive answer


def _mesh_surface(mesh):
    return MeshSurface(mesh.vertices, mesh.faces)


@pytest.mark.parametrize("shape", ["box", "sphere", "capsule", "cylinder"])
def test_analytic_signed_distances_match_the_trimesh_mesh_of_the_same_shape(shape):
    rng = np.random.default_rng(1)
    rot = trimesh.transformations.quaternion_matrix([0.9, 0.1, 0.3, -0.2])
    quat = trimesh.transformations.quaternion_from_matrix(rot)  # wxyz
    centre = np.array([0.3, -0.2, 0.5])
    pose = rot.copy()
    pose[:3, 3] = centre
    if shape == "box":
        analytic = Box(centre, (0.1, 0.2, 0.05), quat)
        mesh, tol = trimesh.creation.box((0.2, 0.4, 0.1), transform=pose), 1e-9
    elif shape == "sphere":
        analytic, mesh, tol = Sphere(centre, 0.1), trimesh.creation.icosphere(5, 0.1).apply_translation(centre), 2e-4
    elif shape == "capsule":
        z = rot[:3, 2]
        analytic = Capsule(centre - 0.1 * z, centre + 0.1 * z, 0.05)
        mesh, tol = trimesh.creation.capsule(0.2, 0.05, count=[64, 64]).apply_transform(pose), 5e-4
    else:
        analytic = Cylinder(centre, 0.08, 0.1, quat)
        mesh, tol = trimesh.creation.cylinder(0.08, 0.2, sections=256, transform=pose), 5e-4
    meshed = _mesh_surface(mesh)
    for p in centre + rng.uniform(-0.25, 0.25, size=(60, 3)):
        _, n, d = analytic.closest(p)
        _, n_mesh, d_mesh = meshed.closest(p)
        assert d == pytest.approx(d_mesh, abs=tol)


def test_roller_rolls_freely_across_its_axis_with_drag_and_sticks_along_it():
    c_rr, mu, depth = 0.05, 0.6, 0.003
    material = ContactMaterial(K, static_friction=mu, rolling_resistance=c_rr)
    contact = SurfaceContact(Plane((0, 0, 0), (0, 0, 1)), material)
    axis = (0, 1, 0)  # spins about y, so it rolls along x
    contact.render(tool_at((0, 0, -depth), axis=axis))
    for x in np.linspace(0, 0.1, 20):  # rolling along +x at 0.1 m/s
        f = contact.render(tool_at((x, 0, -depth), v=(0.1, 0, 0), axis=axis))
    assert f[0] == pytest.approx(-c_rr * K * depth, rel=1e-9)  # rolling drag only, no proxy spring
    assert f[2] == pytest.approx(K * depth, rel=1e-9)  # the normal force is the wall's spring
    assert f[1] == pytest.approx(0.0, abs=1e-12)
    back = contact.render(tool_at((0.09, 0, -depth), v=(-0.1, 0, 0), axis=axis))
    assert back[0] == pytest.approx(c_rr * K * depth, rel=1e-9)  # the drag opposes the rolling direction
    f = contact.render(tool_at((0.1, 0.001, -depth), v=(0, 0, 0), axis=axis))  # small axial slide: sticks
    assert f[1] == pytest.approx(-K * 0.001, rel=1e-9)


def test_renderer_refuses_a_wall_outside_colgates_bound():
    walls = [Plane((0, 0, 0), (0, 0, 1))]
    with pytest.raises(PassivityError, match=r"contacts\[0\]"):
        ContactRenderer.for_surfaces(walls, ContactMaterial(K, damping_n_s_per_m=1.0), dt=0.001, device_damping=1.5)
    ContactRenderer.for_surfaces(walls, ContactMaterial(K, damping_n_s_per_m=1.0), dt=0.001, device_damping=2.5)
    # The message names the element, the bound and its value: K T/2 + |B| = 2000 * 0.001 / 2 + 1 = 2 N s/m.
    with pytest.raises(PassivityError, match=r"contacts\[1\] \(drawer\).*> K\*dt/2 \+ \|B\| = 2 N s/m \(Colgate's bound\)"):
        drawer = PrismaticObject.drawer((0, 0, 0), (1, 0, 0), coupling=Coupling(K, 1.0))
        ContactRenderer([SurfaceContact(walls[0], ContactMaterial(100.0)), drawer], dt=0.001, device_damping=2.0)
    for field, dt, device_damping in (("dt", 0.0, 2.5), ("device_damping", 0.001, -1.0)):
        with pytest.raises(ValueError, match=field):
            ContactRenderer([], dt=dt, device_damping=device_damping)


def test_renderer_wrench_torque_is_offset_cross_force():
    tool = Tool(offset_m=(0, 0, 0.1))
    renderer = ContactRenderer.for_surfaces([Plane((0, 0, 0), (1, 0, 0))], ContactMaterial(K), 0.001, 50.0, tool)
    quat = (math.cos(math.pi / 4), 0, math.sin(math.pi / 4), 0)  # flange z -> base x
    wrench = renderer.render((-0.105, 0, 0), quat, ZERO6)  # tool point at x = -0.005
    assert np.allclose(wrench[:3], [K * 0.005, 0, 0])
    assert np.allclose(wrench[3:], np.cross([0.1, 0, 0], wrench[:3]))


# --- virtual object dynamics -------------------------------------------------------------------

def test_one_dof_free_vibration_matches_the_analytic_damped_oscillator():
    m, k, b, s0 = 2.0, 50.0, 3.0, 0.1
    dof = OneDof(OneDofParams(mass=m, stiffness=k, damping=b), dt=0.001, s0=s0)
    wn, zeta = math.sqrt(k / m), b / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - zeta ** 2)
    for n in range(1, 2001):
        dof.step(0.0)
        t = n * 0.001
        exact = s0 * math.exp(-zeta * wn * t) * (math.cos(wd * t) + zeta * wn / wd * math.sin(wd * t))
        assert dof.s == pytest.approx(exact, abs=1e-12)


def test_coulomb_friction_holds_below_static_and_decelerates_with_kinetic_above():
    params = OneDofParams(mass=2.0, static_friction=5.0, kinetic_friction=3.0)
    dof = OneDof(params, dt=0.001)
    for _ in range(500):
        dof.step(4.9)
    assert dof.s == 0.0 and dof.v == 0.0
    for _ in range(1000):
        dof.step(7.0)
    assert dof.s == pytest.approx(0.5 * (7.0 - 3.0) / 2.0 * 1.0 ** 2, rel=1e-9)


def test_drawer_rendered_force_settles_at_spring_plus_friction():
    drawer = PrismaticObject.drawer((0, 0, 0), (1, 0, 0), mass_kg=1.0, spring_n_per_m=50.0, friction_n=2.0,
                                    coupling=Coupling(2000.0, 40.0))
    for _ in range(4000):  # tool held 0.2 m out
        f = drawer.render(tool_at((0.2, 0, 0)))
    s = drawer.dynamics.s
    # Static equilibrium: the coupling force balances the spring within the stiction band.
    assert abs(-f[0] - 50.0 * s) <= 2.0 + 1e-9
    assert 0.2 - s == pytest.approx(-f[0] / 2000.0, rel=1e-9)
    assert 50.0 * 0.2 - 2.0 - 0.1 <= -f[0] <= 50.0 * 0.2 + 2.0  # ~the spring at 0.2 m, +- friction
    assert drawer.dynamics.v == 0.0  # stuck by friction, not still creeping


def test_bar_weighs_its_mass_and_door_spring_torque_is_r_cross_f():
    bar = PrismaticObject.bar((0, 0, 0.8), mass_kg=5.0, coupling=Coupling(3000.0, 60.0))
    for _ in range(3000):
        f = bar.render(tool_at((0, 0, 0.9)))  # holding it 0.1 m above the support
    assert f[2] == pytest.approx(-5.0 * 9.81, rel=1e-6)
    door = HingeObject.door((0, 0, 0), (0, 0, 1), (0.8, 0, 0), spring_nm_per_rad=5.0, damping_nm_s_per_rad=2.0,
                            coupling=Coupling(2000.0, 30.0))
    target = 0.5
    handle = 0.8 * np.array([math.cos(target), math.sin(target), 0])
    for _ in range(6000):
        f = door.render(tool_at(handle))
    torque_on_door = np.cross(door._arm(), -f)[2]
    assert torque_on_door == pytest.approx(5.0 * door.dynamics.s, rel=1e-6)
    assert door.dynamics.s == pytest.approx(target, abs=0.01)


def test_surfaces_from_a_compiled_model_agree_with_mujocos_geom_distance():
    spec = mujoco.MjSpec()
    wb = spec.worldbody
    wb.add_geom(name="task/floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1], pos=[0, 0, 0.05])
    shelf = wb.add_body(name="task/shelf", pos=[0.5, 0.1, 0.4], quat=[0.96, 0.0, 0.0, 0.28])
    shelf.add_geom(name="task/shelf_board", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.2, 0.1, 0.02])
    spec.add_mesh(name="tet", uservert=[0, 0, 0, 0.2, 0, 0, 0, 0.2, 0, 0, 0, 0.2])
    wb.add_geom(name="task/wedge", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="tet", pos=[-0.4, 0, 0.3])
    wb.add_geom(name="scenery/lamp", type=mujoco.mjtGeom.mjGEOM_ELLIPSOID, size=[0.1, 0.1, 0.2], pos=[2, 2, 2])
    probe = wb.add_body(name="probe", mocap=True)
    probe.add_geom(name="probe", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1e-4, 0, 0], contype=0, conaffinity=0)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    surfaces = surfaces_from_model(model, data, "task/")
    assert sorted(s.name for s in surfaces) == ["task/floor", "task/shelf_board", "task/wedge"]
    probe_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "probe")
    rng = np.random.default_rng(3)
    fromto = np.zeros(6)
    for surface in surfaces:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, surface.name)
        for p in data.geom_xpos[gid] + rng.uniform(-0.15, 0.15, size=(25, 3)):
            data.mocap_pos[0] = p
            mujoco.mj_forward(model, data)
            d_mj = mujoco.mj_geomDistance(model, data, probe_id, gid, 1.0, fromto) + 1e-4
            assert surface.closest(p)[2] == pytest.approx(d_mj, abs=2e-5)
    with pytest.raises(ValueError, match=r"scenery/lamp.*ELLIPSOID"):
        surfaces_from_model(model, data, "scenery/")


def test_model_surfaces_in_another_bodys_frame_keep_their_distances():
    spec = mujoco.MjSpec()
    base = spec.worldbody.add_body(name="robot/base", pos=[0.3, -0.2, 0.1], quat=[0.8, 0.0, 0.0, 0.6])
    base.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0])
    spec.worldbody.add_geom(name="task/board", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.2, 0.1, 0.02],
                            pos=[0.5, 0.1, 0.4], quat=[0.9, 0.3, 0.1, 0.3])
    spec.worldbody.add_geom(name="task/wall", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1], pos=[1, 0, 0],
                            quat=[0.7071068, 0, -0.7071068, 0])
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    world = surfaces_from_model(model, data, "task/")
    local = surfaces_from_model(model, data, "task/", frame_body="robot/base")
    rot, origin = data.xmat[1].reshape(3, 3), data.xpos[1]
    for p in np.random.default_rng(5).uniform(-0.5, 1.0, size=(30, 3)):
        for w, b in zip(world, local):
            assert b.closest(rot.T @ (p - origin))[2] == pytest.approx(w.closest(p)[2], abs=1e-12)
    with pytest.raises(ValueError, match="frame_body"):
        surfaces_from_model(model, data, "task/", frame_body="nope")


def test_proxy_on_a_mesh_box_renders_like_the_analytic_box():
    """The same god-object path against a box given analytically and as a trimesh mesh."""
    box = Box((0, 0, 0), (0.1, 0.1, 0.05))
    mesh = trimesh.creation.box((0.2, 0.2, 0.1))
    material = ContactMaterial(K, damping_n_s_per_m=5.0, static_friction=0.4, kinetic_friction=0.3)
    analytic, meshed = SurfaceContact(box, material, 0.01), SurfaceContact(_mesh_surface(mesh), material, 0.01)
    t = np.linspace(0, 1, 200)
    path = np.stack([-0.15 + 0.25 * t, 0.02 * np.sin(6 * t), 0.065 - 0.02 * np.sin(np.pi * t)], axis=1)
    touched = 0
    for p, v in zip(path, np.gradient(path, axis=0) / 0.001):
        fa, fm = analytic.render(tool_at(p, v)), meshed.render(tool_at(p, v))
        assert np.allclose(fa, fm, atol=1e-6)
        touched += analytic.in_contact
    assert touched > 50


def test_a_large_mesh_is_queried_through_its_r_tree_and_agrees_with_trimesh_proximity():
    """A non-convex mesh of ~4600 faces: the R-tree candidates are a small fraction of the faces, and
    the closest point and distance equal trimesh.proximity's (which searches on its own)."""
    body = trimesh.creation.icosphere(4, 0.15)
    dent = trimesh.creation.box((0.12, 0.12, 0.12)).apply_translation((0.0, 0.0, 0.15))
    mesh = body.difference(dent)  # a cube bitten out of the top: concave edges and corners
    assert mesh.is_watertight and len(mesh.faces) > 10 * MeshSurface.BRUTE_FORCE_FACES
    surface = MeshSurface(mesh.vertices, mesh.faces)
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.2, 0.2, size=(80, 3))
    expected_points, expected_dist, _ = trimesh.proximity.closest_point(mesh, points)
    inside = mesh.contains(points)
    for p, q_ref, d_ref, is_inside in zip(points, expected_points, expected_dist, inside):
        q, normal, sd = surface.closest(p)
        assert abs(sd) == pytest.approx(d_ref, abs=1e-9)
        assert (sd < 0) == is_inside
        assert np.allclose(q, q_ref, atol=1e-6) or abs(np.linalg.norm(q - p) - d_ref) < 1e-9  # ties may differ
        assert len(surface.candidates(p)) < len(mesh.faces) / 10
    small = trimesh.creation.box()
    assert np.array_equal(MeshSurface(small.vertices, small.faces).candidates(np.zeros(3)), np.arange(12))
