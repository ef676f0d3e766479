"""Joints, springs and masses of the articulated items, checked in the compiled MuJoCo model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import assets
from assets import ParamError


def compiled(asset_id, params=None, prefix="it/", free=False):
    asset = assets.get(asset_id)
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name=f"{prefix}root")
    if free:
        body.add_freejoint()
    asset.build(spec, body, asset.resolve(params), prefix)
    return spec.compile()


def joint(model, name):
    return model.joint(name)


def test_drawer_joint_has_the_range_spring_and_friction_asked_for():
    params = {"travel_m": 0.25, "return_spring_n_per_m": 180.0, "return_spring_preload_m": 0.05,
              "rail_friction_n": 3.5, "damping_n_s_per_m": 12.0}
    model = compiled("drawer_cabinet", params)
    j = joint(model, "it/slide")
    np.testing.assert_allclose(j.range, [0.0, 0.25])
    assert model.jnt_limited[j.id] == 1
    assert model.jnt_stiffness[j.id] == pytest.approx(180.0)
    assert model.qpos_spring[j.qposadr[0]] == pytest.approx(-0.05)
    assert model.dof_frictionloss[j.dofadr[0]] == pytest.approx(3.5)
    assert model.dof_damping[j.dofadr[0]] == pytest.approx(12.0)
    np.testing.assert_allclose(model.jnt_axis[j.id], [1, 0, 0])  # opens towards the front (+x)


def test_drawer_passive_force_is_return_spring_plus_patient_spring():
    k, kp, rest = 150.0, 150.0, 0.2
    model = compiled("drawer_cabinet", {"return_spring_n_per_m": k, "patient_spring_n_per_m": kp,
                                        "patient_spring_rest_m": rest, "rail_friction_n": 0.0,
                                        "damping_n_s_per_m": 0.0})
    data = mujoco.MjData(model)
    dof = joint(model, "it/slide").dofadr[0]
    for q in (0.0, 0.07, 0.2, 0.29):
        data.qpos[:] = q
        data.qvel[:] = 0
        mujoco.mj_forward(model, data)
        assert data.qfrc_passive[dof] == pytest.approx(-k * q + kp * (rest - q), abs=1e-9)


def test_drawer_with_equal_patient_spring_settles_half_way_to_its_rest_length():
    """Thesis ch. 5: equal springs, the patient's relaxed before fully open, so alone the drawer stops
    at the midpoint of the two rest positions and cannot be completed."""
    rest = 0.2
    model = compiled("drawer_cabinet", {"return_spring_n_per_m": 200.0, "patient_spring_n_per_m": 200.0,
                                        "patient_spring_rest_m": rest, "rail_friction_n": 0.0,
                                        "damping_n_s_per_m": 40.0})
    data = mujoco.MjData(model)
    for _ in range(int(4.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert data.qpos[joint(model, "it/slide").qposadr[0]] == pytest.approx(rest / 2, abs=2e-3)


def test_drawer_travel_must_fit_the_cabinet():
    with pytest.raises(ParamError, match=r"^travel_m: must be at most depth_m"):
        assets.get("drawer_cabinet").resolve({"depth_m": 0.3, "travel_m": 0.3})
    with pytest.raises(ParamError, match=r"^patient_spring_rest_m: must be at most travel_m"):
        assets.get("drawer_cabinet").resolve({"travel_m": 0.2, "patient_spring_rest_m": 0.25})


def test_drawer_load_adds_to_the_moving_mass():
    model = compiled("drawer_cabinet", {"drawer_mass_kg": 2.0, "load_mass_kg": 3.0})
    assert model.body("it/drawer").mass[0] == pytest.approx(5.0)


def test_roller_spins_freely_about_the_flange_x_axis():
    model = compiled("paint_roller")
    j = joint(model, "it/roller_spin")
    assert model.jnt_limited[j.id] == 0
    np.testing.assert_allclose(model.jnt_axis[j.id], [1, 0, 0])
    assert model.geom("it/roller").type == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert model.body_subtreemass[model.body("it/root").id] == pytest.approx(0.4)
    fixed = compiled("paint_roller", {"spins": False})
    assert fixed.njnt == 0


def test_roller_arm_must_clear_the_roller():
    with pytest.raises(ParamError, match=r"^arm_length_m: must be at least roller_radius_m"):
        assets.get("paint_roller").resolve({"arm_length_m": 0.05, "roller_radius_m": 0.05})


def test_wall_paint_face_is_a_thin_contact_box_with_the_asked_size():
    model = compiled("wall_panel", {"width_m": 0.7, "height_m": 0.9})
    geom = model.geom("it/paint_face")
    assert geom.type == mujoco.mjtGeom.mjGEOM_BOX
    np.testing.assert_allclose(2 * geom.size[1:], [0.7, 0.9])
    assert 2 * geom.size[0] < 0.01
    assert model.geom_contype[geom.id] and model.geom_conaffinity[geom.id]


def test_roller_touches_the_paint_face():
    """A roller on a flange pushed against the wall makes contact between the two named geoms."""
    wall, roller = assets.get("wall_panel"), assets.get("paint_roller")
    spec = mujoco.MjSpec()
    wall_body = spec.worldbody.add_body(name="wall")
    wall.build(spec, wall_body, wall.resolve(), "wall/")
    p = roller.resolve()
    reach = p["arm_length_m"] + p["roller_radius_m"]
    face_x = wall.affordances(wall.resolve())[0].pos[0]
    # flange facing -x (tool +z along world -x), roller pressed 2 mm into the face
    flange = spec.worldbody.add_body(name="flange", pos=[face_x + reach - 0.002, 0, 0.5],
                                     quat=[np.sqrt(0.5), 0, -np.sqrt(0.5), 0])
    roller.build(spec, flange, p, "tool/")
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pairs = {frozenset((model.geom(c.geom1).name, model.geom(c.geom2).name)) for c in data.contact[:data.ncon]}
    assert frozenset(("wall/paint_face", "tool/roller")) in pairs


def test_table_top_is_at_its_height():
    model = compiled("table", {"height_m": 0.8})
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    top = model.geom("it/top")
    assert data.geom_xpos[top.id][2] + top.size[2] == pytest.approx(0.8)
    support = assets.get("table").affordances(assets.get("table").resolve({"height_m": 0.8}))[0]
    assert support.kind == "support" and support.pos[2] == pytest.approx(0.8)


@pytest.mark.parametrize("mass", [0.5, 5.0, 12.5, 25.0])
def test_crate_body_mass_equals_its_param(mass):
    model = compiled("crate", {"mass_kg": mass}, free=True)
    assert model.body("it/root").mass[0] == pytest.approx(mass)
    with pytest.raises(ParamError, match=r"^mass_kg: must be between 0.5 and 25$"):
        assets.get("crate").resolve({"mass_kg": 25.5})


def test_crate_handles_are_at_the_two_ends_facing_inwards():
    crate = assets.get("crate")
    p = crate.resolve()
    grasps = {a.name: a for a in crate.affordances(p) if a.kind == "grasp"}
    assert set(grasps) == {"left", "right"}
    for name, sign in (("left", 1), ("right", -1)):
        a = grasps[name]
        assert np.sign(a.pos[1]) == sign and abs(a.pos[1]) > p["length_m"] / 2
        approach = np.zeros(9)
        mujoco.mju_quat2Mat(approach, np.asarray(a.quat))
        np.testing.assert_allclose(approach.reshape(3, 3)[:, 2], [0, -sign, 0], atol=1e-12)  # z into the crate


def test_door_spring_closes_it_from_open():
    model = compiled("self_closing_door", {"spring_n_m_per_rad": 10.0, "spring_preload_rad": 0.3,
                                           "max_open_rad": 1.5})
    j = joint(model, "it/hinge")
    np.testing.assert_allclose(j.range, [0.0, 1.5])
    assert model.jnt_stiffness[j.id] == pytest.approx(10.0)
    data = mujoco.MjData(model)
    data.qpos[j.qposadr[0]] = 1.2
    mujoco.mj_forward(model, data)
    assert data.qfrc_passive[j.dofadr[0]] == pytest.approx(-10.0 * (1.2 + 0.3), abs=0.5)  # + damping 0 at rest
    for _ in range(int(6.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert data.qpos[j.qposadr[0]] < 0.02  # shut against its stop


def test_door_opens_towards_the_front():
    model = compiled("self_closing_door")
    data = mujoco.MjData(model)
    handle = model.site("it/grasp/handle").id
    mujoco.mj_forward(model, data)
    closed = data.site_xpos[handle].copy()
    data.qpos[0] = 0.5
    mujoco.mj_forward(model, data)
    assert data.site_xpos[handle][0] > closed[0] + 0.2


@pytest.mark.parametrize("tilt_deg", [-60.0, -20.0, 0.0, 30.0, 75.0])
def test_bar_slider_equilibrium_is_proportional_to_the_tilt(tilt_deg):
    """Thesis ch. 3: two springs k hold the sliding mass m; tilted by theta it rests where
    2 k x = -m g sin(theta) (a positive tilt lowers the patient's end, at -y)."""
    k, m = 60.0, 0.8
    model = compiled("cooperative_bar", {"spring_n_per_m": k, "sliding_mass_kg": m})
    data = mujoco.MjData(model)
    tilt, slide = joint(model, "it/tilt"), joint(model, "it/slide")
    theta = np.radians(tilt_deg)
    x = -m * 9.81 * np.sin(theta) / (2 * k)
    data.qpos[tilt.qposadr[0]], data.qpos[slide.qposadr[0]] = theta, x
    mujoco.mj_forward(model, data)
    dof = slide.dofadr[0]
    assert data.qfrc_passive[dof] - data.qfrc_bias[dof] == pytest.approx(0.0, abs=1e-9)
    assert model.opt.gravity[2] == pytest.approx(-9.81)


def test_bar_turns_within_plus_minus_ninety_degrees():
    model = compiled("cooperative_bar")
    np.testing.assert_allclose(joint(model, "it/tilt").range, [-np.pi / 2, np.pi / 2])
    assert model.jnt_stiffness[joint(model, "it/slide").id] == pytest.approx(2 * 50.0)


def test_treadmill_harness_hoists_vertically_and_the_belt_carries_things_back():
    model = compiled("treadmill_harness", {"hoist_travel_m": 0.2, "belt_speed_m_per_s": 1.0})
    hoist = joint(model, "it/hoist")
    assert model.jnt_type[hoist.id] == mujoco.mjtJoint.mjJNT_SLIDE
    np.testing.assert_allclose(model.jnt_axis[hoist.id], [0, 0, 1])
    np.testing.assert_allclose(hoist.range, [0.0, 0.2])
    # a box dropped on the belt is carried towards -x
    spec = mujoco.MjSpec()
    tread = assets.get("treadmill_harness")
    tread.build(spec, spec.worldbody.add_body(name="tm"), tread.resolve({"belt_speed_m_per_s": 1.0}), "tm/")
    box = spec.worldbody.add_body(name="box", pos=[0.3, 0, 0.26])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.05, 0.05], mass=1.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    for _ in range(int(0.5 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert data.qvel[model.body("box").dofadr[0]] < -0.5


def test_shelf_levels_are_support_surfaces_at_their_heights():
    shelf = assets.get("shelf")
    p = shelf.resolve({"levels": 4, "first_level_m": 0.1, "level_spacing_m": 0.4})
    model = compiled("shelf", p)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    supports = [a for a in shelf.affordances(p) if a.kind == "support"]
    assert [a.pos[2] for a in supports] == pytest.approx([0.1, 0.5, 0.9, 1.3])
    for a in supports:
        geom = model.geom(f"it/{a.data['geom']}")
        assert data.geom_xpos[geom.id][2] + geom.size[2] == pytest.approx(a.pos[2])
    with pytest.raises(ParamError, match=r"^level_spacing_m: puts the top level at 3\.1 m"):
        shelf.resolve({"levels": 8, "first_level_m": 0.3, "level_spacing_m": 0.4})


def test_tools_start_at_the_flange_face_and_point_along_z():
    for asset in assets.all_assets():
        if not asset.is_tool:
            continue
        bounds = np.array(trimesh_bounds(asset))
        assert bounds[0][2] == pytest.approx(0.0, abs=1e-9), asset.id  # nothing behind the flange face
        assert bounds[1][2] > 0.01
        mounts = [a for a in asset.affordances(asset.resolve()) if a.kind == "mount" and a.name == "flange"]
        assert mounts and mounts[0].pos == (0.0, 0.0, 0.0)


def trimesh_bounds(asset):
    import trimesh

    return trimesh.Scene(list(asset.meshes(asset.resolve()).values())).bounds


@pytest.mark.parametrize("degree", [True, False])
def test_hinge_limits_are_radians_whatever_the_spec_angle_unit(degree):
    door = assets.get("self_closing_door")
    spec = mujoco.MjSpec()
    spec.compiler.degree = degree
    door.build(spec, spec.worldbody.add_body(name="d"), door.resolve({"max_open_rad": 1.2,
                                                                      "spring_preload_rad": 0.4}), "d/")
    model = spec.compile()
    j = model.joint("d/hinge")
    np.testing.assert_allclose(j.range, [0.0, 1.2])
    assert model.qpos_spring[j.qposadr[0]] == pytest.approx(-0.4)


def test_a_whole_float_level_count_is_accepted():
    shelf = assets.get("shelf")
    assert len([a for a in shelf.affordances(shelf.resolve({"levels": 2.0})) if a.kind == "support"]) == 2
    with pytest.raises(ParamError, match=r"^levels: must be a whole number$"):
        shelf.resolve({"levels": 2.5})


def test_roller_contact_site_stays_put_while_the_roller_spins():
    model = compiled("paint_roller")
    data = mujoco.MjData(model)
    site = model.site("it/contact/roller").id
    mujoco.mj_forward(model, data)
    before = data.site_xpos[site].copy()
    data.qpos[joint(model, "it/roller_spin").qposadr[0]] = 1.3
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.site_xpos[site], before, atol=1e-12)
    p = assets.get("paint_roller").resolve()
    assert before[2] == pytest.approx(p["arm_length_m"] + p["roller_radius_m"])
