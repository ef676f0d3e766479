"""Which objects overlap at their initial poses (the editor's live collision check), by MuJoCo's
`mj_geomDistance` on the compiled scene after a broad phase of world-aligned boxes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tasks.frames import ROBOT_PREFIX


@dataclass(frozen=True)
class Collision:
    a: str
    b: str
    depth_m: float  # how far the two objects' geometry overlaps


def collisions(task, tolerance_m: float = 1e-3) -> list[Collision]:
    """Pairs of objects (by id; "robot" for the arm at home) whose geometry overlaps by more than
    `tolerance_m` at their initial poses. Touching (resting on a table) is not a collision."""
    import mujoco

    from tasks.compile import compile_task

    scene = compile_task(task, robot=True, tool=False)
    model, data = scene.model, scene.make_data()
    owner = _geom_owners(model, scene.bodies)
    ids = np.array([g for g in range(model.ngeom)
                    if owner[g] is not None and model.geom_contype[g] | model.geom_conaffinity[g]], dtype=int)
    if len(ids) < 2:
        return []
    lo, hi = _world_aabbs(model, data, ids)
    # broad phase: world boxes that overlap, of geoms owned by different objects (upper triangle)
    overlap = np.all((lo[:, None, :] <= hi[None, :, :] + tolerance_m) & (lo[None, :, :] <= hi[:, None, :] + tolerance_m),
                     axis=2)
    owners = np.array([owner[g] for g in ids], dtype=object)
    overlap &= owners[:, None] != owners[None, :]
    pairs: dict[tuple[str, str], float] = {}
    fromto = np.zeros(6)
    for i, j in zip(*np.nonzero(np.triu(overlap, 1))):
        g1, g2 = int(ids[i]), int(ids[j])
        dist = mujoco.mj_geomDistance(model, data, g1, g2, tolerance_m, fromto)
        if dist < -tolerance_m:
            key = tuple(sorted((owner[g1], owner[g2])))
            pairs[key] = max(pairs.get(key, 0.0), -dist)
    return [Collision(a, b, depth) for (a, b), depth in sorted(pairs.items())]


def _geom_owners(model, bodies: dict[str, str]) -> list[str | None]:
    import mujoco

    root_of = {}
    for object_id, body in bodies.items():
        root_of[model.body(body).id] = object_id
    owners = []
    for g in range(model.ngeom):
        body = model.geom_bodyid[g]
        while body not in root_of and body != 0:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or ""
            if name.startswith(ROBOT_PREFIX):
                break
            body = model.body_parentid[body]
        if body in root_of:
            owners.append(root_of[body])
        elif body != 0:
            owners.append("robot")
        else:
            owners.append(None)  # floor and other world geoms
    return owners


def _world_aabbs(model, data, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World-aligned bounding boxes (lower, upper corners; (n, 3) each) of geoms `ids`, from
    MuJoCo's local geom AABBs."""
    centre, half = model.geom_aabb[ids, :3], model.geom_aabb[ids, 3:]
    rot = data.geom_xmat[ids].reshape(-1, 3, 3)
    world_centre = data.geom_xpos[ids] + np.einsum("nij,nj->ni", rot, centre)
    world_half = np.einsum("nij,nj->ni", np.abs(rot), half)
    return world_centre - world_half, world_centre + world_half
