"""TDE impedance control: the appendix-A model against pinocchio, and closed loops that must show
the desired impedance (planar model, and the 7-DOF arm simulated in MuJoCo)."""
import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy import signal

from haptics import IMPEDANCE_PRESETS, PinocchioArm, Planar2DOFRobot, TDEImpedance, planar_2dof_dynamics
from haptics.impedance import planar_2dof_kinematics, planar_2dof_mass_matrix
from haptics.robot import add_arm, build_pinocchio, flange_pose

PARAMS = dict(m1=6.0, m2=4.0, L1=0.3, Lc1=0.14, Lc2=0.2, I1=0.08, I2=0.05, theta1_os=0.25, theta2_os=-0.6, L2=0.42)
DT = 0.001


def _pinocchio_planar(p):
    """The same two links built independently as a pinocchio model of two z-axis revolute joints."""
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "j1")
    model.appendBodyToJoint(j1, pin.Inertia(p["m1"], np.array([p["Lc1"], 0, 0]), np.diag([1e-3, 1e-3, p["I1"]])),
                            pin.SE3.Identity())
    j2 = model.addJoint(j1, pin.JointModelRZ(), pin.SE3(np.eye(3), np.array([p["L1"], 0, 0])), "j2")
    model.appendBodyToJoint(j2, pin.Inertia(p["m2"], np.array([p["Lc2"], 0, 0]), np.diag([1e-3, 1e-3, p["I2"]])),
                            pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", j2, pin.SE3(np.eye(3), np.array([p["L2"], 0, 0])), pin.FrameType.OP_FRAME))
    model.gravity = pin.Motion.Zero()
    return model


def _to_pinocchio(q, p):
    """Thesis angles -> absolute link-1 angle and relative link-2 angle (dq_pin = T dq)."""
    return np.array([q[0] + p["theta1_os"], np.pi / 2 - (q[1] + p["theta2_os"] + p["theta1_os"])])


T = np.diag([1.0, -1.0])


def _configs(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, size=(n, 2)), rng.normal(size=(n, 2))


def test_mass_matrix_is_symmetric_positive_definite_and_dm_minus_2c_skew():
    h = 1e-6
    for q, dq in zip(*_configs(50)):
        m, c = planar_2dof_dynamics(q, dq, PARAMS)
        np.testing.assert_allclose(m, m.T, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(m) > 0)
        m_dot = (planar_2dof_mass_matrix(q + h * dq, PARAMS) - planar_2dof_mass_matrix(q - h * dq, PARAMS)) / (2 * h)
        n = m_dot - 2 * c
        np.testing.assert_allclose(n, -n.T, atol=1e-8)


def test_mass_matrix_and_coriolis_equal_pinocchio_on_the_same_planar_model():
    model = _pinocchio_planar(PARAMS)
    data = model.createData()
    for q, dq in zip(*_configs(30, seed=1)):
        m, c = planar_2dof_dynamics(q, dq, PARAMS)
        q_pin, v_pin = _to_pinocchio(q, PARAMS), T @ dq
        np.testing.assert_allclose(m, T.T @ pin.crba(model, data, q_pin) @ T, atol=1e-12)
        np.testing.assert_allclose(c @ dq, T.T @ pin.nonLinearEffects(model, data, q_pin, v_pin), atol=1e-12)
        np.testing.assert_allclose(c, T.T @ pin.computeCoriolisMatrix(model, data, q_pin, v_pin) @ T, atol=1e-12)


def test_end_effector_kinematics_equal_pinocchio():
    model = _pinocchio_planar(PARAMS)
    data = model.createData()
    tip = model.getFrameId("tip")
    for q, dq in zip(*_configs(20, seed=2)):
        x, jac, djdq = planar_2dof_kinematics(q, dq, PARAMS)
        q_pin, v_pin = _to_pinocchio(q, PARAMS), T @ dq
        pin.forwardKinematics(model, data, q_pin, v_pin, np.zeros(2))
        pin.updateFramePlacements(model, data)
        np.testing.assert_allclose(x, data.oMf[tip].translation[:2], atol=1e-12)
        j_pin = pin.computeFrameJacobian(model, data, q_pin, tip, pin.LOCAL_WORLD_ALIGNED)[:2]
        np.testing.assert_allclose(jac, j_pin @ T, atol=1e-12)
        acc = pin.getFrameClassicalAcceleration(model, data, tip, pin.LOCAL_WORLD_ALIGNED).linear[:2]
        np.testing.assert_allclose(djdq, acc, atol=1e-12)


def test_thesis_presets():
    assert IMPEDANCE_PRESETS["ch4_demonstration"].mass == 4.94
    assert IMPEDANCE_PRESETS["ch4_demonstration"].damping == 80.52
    assert IMPEDANCE_PRESETS["ch4_demonstration"].stiffness == 0.0
    assert IMPEDANCE_PRESETS["ch4_reproduction"].stiffness == 311.29


def _fit_impedance(x, force, dt):
    """Least-squares (M, B, K) with force = M x'' + B x' + K x, from a sampled response."""
    v = np.gradient(x, dt)
    a = np.gradient(v, dt)
    sl = slice(5, -5)
    coeffs, *_ = np.linalg.lstsq(np.column_stack([a[sl], v[sl], x[sl]]), force[sl], rcond=None)
    return coeffs


def _ideal_response(params, force, t):
    system = signal.lti([1.0], [params.mass, params.damping, params.stiffness])
    _, x, _ = signal.lsim(system, U=force, T=t, interp=False)
    return x


def _simulate_planar(controller, true_params, force_world, n):
    """The planar robot with its TRUE parameters, semi-implicit Euler at DT, pushed at the tip."""
    q, dq = np.array([-1.2, 0.9]), np.zeros(2)
    x_d, _, _ = planar_2dof_kinematics(q, dq, true_params)
    xs = np.zeros((n, 2))
    for k in range(n):
        f = force_world[k]
        tau = controller.step(q, dq, f, x_d)
        m, c = planar_2dof_dynamics(q, dq, true_params)
        x, jac, _ = planar_2dof_kinematics(q, dq, true_params)
        xs[k] = x - x_d
        dq = dq + DT * np.linalg.solve(m, tau + jac.T @ f - c @ dq - 0.5 * dq)  # unmodelled friction
        q = q + DT * dq
    return xs


def test_tde_on_the_planar_model_recovers_the_reproduction_impedance_despite_model_error():
    preset = IMPEDANCE_PRESETS["ch4_reproduction"]
    true_params = {**PARAMS, "m2": PARAMS["m2"] * 1.4, "I1": PARAMS["I1"] * 1.5}  # the nominal model is wrong
    n = 2500
    force = np.zeros((n, 2))
    force[100:, 1] = 15.0
    tde = TDEImpedance(Planar2DOFRobot(PARAMS), preset.mass, preset.damping, preset.stiffness, DT)
    nominal_only = TDEImpedance(Planar2DOFRobot(PARAMS), preset.mass, preset.damping, preset.stiffness, DT, tde=False)
    ideal = _ideal_response(preset, force[:, 1], np.arange(n) * DT)
    x_tde = _simulate_planar(tde, true_params, force, n)[:, 1]
    x_nom = _simulate_planar(nominal_only, true_params, force, n)[:, 1]
    err_tde = np.max(np.abs(x_tde - ideal))
    assert err_tde < 0.01 * np.max(ideal)
    assert err_tde < 0.2 * np.max(np.abs(x_nom - ideal))  # TDE removes most of the model error
    mass, damping, stiffness = _fit_impedance(x_tde, force[:, 1], DT)
    assert stiffness == pytest.approx(preset.stiffness, rel=0.02)
    assert damping == pytest.approx(preset.damping, rel=0.05)
    assert mass == pytest.approx(preset.mass, rel=0.1)


def _mujoco_arm_plant(tool_mass):
    """The 7-DOF arm in MuJoCo with its actuators off (torques go in as qfrc_applied) and a tool the
    controller's nominal model does not know about."""
    spec = mujoco.MjSpec()
    flange = add_arm(spec, spec.worldbody)
    tool = flange.add_body(name="tool")
    tool.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.03, 0.05], pos=[0, 0, 0.05], mass=tool_mass,
                  contype=0, conaffinity=0)
    spec.option.timestep = DT
    model = spec.compile()
    model.actuator_gainprm[:] = 0.0
    model.actuator_biasprm[:] = 0.0
    return model, mujoco.MjData(model), model.body("tool").id


