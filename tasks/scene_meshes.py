"""A compiled MuJoCo model's visible geoms as trimeshes, each in its body's frame.

One conversion for every view of a compiled scene: the editor's viser scene (`studio.editor.mjgeom`)
and the Rerun export of a session (`studio.recording.exports.to_rrd`), so what is shown is exactly
what the simulator simulates.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import trimesh

from haptics.robot.rotations import pose_matrix

# Geom groups shown (MuJoCo's viewer convention: 0-2 visual; 3+ often collision-only copies).
VISIBLE_GROUPS = (0, 1, 2)


@dataclass(frozen=True)
class GeomMesh:
    body_id: int
    geom_id: int
    name: str
    mesh: trimesh.Trimesh  # in the body frame
    rgba: tuple[float, float, float, float]


def _primitive(model: mujoco.MjModel, geom_id: int) -> trimesh.Trimesh | None:
    kind = model.geom_type[geom_id]
    size = model.geom_size[geom_id]
    G = mujoco.mjtGeom
    if kind == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if kind == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if kind == G.mjGEOM_ELLIPSOID:
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        sphere.apply_scale(size)
        return sphere
    if kind == G.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[24, 24])
    if kind == G.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if kind == G.mjGEOM_MESH:
        mesh_id = model.geom_dataid[geom_id]
        start, count = model.mesh_vertadr[mesh_id], model.mesh_vertnum[mesh_id]
        face_start, face_count = model.mesh_faceadr[mesh_id], model.mesh_facenum[mesh_id]
        vertices = model.mesh_vert[start:start + count]
        faces = model.mesh_face[face_start:face_start + face_count]
        return trimesh.Trimesh(vertices.copy(), faces.copy(), process=False)
    if kind == G.mjGEOM_PLANE:
        half = size[:2] if np.all(size[:2] > 0) else (5.0, 5.0)
        return trimesh.creation.box(extents=(2 * half[0], 2 * half[1], 0.002))
    return None  # heightfields, SDFs: not used by our scenes


def _geom_rgba(model: mujoco.MjModel, geom_id: int) -> tuple[float, float, float, float]:
    mat = model.geom_matid[geom_id]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[geom_id]
    return tuple(float(v) for v in rgba)


def geom_meshes(model: mujoco.MjModel, body_ids=None) -> list[GeomMesh]:
    """Visible geoms (of `body_ids`, or all) as trimeshes in their body's frame."""
    wanted = None if body_ids is None else set(int(b) for b in body_ids)
    result = []
    for geom_id in range(model.ngeom):
        body_id = int(model.geom_bodyid[geom_id])
        if wanted is not None and body_id not in wanted:
            continue
        if model.geom_group[geom_id] not in VISIBLE_GROUPS:
            continue
        rgba = _geom_rgba(model, geom_id)
        if rgba[3] <= 0.0:
            continue
        mesh = _primitive(model, geom_id)
        if mesh is None:
            continue
        mesh.apply_transform(pose_matrix(model.geom_pos[geom_id], model.geom_quat[geom_id]))
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id) or f"geom{geom_id}"
        result.append(GeomMesh(body_id, geom_id, name, mesh, rgba))
    return result


def bodies_named(model: mujoco.MjModel, prefix: str) -> list[int]:
    """Body ids whose names start with `prefix`, and all their descendants."""
    roots = {b for b in range(model.nbody)
             if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or "").startswith(prefix)}
    result = set(roots)
    for b in range(model.nbody):  # parents come before children in MuJoCo's body order
        if int(model.body_parentid[b]) in result:
            result.add(b)
    return sorted(result)
