"""The arm description, its MuJoCo body tree and its pinocchio model agree; IK and reachability."""
import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from haptics.robot import SIA5, add_arm, build_pinocchio, flange_jacobian, flange_pose, inverse_kinematics, reachability
from haptics.robot.rotations import quat_to_matrix as rotation_from_wxyz


def _compiled(degree=True, base_pos=(0, 0, 0), base_quat=(1, 0, 0, 0), arm=SIA5):
    spec = mujoco.MjSpec()
    spec.compiler.degree = degree
    mount = spec.worldbody.add_body(name="mount", pos=list(base_pos), quat=list(base_quat))
    flange = add_arm(spec, mount, arm=arm)
    return spec, flange, spec.compile()


def _random_configs(n, seed=0, arm=SIA5):
    return np.random.default_rng(seed).uniform(arm.lower, arm.upper, size=(n, arm.nq))


def test_description_lists_the_published_joints_in_radians():
    assert SIA5.joint_names == ("S", "L", "E", "U", "R", "B", "T")
    np.testing.assert_allclose(np.rad2deg(SIA5.lower), [-180, -110, -170, -90, -90, -110, -90])
    np.testing.assert_allclose(np.rad2deg(SIA5.upper), [180, 110, 170, 115, 90, 110, 90])
    assert np.all((np.rad2deg(SIA5.velocity_limits) >= 200) & (np.rad2deg(SIA5.velocity_limits) <= 350))
    assert SIA5.payload_kg == 5.0


@pytest.mark.parametrize("degree", [True, False])
def test_mujoco_joint_limits_and_actuators_equal_the_description(degree):
    _, _, model = _compiled(degree=degree)
    for name, lo, hi in zip(SIA5.joint_names, SIA5.lower, SIA5.upper):
        joint = model.joint(f"robot/{name}")
        np.testing.assert_allclose(joint.range, [lo, hi], rtol=0, atol=1e-12)
        assert model.jnt_limited[joint.id]
        actuator = model.actuator(f"robot/{name}")
        np.testing.assert_allclose(actuator.ctrlrange, [lo, hi], rtol=0, atol=1e-12)
        assert model.actuator_trnid[actuator.id][0] == joint.id
    for name in ("robot/ft_force", "robot/ft_torque"):
        assert model.sensor(name).dim[0] == 3


def test_actuator_gain_is_settable():
    spec = mujoco.MjSpec()
    add_arm(spec, spec.worldbody, kp=123.0, kv=np.arange(1.0, 8.0))
    model = spec.compile()
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], 123.0)
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -123.0)
    np.testing.assert_allclose(model.actuator_biasprm[:, 2], -np.arange(1.0, 8.0))
    with pytest.raises(ValueError, match="kp"):
        add_arm(spec, spec.worldbody, prefix="other/", kp=-1.0)


def test_pinocchio_flange_pose_equals_mujoco_site_for_random_configurations():
    base_pos, base_quat = np.array([0.3, -0.2, 0.75]), np.array([np.cos(0.35), 0, 0, np.sin(0.35)])
    _, _, model = _compiled(base_pos=base_pos, base_quat=base_quat)
    data = mujoco.MjData(model)
    pmodel = build_pinocchio()
    pdata = pmodel.createData()
    base = pin.SE3(rotation_from_wxyz(base_quat), base_pos)
    flange_site, ft_site = model.site("robot/flange").id, model.site("robot/ft_site").id
    for q in _random_configs(50):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos, quat = flange_pose(pmodel, pdata, q)
        world = base * pin.SE3(rotation_from_wxyz(quat), pos)
        np.testing.assert_allclose(data.site_xpos[flange_site], world.translation, atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[flange_site].reshape(3, 3), world.rotation, atol=1e-9)
        np.testing.assert_allclose(data.site_xpos[ft_site], world.translation, atol=1e-9)


