"""Every library item: parameters, geometry, export, MuJoCo build, affordance sites."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest
import trimesh

import assets
from assets import ParamError

ITEMS = assets.all_assets()
IDS = [a.id for a in ITEMS]


def compiled(asset, params=None, prefix="obj/"):
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name=f"{prefix}root")
    asset.build(spec, body, asset.resolve(params), prefix)
    return spec, spec.compile()


def test_library_has_the_briefs_items():
    assert len(ITEMS) >= 4
    assert {"wall_panel", "paint_roller", "drawer_cabinet", "table"} <= set(IDS)


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
def test_metadata(asset):
    assert re.fullmatch(r"[a-z][a-z0-9_]*", asset.id)
    assert asset.display_name and asset.description
    assert asset.category in assets.CATEGORIES
    assert asset.is_tool == (asset.category == "tool")


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
def test_defaults_resolve_and_obey_their_ranges(asset):
    values = asset.resolve()
    for name, spec in asset.param_specs().items():
        assert spec.check(values[name]) == values[name]
        dimensionless = name.endswith("friction") or name == "levels" or isinstance(spec.default, (bool, str))
        assert spec.unit or dimensionless, f"{name} has no unit"


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
def test_out_of_range_values_are_refused_with_the_rule(asset):
    for name, spec in asset.param_specs().items():
        if spec.maximum is not None:
            with pytest.raises(ParamError, match=rf"^{name}: must be between .* and {spec.maximum:g}$"):
                asset.resolve({name: spec.maximum * 2 + 1})
        if spec.minimum is not None:
            with pytest.raises(ParamError, match=rf"^{name}: must be between {spec.minimum:g} and"):
                asset.resolve({name: spec.minimum - 1})
        if spec.choices:
            with pytest.raises(ParamError, match=rf"^{name}: must be one of {', '.join(spec.choices)}$"):
                asset.resolve({name: "sideways"})
        elif isinstance(spec.default, bool):
            with pytest.raises(ParamError, match=rf"^{name}: must be true or false$"):
                asset.resolve({name: 1})
        else:
            with pytest.raises(ParamError, match=rf"^{name}: must be a number$"):
                asset.resolve({name: "1.0"})
    with pytest.raises(ParamError, match="unknown parameter"):
        asset.resolve({"no_such_param": 1})


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
def test_parts_are_watertight_coloured_meshes(asset):
    parts = asset.meshes(asset.resolve())
    assert parts
    for name, mesh in parts.items():
        assert isinstance(mesh, trimesh.Trimesh)
        assert mesh.is_watertight, name
        assert mesh.volume > 0, name
        assert mesh.visual.face_colors.shape == (len(mesh.faces), 4)


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
@pytest.mark.parametrize("suffix", [".glb", ".stl"])
def test_export_reloads(asset, suffix, tmp_path):
    path = assets.export(asset, None, tmp_path / f"item{suffix}")
    loaded = trimesh.load(path)
    parts = asset.meshes(asset.resolve())
    if suffix == ".glb":
        assert set(loaded.geometry) == set(parts)
        np.testing.assert_allclose(loaded.bounds, trimesh.Scene(list(parts.values())).bounds, atol=1e-6)
    else:
        assert loaded.is_watertight
        total = sum(m.volume for m in parts.values())
        assert 0 < loaded.volume <= total * (1 + 1e-5)


def test_export_refuses_an_unknown_format(tmp_path):
    with pytest.raises(ValueError, match=r"item\.fbx: unsupported export format"):
        assets.export(assets.get("table"), None, tmp_path / "item.fbx")


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
def test_build_compiles_with_prefixed_names_and_a_site_per_affordance(asset):
    spec, model = compiled(asset)
    for kind in (mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_SITE,
                 mujoco.mjtObj.mjOBJ_BODY):
        count = {mujoco.mjtObj.mjOBJ_GEOM: model.ngeom, mujoco.mjtObj.mjOBJ_JOINT: model.njnt,
                 mujoco.mjtObj.mjOBJ_SITE: model.nsite, mujoco.mjtObj.mjOBJ_BODY: model.nbody}[kind]
        for i in range(count):
            name = mujoco.mj_id2name(model, kind, i)
            assert name == "world" or name.startswith("obj/"), name
    params = asset.resolve()
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    for aff in asset.affordances(params):
        if aff.kind in assets.SITE_KINDS:
            site = model.site(assets.site_name("obj/", aff))
            # at the joints' zero the site sits where the affordance says, in the item frame
            np.testing.assert_allclose(d.site_xpos[site.id], aff.pos, atol=1e-9)
            expected = np.zeros(9)
            mujoco.mju_quat2Mat(expected, np.asarray(aff.quat))
            np.testing.assert_allclose(d.site_xmat[site.id], expected, atol=1e-9)
        if aff.kind == "joint":
            assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"obj/{aff.joint}") >= 0


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
def test_geometry_matches_the_mujoco_model(asset):
    """meshes() and build() come from one layout: their bounding boxes agree at the joints' zero."""
    _, model = compiled(asset)
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in range(model.ngeom):
        centre = d.geom_xpos[g] + d.geom_xmat[g].reshape(3, 3) @ model.geom_aabb[g][:3]
        half = np.abs(d.geom_xmat[g].reshape(3, 3)) @ model.geom_aabb[g][3:]
        lo, hi = np.minimum(lo, centre - half), np.maximum(hi, centre + half)
    bounds = trimesh.Scene(list(asset.meshes(asset.resolve()).values())).bounds
    np.testing.assert_allclose(bounds, [lo, hi], atol=2e-3)


WITH_MASS = [a for a in ITEMS if any(name.endswith("mass_kg") for name in a.param_specs())]


@pytest.mark.parametrize("asset", WITH_MASS, ids=[a.id for a in WITH_MASS])
def test_total_mass_is_the_sum_of_the_mass_params(asset):
    params = asset.resolve()
    _, model = compiled(asset)
    expected = sum(v for k, v in params.items() if k.endswith("mass_kg"))
    assert math.isclose(model.body_subtreemass[0], expected, rel_tol=1e-9)


@pytest.mark.parametrize("asset", ITEMS, ids=IDS)
def test_mjcf_is_deterministic_and_reloads(asset):
    texts = [compiled(asset)[0].to_xml() for _ in range(2)]
    assert texts[0] == texts[1]
    reloaded = mujoco.MjModel.from_xml_string(texts[0])
    assert reloaded.ngeom == compiled(asset)[1].ngeom
