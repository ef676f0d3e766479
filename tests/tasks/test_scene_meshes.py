"""MuJoCo geoms as trimeshes: sizes, placement and colours match what MuJoCo computes."""

import math

import mujoco
import numpy as np
import pytest

from tasks.scene_meshes import bodies_named, geom_meshes


def _model():
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="thing", pos=[1, 0, 0.5], quat=[math.cos(0.3), 0, 0, math.sin(0.3)])
    body.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.2, 0.3], pos=[0.1, 0, 0],
                  rgba=[1, 0, 0, 1])
    body.add_geom(name="rod", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, 0, 0.4, 0],
                  size=[0.05, 0, 0], rgba=[0, 1, 0, 0.5])
    body.add_geom(name="hidden", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.1, 0, 0], group=3)
    child = body.add_body(name="thing_child", pos=[0, 0, 0.4])
    child.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.07, 0, 0])
    body.add_freejoint()
    return spec.compile()


def test_geoms_volume_colour_and_groups():
    model = _model()
    geoms = {g.name: g for g in geom_meshes(model)}
    assert set(geoms) == {"box", "rod", "ball"}  # group 3 is collision-only
    assert geoms["box"].mesh.volume == pytest.approx(0.2 * 0.4 * 0.6)
    capsule = math.pi * 0.05**2 * 0.4 + 4 / 3 * math.pi * 0.05**3
    assert geoms["rod"].mesh.volume == pytest.approx(capsule, rel=0.03)
    assert geoms["rod"].rgba == pytest.approx((0, 1, 0, 0.5))


def test_geoms_placed_where_mujoco_puts_them():
    model = _model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    for geom in geom_meshes(model):
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, data.xquat[geom.body_id])
        world = geom.mesh.vertices @ rot.reshape(3, 3).T + data.xpos[geom.body_id]
        # The centroid of each primitive is the geom centre MuJoCo computed.
        assert world.mean(axis=0) == pytest.approx(data.geom_xpos[geom.geom_id], abs=0.01)


def test_bodies_named_includes_descendants():
    model = _model()
    ids = bodies_named(model, "thing")
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in ids}
    assert names == {"thing", "thing_child"}
