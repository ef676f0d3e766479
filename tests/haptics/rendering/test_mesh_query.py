"""MeshSurface's compiled closest-point query against a brute force over every face
(trimesh.triangles.closest_point), trimesh.proximity, and the generalized winding number for the sign."""
import numpy as np
import pytest
import trimesh

from haptics.contact import MeshSurface


def concave_mesh():
    body = trimesh.creation.icosphere(4, 0.15)
    dent = trimesh.creation.box((0.12, 0.12, 0.12)).apply_translation((0.0, 0.0, 0.15))
    return body.difference(dent)  # ~4600 faces, a cube bitten out of the top: concave edges and corners


def convex_mesh():
    points = np.random.default_rng(7).normal(size=(300, 3)) * (0.1, 0.05, 0.08)
    return trimesh.convex.convex_hull(points)  # irregular triangles, all sizes


def thin_mesh():
    slab = trimesh.creation.box((0.3, 0.2, 0.002)).subdivide().subdivide().subdivide()
    return slab.apply_transform(trimesh.transformations.rotation_matrix(0.4, (1, 2, 3)))  # 2 mm plate, 768 faces


def small_mesh():
    return trimesh.creation.icosphere(1, 0.05)  # 80 faces: one leaf, every face tested


MESHES = {"convex": convex_mesh, "concave": concave_mesh, "thin": thin_mesh, "small": small_mesh}


def query_points(mesh, rng):
    """Random points around the mesh, vertices, points on edges and faces, and points just off them."""
    lo, hi = mesh.bounds
    margin = 0.2 * (hi - lo).max()
    around = rng.uniform(lo - margin, hi + margin, size=(60, 3))
    vertices = mesh.vertices[rng.choice(len(mesh.vertices), 20, replace=False)]
    edges = mesh.vertices[mesh.edges_unique[rng.choice(len(mesh.edges_unique), 30, replace=False)]]
    on_edges = edges[:, 0] + rng.uniform(0, 1, (30, 1)) * (edges[:, 1] - edges[:, 0])
    on_faces = trimesh.sample.sample_surface(mesh, 20, seed=int(rng.integers(1 << 31)))[0]
    exact = np.vstack([vertices, on_edges, on_faces])
    near = exact + rng.normal(size=exact.shape) * 10.0 ** rng.uniform(-6, -3, (len(exact), 1))
    return np.vstack([around, exact, near])


def brute_force(mesh, p):
    """(closest points of every face (F, 3), distances (F,))."""
    found = trimesh.triangles.closest_point(mesh.triangles, np.broadcast_to(p, (len(mesh.faces), 3)))
    return found, np.linalg.norm(found - p, axis=1)


def winding_number(mesh, p):
    """Sum of the faces' solid angles at p over 4 pi (van Oosterom & Strackee): 1 inside, 0 outside."""
    a, b, c = (mesh.triangles - p).transpose(1, 0, 2)
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    dots = lambda u, v: np.einsum("ij,ij->i", u, v)
    den = la * lb * lc + dots(a, b) * lc + dots(a, c) * lb + dots(b, c) * la
    return np.sum(2 * np.arctan2(det, den)) / (4 * np.pi)


@pytest.mark.parametrize("name", MESHES)
def test_closest_point_and_distance_equal_a_brute_force_over_every_face(name):
    mesh = MESHES[name]()
    assert mesh.is_watertight
    surface = MeshSurface(mesh.vertices, mesh.faces)
    points = query_points(mesh, np.random.default_rng(11))
    for p in points:
        q, normal, sd = surface.closest(p)
        found, dist = brute_force(mesh, p)
        best = int(np.argmin(dist))
        assert abs(sd) == pytest.approx(dist[best], abs=1e-12)
        assert np.linalg.norm(q - p) == pytest.approx(dist[best], abs=1e-12)  # q is a true closest point
        other_points = np.linalg.norm(found - found[best], axis=1) > 1e-9
        if not np.any(other_points & (dist <= dist[best] + 1e-9)):  # unique closest point: the same one
            np.testing.assert_allclose(q, found[best], rtol=0, atol=1e-12)
        assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-12)
    # trimesh.proximity is never nearer. It is not exact either: on a few of these points just off
    # the surface it returns a farther face (up to ~25 um here) where the brute force above agrees with us.
    expected = trimesh.proximity.closest_point(mesh, points)[1]
    ours = np.array([abs(surface.closest(p)[2]) for p in points])
    assert np.all(ours <= expected + 1e-12)
    assert np.sum(np.abs(ours - expected) > 1e-12) <= 0.05 * len(points)


@pytest.mark.parametrize("name", MESHES)
def test_the_sign_is_negative_exactly_inside(name):
    """Points just off vertices and concave or convex edges too: the angle-weighted pseudo-normal."""
    mesh = MESHES[name]()
    surface = MeshSurface(mesh.vertices, mesh.faces)
    rng = np.random.default_rng(5)
    signed = 0
    for p in query_points(mesh, rng):
        sd = surface.closest(p)[2]
        if abs(sd) < 1e-7:
            continue  # on the surface: either sign is right
        inside = winding_number(mesh, p) > 0.5
        assert (sd < 0) == inside, (p, sd)
        signed += 1
    assert signed > 80


def test_the_winding_number_reference_agrees_with_trimesh_contains():
    mesh = concave_mesh()
    points = np.random.default_rng(2).uniform(-0.2, 0.2, size=(50, 3))
    points = points[np.abs(trimesh.proximity.signed_distance(mesh, points)) > 1e-3]
    assert [winding_number(mesh, p) > 0.5 for p in points] == mesh.contains(points).tolist()


def test_the_tree_and_the_brute_force_leaf_give_the_same_answers():
    mesh = concave_mesh()
    tree = MeshSurface(mesh.vertices, mesh.faces)
    flat = MeshSurface(mesh.vertices, mesh.faces)
    flat._tri, flat._bounds, flat._links, flat._order = flat._query.build(
        np.asarray(mesh.triangles, float), np.asarray(mesh.face_normals, float), len(mesh.faces))
    for p in query_points(mesh, np.random.default_rng(8)):
        (_, _, da), (_, _, db) = tree.closest(p), flat.closest(p)
        assert da == pytest.approx(db, abs=1e-15)
        assert len(tree.candidates(p)) < len(mesh.faces) / 4