def _simulate_arm(controller, force_world, n, q0, target):
    model, data, tool = _mujoco_arm_plant(tool_mass=1.0)
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    site = model.site("robot/flange").id
    x0 = data.site_xpos[site].copy()
    xs = np.zeros((n, 3))
    wrench = np.zeros(controller.robot.task_dim)
    for k in range(n):
        f = force_world[k]
        wrench[:3] = f
        data.qfrc_applied[:] = controller.step(data.qpos.copy(), data.qvel.copy(), wrench, target)
        # The push acts at the flange origin; xfrc_applied acts at the tool's centre of mass.
        data.xfrc_applied[tool, :3] = f
        data.xfrc_applied[tool, 3:] = -np.cross(data.xipos[tool] - data.site_xpos[site], f)
        mujoco.mj_step(model, data)
        xs[k] = data.site_xpos[site] - x0
    return xs


# A well-conditioned pose of the arm (the 6-D Jacobian's smallest singular value is 0.18).
Q0 = np.array([1.07, 0.8, 0.03, -0.92, 0.02, -0.39, 0.1])


def _arm_controller(preset_name, orientation, tde=True):
    pmodel = build_pinocchio()
    pos, quat = flange_pose(pmodel, pmodel.createData(), Q0)
    arm = PinocchioArm(pmodel, orientation=orientation)
    return TDEImpedance.from_preset(arm, preset_name, DT, tde=tde), ((pos, quat) if orientation else pos)