def test_returned_body_is_the_flange_frame():
    spec, flange, model = _compiled()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    body = model.body(flange.name)
    # At q = 0 the forearm points along +x, so the approach direction (+z of the flange) is +x.
    np.testing.assert_allclose(data.xmat[body.id].reshape(3, 3)[:, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(data.xpos[body.id], data.site_xpos[model.site("robot/flange").id], atol=1e-12)
    assert model.body_mass[body.id] == 0.0


def test_position_servos_hold_a_pose_against_gravity():
    spec = mujoco.MjSpec()
    add_arm(spec, spec.worldbody)
    spec.option.timestep = 0.001
    model = spec.compile()
    data = mujoco.MjData(model)
    q = _random_configs(1, seed=11)[0] * 0.5
    data.qpos[:] = q
    data.ctrl[:] = q
    for _ in range(2000):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    assert np.max(np.abs(data.qvel)) < 1e-3  # damped servos settle
    assert np.max(np.abs(data.qpos - q)) < 0.05  # within a gravity sag of the command


def test_ft_sensor_measures_the_load_of_a_tool_built_on_the_flange():
    spec = mujoco.MjSpec()
    flange = add_arm(spec, spec.worldbody)
    mass, com = 1.5, np.array([0.02, -0.01, 0.08])
    tool = flange.add_body(name="tool", pos=[0, 0, 0])
    tool.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.03, 0, 0], pos=list(com), mass=mass,
                  contype=0, conaffinity=0)  # no contact: statics only
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = _random_configs(1, seed=3)[0]
    data.qacc[:] = 0.0  # static: the wrist holds the tool against gravity only
    mujoco.mj_inverse(model, data)
    site = model.site("robot/ft_site").id
    rot = data.site_xmat[site].reshape(3, 3)
    support_world = -mass * model.opt.gravity  # what the wrist exerts on the tool
    force = data.sensor("robot/ft_force").data
    torque = data.sensor("robot/ft_torque").data
    np.testing.assert_allclose(force, rot.T @ support_world, atol=1e-9)
    np.testing.assert_allclose(torque, np.cross(com, rot.T @ support_world), atol=1e-9)


