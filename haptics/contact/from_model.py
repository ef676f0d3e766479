"""Surfaces from a compiled MuJoCo model: one per selected geom, posed as in its data."""
from __future__ import annotations

import numpy as np

from ..robot.rotations import matrix_to_quat
from .shapes import Box, Capsule, Cylinder, MeshSurface, Plane, Sphere, Surface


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
        quat = matrix_to_quat(rot)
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