@pytest.mark.parametrize("orientation", [False, True])
@pytest.mark.parametrize("preset_name", ["ch4_reproduction", "ch4_demonstration"])
def test_tde_on_the_7dof_arm_in_mujoco_renders_the_thesis_impedance(preset_name, orientation):
    preset = IMPEDANCE_PRESETS[preset_name]
    controller, target = _arm_controller(preset_name, orientation)
    n = 1500
    force = np.zeros((n, 3))
    force[100:, 0] = 10.0
    xs = _simulate_arm(controller, force, n, Q0, target)
    # x is read after each mj_step, which applies that sample's force: one step ahead of the input.
    ideal = _ideal_response(preset, force[:, 0], np.arange(n) * DT)
    assert np.max(np.abs(xs[:, 0] - ideal)) < 0.02 * np.max(np.abs(ideal))
    assert np.max(np.abs(xs[:, 1:])) < 0.01 * np.max(np.abs(ideal))  # the other axes stay put
    mass, damping, stiffness = _fit_impedance(xs[:, 0], force[:, 0], DT)
    assert damping == pytest.approx(preset.damping, rel=0.05)
    if preset.stiffness:
        assert stiffness == pytest.approx(preset.stiffness, rel=0.03)
    else:
        assert abs(stiffness) < 0.03 * IMPEDANCE_PRESETS["ch4_reproduction"].stiffness


def test_tde_removes_the_error_of_an_unmodelled_tool_that_the_nominal_controller_shows():
    n = 2000
    force = np.zeros((n, 3))
    force[:, 0] = 10.0
    expected = 10.0 / IMPEDANCE_PRESETS["ch4_reproduction"].stiffness
    finals = {}
    for tde in (True, False):
        controller, target = _arm_controller("ch4_reproduction", orientation=False, tde=tde)
        finals[tde] = _simulate_arm(controller, force, n, Q0, target)[-1]
    np.testing.assert_allclose(finals[True], [expected, 0, 0], atol=1e-4)
    assert np.linalg.norm(finals[False] - [expected, 0, 0]) > 5e-3  # the 1 kg tool sags the nominal one


def test_bad_parameters_name_the_field():
    with pytest.raises(ValueError, match="params.Lc2"):
        planar_2dof_dynamics([0, 0], [0, 0], {k: v for k, v in PARAMS.items() if k != "Lc2"})
    with pytest.raises(ValueError, match="mass"):
        TDEImpedance(Planar2DOFRobot(PARAMS), 0.0, 1.0)
    with pytest.raises(ValueError, match="preset"):
        TDEImpedance.from_preset(Planar2DOFRobot(PARAMS), "ch9")


def test_7dof_nominal_terms_equal_mujocos_on_the_same_arm():
    """PinocchioArm's CRBA mass matrix, RNEA bias (+ joint damping), flange Jacobian and J' q' against
    MuJoCo's mj_fullM, qfrc_bias, mj_jacSite and mj_jacDot (and a finite difference of J along q'),
    and its task error against scipy's rotation vector."""
    from scipy.spatial.transform import Rotation

    spec = mujoco.MjSpec()
    add_arm(spec, spec.worldbody)
    model = spec.compile()
    data = mujoco.MjData(model)
    site = model.site("robot/flange").id
    arm = PinocchioArm(build_pinocchio(), orientation=True)

    def jacobian(q):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, jr, site)
        return np.vstack([jp, jr])

    rng = np.random.default_rng(5)
    for _ in range(10):
        q, dq = rng.uniform(-1.5, 1.5, 7), rng.normal(size=7)
        target_pos, target_quat = rng.normal(scale=0.3, size=3), Rotation.random(random_state=rng).as_quat(scalar_first=True)
        t = arm.terms(q, dq, (target_pos, target_quat))
        h = 1e-6
        jdot_fd = (jacobian(q + h * dq) - jacobian(q - h * dq)) / (2 * h)
        j = jacobian(q)
        data.qvel[:] = dq
        mujoco.mj_forward(model, data)
        mass = np.zeros((7, 7))
        mujoco.mj_fullM(model, data, mass)
        jdp, jdr = np.zeros((3, 7)), np.zeros((3, 7))
        mujoco.mj_jacDot(model, data, jdp, jdr, data.site_xpos[site], model.site_bodyid[site])
        np.testing.assert_allclose(t.mass_matrix, mass, atol=1e-12)
        np.testing.assert_allclose(t.bias, data.qfrc_bias + model.dof_damping * dq, atol=1e-12)
        np.testing.assert_allclose(t.jacobian, j, atol=1e-12)
        np.testing.assert_allclose(t.jacobian_dot_dq, np.vstack([jdp, jdr]) @ dq, atol=1e-12)
        np.testing.assert_allclose(t.jacobian_dot_dq, jdot_fd @ dq, atol=1e-7)
        rot = data.site_xmat[site].reshape(3, 3)
        np.testing.assert_allclose(t.error[:3], data.site_xpos[site] - target_pos, atol=1e-12)
        expected_rot = (Rotation.from_matrix(rot) * Rotation.from_quat(target_quat, scalar_first=True).inv()).as_rotvec()
        np.testing.assert_allclose(t.error[3:], expected_rot, atol=1e-9)