def test_jacobian_matches_finite_differences_and_mujoco():
    _, _, model = _compiled()
    data = mujoco.MjData(model)
    pmodel = build_pinocchio()
    pdata = pmodel.createData()
    site = model.site("robot/flange").id
    h = 1e-6
    for q in _random_configs(10, seed=1):
        jac = flange_jacobian(pmodel, pdata, q)
        assert jac.shape == (6, 7)
        numeric = np.zeros((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = h
            p_plus, q_plus = flange_pose(pmodel, pdata, q + dq)
            p_minus, q_minus = flange_pose(pmodel, pdata, q - dq)
            numeric[:3, i] = (p_plus - p_minus) / (2 * h)
            r_plus, r_minus = rotation_from_wxyz(q_plus), rotation_from_wxyz(q_minus)
            numeric[3:, i] = pin.log3(r_plus @ r_minus.T) / (2 * h)
        np.testing.assert_allclose(jac, numeric, atol=1e-7)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
        mujoco.mj_jacSite(model, data, jacp, jacr, site)
        np.testing.assert_allclose(jac, np.vstack([jacp, jacr]), atol=1e-12)


def test_ik_round_trip_on_random_reachable_poses():
    pmodel = build_pinocchio()
    pdata = pmodel.createData()
    for i, q in enumerate(_random_configs(12, seed=2)):
        pos, quat = flange_pose(pmodel, pdata, q)
        fit = inverse_kinematics(pmodel, pos, quat, seed=i)
        assert fit.success, fit
        assert np.all(fit.q >= SIA5.lower) and np.all(fit.q <= SIA5.upper)
        got_pos, got_quat = flange_pose(pmodel, pdata, fit.q)
        assert np.linalg.norm(got_pos - pos) <= 1e-4
        assert np.linalg.norm(pin.log3(rotation_from_wxyz(quat).T @ rotation_from_wxyz(got_quat))) <= 1e-3


def test_ik_position_only():
    pmodel = build_pinocchio()
    pos, _ = flange_pose(pmodel, pmodel.createData(), _random_configs(1, seed=5)[0])
    fit = inverse_kinematics(pmodel, pos)
    assert fit.success and fit.position_error_m <= 1e-4 and fit.orientation_error_rad == 0.0


def test_reachability_reports_reachable_and_far_targets_in_world_frame():
    base_pos, base_quat = np.array([1.0, 2.0, 0.5]), np.array([np.cos(0.4), 0, 0, np.sin(0.4)])
    pmodel = build_pinocchio()
    pos_base, quat_base = flange_pose(pmodel, pmodel.createData(), _random_configs(1, seed=7)[0])
    base = pin.SE3(rotation_from_wxyz(base_quat), base_pos)
    world = base * pin.SE3(rotation_from_wxyz(quat_base), pos_base)
    far = base_pos + np.array([0.0, 0.0, 0.31]) + np.array([1.31, 0.0, 0.0])
    x, y, z, w = pin.Quaternion(world.rotation).coeffs()
    reach, out = reachability([("handle", world.translation, (w, x, y, z)), ("far", far, None)],
                              base_pos=base_pos, base_quat=base_quat)
    assert reach.name == "handle" and reach.reachable and reach.reason == ""
    assert not out.reachable
    assert out.reason == f"out of reach: 1.31 m from the shoulder, arm reaches {SIA5.max_reach_m:.2f} m"


def test_reach_bound_is_not_exceeded_by_any_configuration():
    pmodel = build_pinocchio()
    pdata = pmodel.createData()
    distances = [np.linalg.norm(flange_pose(pmodel, pdata, q)[0] - SIA5.shoulder_m) for q in _random_configs(2000, seed=9)]
    assert max(distances) <= SIA5.max_reach_m
    # The arm stretched out (U and B straightening the chain) comes close to the bound.
    assert max(distances) > 0.9 * SIA5.max_reach_m


def test_reachability_names_the_joint_that_would_pass_its_limit():
    # Lock every joint near zero except U, whose range stops at 0: a target that needs U = +60 deg
    # is inside the reach bound but reachable only past U's limit.
    def locked(j):
        if j.name == "U":
            return dataclasses.replace(j, lower_deg=-90.0, upper_deg=0.0)
        return dataclasses.replace(j, lower_deg=-1.0, upper_deg=1.0)

    arm = dataclasses.replace(SIA5, joints=tuple(locked(j) for j in SIA5.joints))
    q = np.zeros(7)
    q[3] = np.deg2rad(60)
    pmodel = build_pinocchio(arm)
    pos, _ = flange_pose(pmodel, pmodel.createData(), q)
    (result,) = reachability([("needs U", pos, None)], arm=arm)
    assert not result.reachable
    assert result.reason == "needs joint U beyond its limit"


def test_bad_targets_are_rejected_with_the_field():
    with pytest.raises(ValueError, match=r"targets\[0\].pos"):
        reachability([("x", (0.0, 0.1), None)])
    with pytest.raises(ValueError, match="quat_wxyz"):
        reachability([("x", (0.3, 0.0, 0.5), (0, 0, 0, 0))])


def _pose_of(model, q):
    return flange_pose(model, model.createData(), q)


def test_ik_with_a_posture_prefers_the_solution_nearest_it():
    """The arm is redundant (7 joints, 6-D pose): among the solutions, `posture` picks the natural one.
    Independent check: the target comes from a configuration near the ready posture, so a solution at
    least that near exists; plain IK (first solution) lands anywhere in the self-motion."""
    from haptics.robot import ready_posture

    model = build_pinocchio(SIA5)
    rng = np.random.default_rng(3)
    nearer, plain_far = 0, 0
    for _ in range(6):
        q_true = SIA5.clip(ready_posture(SIA5) + rng.normal(0.0, 0.35, SIA5.nq))
        pos, quat = _pose_of(model, q_true)
        posture = ready_posture(SIA5, pos)
        fit = inverse_kinematics(model, pos, quat, posture=posture, restarts=2)
        assert fit.success
        got_pos, got_quat = _pose_of(model, fit.q)
        assert np.linalg.norm(got_pos - pos) < 1e-4 and abs(abs(np.dot(got_quat, quat)) - 1) < 1e-6
        assert np.all(fit.q >= SIA5.lower - 1e-12) and np.all(fit.q <= SIA5.upper + 1e-12)
        distance = np.linalg.norm(fit.q - posture)
        nearer += distance <= np.linalg.norm(q_true - posture) + 1e-3
        plain = inverse_kinematics(model, pos, quat, q0=SIA5.clip(rng.uniform(SIA5.lower, SIA5.upper)), restarts=2)
        plain_far += plain.success and np.linalg.norm(plain.q - posture) > distance + 1e-3
    assert nearer == 6  # never further from the posture than the configuration the target came from
    assert plain_far >= 3  # and the plain solve usually is
    # deterministic: the same call gives the same angles
    again = inverse_kinematics(model, pos, quat, posture=posture, restarts=2)
    np.testing.assert_array_equal(again.q, fit.q)


def test_ready_posture_faces_the_target():
    from haptics.robot import ready_posture

    np.testing.assert_allclose(ready_posture(SIA5), np.deg2rad(SIA5.ready_deg))
    assert ready_posture(SIA5, [0.0, 0.4, 0.2])[0] == pytest.approx(np.pi / 2)
    assert ready_posture(SIA5, [-0.3, -0.3, 0.2])[0] == pytest.approx(-3 * np.pi / 4)
    np.testing.assert_array_equal(ready_posture(SIA5, [0.0, 0.0, 0.5]), ready_posture(SIA5))


def test_mujoco_joints_sit_at_the_published_sia5_points_with_the_published_axes():
    """Issue 2's public kinematic facts, typed in independently of the description: joint positions
    and axes in the base frame at q = 0, and the flange 0.011 m beyond T."""
    _, _, model = _compiled()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    expected = {"S": ((0, 0, 0.31), (0, 0, 1)), "L": ((0, 0, 0.31), (0, 1, 0)), "E": ((0, 0, 0.58), (0, 0, 1)),
                "U": ((0.085, 0, 0.58), (0, -1, 0)), "R": ((0.355, 0, 0.64), (-1, 0, 0)),
                "B": ((0.355, 0, 0.64), (0, -1, 0)), "T": ((0.489, 0, 0.64), (-1, 0, 0))}
    for name, (pos, axis) in expected.items():
        joint = model.joint(f"robot/{name}").id
        np.testing.assert_allclose(data.xanchor[joint], pos, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(data.xaxis[joint], axis, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(data.site_xpos[model.site("robot/flange").id], [0.5, 0, 0.64], atol=1e-12)
