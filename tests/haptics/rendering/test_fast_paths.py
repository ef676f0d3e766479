"""The float-math proxy contact and renderer equal a plain numpy implementation of the same
god-object model (to 1e-12) along random tool paths, with friction, tool radius and a roller."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from haptics.contact import Box, ContactMaterial, ContactRenderer, Plane, Sphere, Tool
from haptics.robot.rotations import quat_to_matrix


class ReferenceProxy:
    """Proxy contact on one surface, written with numpy arrays."""

    def __init__(self, surface, material, radius):
        self.surface, self.mat, self.r = surface, material, radius
        self.proxy = self.normal = None

    def render(self, x, v, roller_axis):
        k, r = self.mat.stiffness_n_per_m, self.r
        q, n, sd = self.surface.closest(x)
        if sd - r >= 0:
            self.proxy = None
            return np.zeros(3)
        if self.proxy is None:
            self.proxy, self.normal = q + n * r, n
        else:
            self.slide(x, roller_axis)
        depth = np.dot(self.proxy - x, self.normal)
        if depth <= 0:
            self.proxy = None
            return np.zeros(3)
        force = k * (self.proxy - x) - self.mat.damping_n_s_per_m * np.dot(v, self.normal) * self.normal
        if roller_axis is not None and self.mat.rolling_resistance > 0:
            roll = np.cross(self.normal, roller_axis)
            if np.linalg.norm(roll) >= 1e-6:
                roll /= np.linalg.norm(roll)
                slip = np.clip(np.dot(v, roll) / 1e-3, -1.0, 1.0)
                force += -self.mat.rolling_resistance * k * depth * slip * roll
        fn = np.dot(force, self.normal)
        return force - fn * self.normal if fn < 0 else force

    def slide(self, x, roller_axis):
        n, k = self.normal, self.mat.stiffness_n_per_m
        depth = np.dot(self.proxy - x, n)
        goal = x + n * depth
        slip = goal - self.proxy
        if roller_axis is not None:
            axial = roller_axis - np.dot(roller_axis, n) * n
            if np.linalg.norm(axial) > 1e-6:
                axial /= np.linalg.norm(axial)
                self.proxy = self.proxy + slip - np.dot(slip, axial) * axial
                slip = np.dot(slip, axial) * axial
        fn = k * max(depth, 0.0)
        if k * np.linalg.norm(slip) > self.mat.static_friction * fn:
            self.proxy = goal - slip * (self.mat.kinetic_friction * fn / k / np.linalg.norm(slip))
        q, n_new, sd = self.surface.closest(self.proxy)
        if not (self.r > 0 and sd > 0.5 * self.r):
            q, n_new, _ = self.surface.closest(self.proxy - self.r * n)
        self.proxy, self.normal = q + n_new * self.r, n_new


SURFACES = {
    "plane": Plane((0.3, 0.0, 0.0), (-1.0, 0.2, 0.1)),
    "box": Box((0.33, 0.0, 0.0), (0.05, 0.1, 0.2), (0.9, 0.1, 0.3, 0.2)),
    "sphere": Sphere((0.37, 0.0, 0.05), 0.1),
}


@pytest.mark.parametrize("name", SURFACES)
@pytest.mark.parametrize("roller", [None, (0.0, 1.0, 0.0)])
@pytest.mark.parametrize("radius", [0.0, 0.01])
def test_renderer_equals_the_numpy_reference_along_a_random_path(name, roller, radius):
    rng = np.random.default_rng(11)
    surface, offset = SURFACES[name], np.array([0.0, 0.0, 0.05])
    material = ContactMaterial(2000.0, 10.0, 0.5, 0.3, 0.1 if roller else 0.0)
    fast = ContactRenderer.for_surfaces([surface], material, 0.001, 30.0, Tool(tuple(offset), radius, roller))
    ref = ReferenceProxy(surface, material, radius)
    pos, touching = np.array([0.2, 0.0, 0.0]), 0
    for i in range(600):
        twist = rng.normal(scale=0.1, size=6) + [0.1, 0, 0, 0, 0, 0]
        pos = pos + twist[:3] * 0.003
        quat = Rotation.from_rotvec([0.2 + 0.001 * i, -0.1, 0.3]).as_quat(scalar_first=True)
        rot = quat_to_matrix(quat)
        lever = rot @ offset
        axis = None if roller is None else rot @ np.asarray(roller)
        force = ref.render(pos + lever, twist[:3] + np.cross(twist[3:], lever), axis)
        expected = np.concatenate([force, np.cross(lever, force)])
        np.testing.assert_allclose(fast.render(pos, quat, twist), expected, rtol=1e-12, atol=1e-12)
        touching += bool(np.any(force))
    assert 50 < touching < 550  # the path goes in and out of contact


def test_plane_closest_point_is_the_orthogonal_projection():
    plane, x = SURFACES["plane"], np.random.default_rng(2).normal(size=(50, 3))
    for p in x:
        q, n, d = plane.closest(p)
        np.testing.assert_allclose(q, p - np.dot(p - plane.point, plane.normal) * plane.normal, rtol=1e-14, atol=1e-15)
        assert d == pytest.approx(np.dot(p - plane.point, plane.normal), rel=1e-14, abs=1e-15) and n is plane.normal


def test_rotation_matrix_equals_scipy():
    for q in np.random.default_rng(5).normal(size=(50, 4)):
        expected = Rotation.from_quat(q, scalar_first=True).as_matrix()
        np.testing.assert_allclose(quat_to_matrix(q), expected, rtol=1e-12, atol=1e-14)


def numpy_box_closest(box, x):
    """Box.closest as it was written with numpy arrays (before the float path)."""
    rot, h = quat_to_matrix(box.quat), box.half_extents
    p = rot.T @ (np.asarray(x, dtype=float) - box.center)
    if not np.all(np.abs(p) <= h):
        q = np.clip(p, -h, h)
        diff = p - q
        d = float(np.linalg.norm(diff))
        return box.center + rot @ q, rot @ (diff / d), d
    gaps = h - np.abs(p)
    axis = int(np.argmin(gaps))
    sign = 1.0 if p[axis] >= 0 else -1.0
    q = p.copy()
    q[axis] = sign * h[axis]
    normal = np.zeros(3)
    normal[axis] = sign
    return box.center + rot @ q, rot @ normal, -float(gaps[axis])


@pytest.mark.parametrize("seed", range(4))
def test_box_closest_point_equals_numpy_and_trimesh(seed):
    """Box.closest in floats against the numpy version (to roundoff) and trimesh's closest point
    on the same box's mesh: the distance (never farther than trimesh's, whose search may stop a
    hair short), the point on the surface, the sign inside, the outward normal."""
    import trimesh

    rng = np.random.default_rng(seed)
    quat = Rotation.random(random_state=seed).as_quat()[[3, 0, 1, 2]]
    box = Box(rng.normal(size=3), rng.uniform(0.05, 0.5, size=3), quat)
    mesh = trimesh.creation.box(extents=2 * box.half_extents)
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = quat_to_matrix(quat), box.center
    mesh.apply_transform(pose)
    points = np.vstack([box.center + rng.normal(scale=0.6, size=(300, 3)), box.center])
    _, distance, _ = trimesh.proximity.closest_point(mesh, points)
    inside = mesh.contains(points)
    for x, d_ref, is_in in zip(points, distance, inside):
        q, n, sd = box.closest(x)
        q_np, n_np, sd_np = numpy_box_closest(box, x)
        assert np.allclose(q, q_np, atol=1e-12) and np.allclose(n, n_np, atol=1e-12) and sd == pytest.approx(sd_np, abs=1e-12)
        assert (sd < 0) == is_in
        assert abs(sd) == pytest.approx(np.linalg.norm(x - q), abs=1e-12)
        assert d_ref - 1e-6 <= abs(sd) <= d_ref + 1e-12
        assert trimesh.proximity.closest_point(mesh, q[None])[1][0] < 1e-9  # on the surface
        assert np.linalg.norm(n) == pytest.approx(1.0)
        if not is_in:
            assert np.allclose(n, (x - q) / sd, atol=1e-9)
