"""The sim driver's compiled servo and sample (`haptics.drivers._sim_kernels`) against references
spelled out here: MuJoCo's own routines (mj_jacSite, mju_mat2Quat, mju_mulMatTMat,
mj_objectVelocity, mju_cholFactor/mju_cholSolve, mju_mulQuat), numpy's least squares, the physics
step's documented controller (targets, velocity loop, gravity model, patient wrench), and 10 s
runs: a held arm stays put, a commanded twist is followed."""
import os

import mujoco
import numpy as np
import pytest

from haptics.drivers import _sim_kernels as kernels
from haptics.drivers.base import Command
from haptics.drivers.sim import SimDriver
from haptics.drivers.sim_limits import LimitAvoidingSimDriver

RNG = np.random.default_rng(11)
Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
NEAR_LIMITS = np.array([2.6, 1.4, -2.5, -1.5, 1.5, 1.6, 1.5])  # outside the middle halves: the push is on


def make(scene, cls=SimDriver, q=Q0):
    driver = cls(scene, handle_site="handle")
    driver.set_joint_positions(np.clip(q, *driver.model.jnt_range[driver._qadr].T * 0.99))
    return driver


def wander(driver, seconds=0.2, seed=0):
    """Move the arm somewhere with some speed (joint velocity commands)."""
    rng = np.random.default_rng(seed)
    driver.send(Command.joint_velocity(rng.normal(scale=0.3, size=7)))
    for _ in range(int(seconds * 1000)):
        driver.advance_to(driver.time + 0.001)


def rotations(n):
    """Random rotation matrices (flat 9) plus half turns about x, y, z and a few about diagonals:
    every branch of mju_mat2Quat (trace > 0, or x, y or z the largest component)."""
    out = []
    for quat in RNG.normal(size=(n, 4)):
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, quat / np.linalg.norm(quat))
        out.append(mat)
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1], [1, 1, 1]):
        for angle in (np.pi, np.pi - 1e-3, 2.5):
            quat = np.empty(4)
            mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, float) / np.linalg.norm(axis), angle)
            mat = np.empty(9)
            mujoco.mju_quat2Mat(mat, quat)
            out.append(mat)
    return out


def test_mat2quat_is_mujocos_in_every_branch():
    branches = set()
    for mat in rotations(3000):
        expected, got = np.empty(4), np.empty(4)
        mujoco.mju_mat2Quat(expected, mat)
        kernels.mat2quat(mat, 0, got, 0)
        np.testing.assert_array_equal(got, expected)
        branches.add(0 if mat[0] + mat[4] + mat[8] > 0 else 1 + int(np.argmax(mat[[0, 4, 8]])))
    assert branches == {0, 1, 2, 3}


def test_the_relative_rotation_is_mujocos_mulMatTMat():
    mats = rotations(200)
    for a, b in zip(mats[:-1], mats[1:]):
        expected, got = np.empty((3, 3)), np.empty(9)
        mujoco.mju_mulMatTMat(expected, a.reshape(3, 3), b.reshape(3, 3))
        kernels.mat_t_mat3(a, b, got, 0)
        np.testing.assert_array_equal(got, expected.reshape(-1))


@pytest.mark.parametrize("n", [1, 3, 4, 5, 6])
def test_the_cholesky_solve_is_mujocos(n):
    for _ in range(50):
        a = RNG.normal(size=(n, n + 2))
        mat = a @ a.T + 1e-4 * np.eye(n)
        rhs = RNG.normal(size=n)
        factor = mat.copy()
        mujoco.mju_cholFactor(factor, 0.0)
        expected = np.empty(n)
        mujoco.mju_cholSolve(expected, factor, rhs)
        flat, got = mat.reshape(-1).copy(), np.empty(n)
        assert kernels.chol_solve(flat, n, rhs, got) == n
        # MuJoCo's order of operations; its vectorised (AVX) updates of long rows may round apart
        np.testing.assert_allclose(np.tril(flat.reshape(n, n)), np.tril(factor), rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(mat @ got, rhs, rtol=1e-8, atol=1e-10)


def test_the_damped_least_squares_rates_are_numpys_lstsq():
    """J^T (J J^T + l^2 I)^-1 v minimises |J x - v|^2 + l^2 |x|^2: lstsq of [J; l I] x = [v; 0]."""
    for rows in (3, 5, 6):
        for _ in range(20):
            jac, v, damping = RNG.normal(size=(rows, 7)), RNG.normal(size=rows), 0.01
            y, scratch = np.empty(rows), np.empty(rows * rows)
            kernels.damped_solve(jac, v, damping ** 2, scratch, y)
            expected = np.linalg.lstsq(np.vstack([jac, damping * np.eye(7)]), np.r_[v, np.zeros(7)], rcond=None)[0]
            assert np.allclose(jac.T @ y, expected, rtol=1e-9, atol=1e-12)


def test_the_damped_solve_refuses_a_mismatched_rhs():
    from haptics.drivers.sim import damped_solve

    with pytest.raises(ValueError, match="one number per Jacobian row"):
        damped_solve(np.ones((6, 7)), np.ones(5), 1e-4)


def jac_site(driver):
    d = driver.data
    jacp, jacr = np.zeros((3, driver.model.nv)), np.zeros((3, driver.model.nv))
    mujoco.mj_jacSite(driver.model, d, jacp, jacr, driver._flange)
    return np.vstack([jacp, jacr])[:, driver._dadr]


@pytest.mark.parametrize("seed", range(5))
def test_the_flange_jacobian_is_mj_jacSites(scene, seed):
    driver = make(scene)
    wander(driver, seed=seed)
    d, jac = driver.data, np.full((6, 7), np.nan)
    kernels.flange_jacobian(driver._idx, driver._joints, d.site_xpos, d.cdof, d.subtree_com, jac)
    np.testing.assert_array_equal(jac, jac_site(driver))


def test_the_flange_jacobian_leaves_out_dofs_that_do_not_move_the_flange():
    """A scene whose first dofs (a sliding cart) are not the arm's and do not carry it: the arm's
    columns are still mj_jacSite's, and marking an arm dof off the chain zeroes its column."""
    from haptics.robot import add_arm

    spec = mujoco.MjSpec()
    cart = spec.worldbody.add_body(name="cart", pos=[1, 0, 0])
    cart.add_joint(type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    cart.add_geom(size=[0.1, 0, 0], mass=1.0)
    stand = spec.worldbody.add_body(name="stand", pos=[0.1, 0.2, 0.3])
    add_arm(spec, stand)
    driver = SimDriver(spec.compile())
    driver.set_joint_positions(Q0)
    wander(driver)
    assert list(driver._dadr) == list(range(1, 8)) and driver._joints[kernels.J_CHAIN].all()
    d, jac = driver.data, np.empty((6, 7))
    kernels.flange_jacobian(driver._idx, driver._joints, d.site_xpos, d.cdof, d.subtree_com, jac)
    np.testing.assert_array_equal(jac, jac_site(driver))
    joints = driver._joints.copy()
    joints[kernels.J_CHAIN, 2] = 0
    kernels.flange_jacobian(driver._idx, joints, d.site_xpos, d.cdof, d.subtree_com, jac)
    assert not jac[:, 2].any() and np.array_equal(np.delete(jac, 2, axis=1), np.delete(jac_site(driver), 2, axis=1))


@pytest.mark.parametrize("seed", range(3))
def test_read_is_mujocos_pose_velocity_and_sensors_in_base_axes(scene, seed):
    driver = make(scene)
    driver.set_patient_wrench([3.0, -2.0, 1.0, 0.1, 0.0, -0.2])
    wander(driver, seed=seed)
    d, m = driver.data, driver.model
    before_q, before_dq = d.qpos[driver._qadr].copy(), d.qvel[driver._dadr].copy()
    driver.advance_to(driver.time + 0.001)
    state = driver.read()
    # the joints: the state at the start of the last step, as the poses and sensors MuJoCo reports
    np.testing.assert_array_equal(state.q, before_q)
    np.testing.assert_array_equal(state.dq, before_dq)
    rot_wb = d.xmat[driver._base].reshape(3, 3)
    rel, quat = np.empty((3, 3)), np.empty(4)
    mujoco.mju_mulMatTMat(rel, rot_wb, d.site_xmat[driver._flange].reshape(3, 3))
    mujoco.mju_mat2Quat(quat, rel.reshape(-1))
    np.testing.assert_array_equal(state.flange_quat, quat)
    vel = np.empty(6)  # [angular, linear], world axes
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, driver._flange, vel, 0)
    assert np.linalg.norm(vel) > 1e-3  # moving: the velocity is tested
    np.testing.assert_allclose(state.flange_twist, np.r_[rot_wb.T @ vel[3:], rot_wb.T @ vel[:3]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(state.flange_pos, rot_wb.T @ (d.site_xpos[driver._flange] - d.xpos[driver._base]),
                               rtol=0, atol=1e-15)
    force = d.sensordata[m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "robot/ft_force")]:][:3]
    torque = d.sensordata[m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "robot/ft_torque")]:][:3]
    np.testing.assert_array_equal(state.wrench_sensor, -np.r_[force, torque])
    assert state.time == d.time and state.stamp == driver.stamp


def test_read_returns_arrays_of_its_own(scene):
    driver = make(scene)
    driver.send(Command.joint_velocity([0.2] * 7))
    driver.advance_to(driver.time + 0.001)
    first = driver.read()
    kept = {name: getattr(first, name).copy() for name in ("q", "dq", "wrench_sensor", "flange_pos", "flange_quat",
                                                            "flange_twist")}
    for _ in range(20):
        driver.advance_to(driver.time + 0.001)
        later = driver.read()
    for name, value in kept.items():
        np.testing.assert_array_equal(getattr(first, name), value)  # a later read did not overwrite it
        assert not np.array_equal(getattr(later, name), value) or name == "wrench_sensor"
    assert first.q.shape == (7,) and first.flange_quat.shape == (4,) and first.flange_twist.shape == (6,)


def reference_pose_twist(driver, pose):
    """The pose servo's twist spelled out: the pose error as a rotation vector by mju_mulQuat and
    np.arctan2, over the time constant, each part capped."""
    d = driver.data
    rot_wb, pos_wb = d.xmat[driver._base].reshape(3, 3), d.xpos[driver._base]
    pos = rot_wb.T @ (d.site_xpos[driver._flange] - pos_wb)
    current = np.empty(4)
    mujoco.mju_mat2Quat(current, (rot_wb.T @ d.site_xmat[driver._flange].reshape(3, 3)).reshape(-1))
    err, conj = np.empty(4), np.empty(4)
    mujoco.mju_negQuat(conj, current)
    mujoco.mju_mulQuat(err, pose[3:] / np.linalg.norm(pose[3:]), conj)
    err *= np.sign(err[0]) or 1.0
    half_sin = np.linalg.norm(err[1:])
    rotvec = 2.0 * np.arctan2(half_sin, err[0]) * err[1:] / half_sin if half_sin > 1e-12 else np.zeros(3)
    twist = np.r_[pose[:3] - pos, rotvec] / driver.pose_time_constant_s
    for part in (twist[:3], twist[3:]):
        part *= min(1.0, driver.pose_max_speed / max(np.linalg.norm(part), 1e-300))
    return twist


@pytest.mark.parametrize("offset, angle, cap", [(0.001, 0.01, 0.25), (0.05, 0.5, 0.25), (0.05, 2.8, 1.0),
                                                (0.0, 0.0, 0.25), (0.02, 0.1, 0.05)])
def test_the_pose_servo_twist_is_the_spelled_out_error(scene, offset, angle, cap):
    driver = make(scene)
    wander(driver)
    driver.pose_max_speed = cap
    state = driver.read()
    axis = RNG.normal(size=3)
    turn = np.empty(4)
    mujoco.mju_axisAngle2Quat(turn, axis / np.linalg.norm(axis), angle)
    goal_quat = np.empty(4)
    mujoco.mju_mulQuat(goal_quat, turn, state.flange_quat)
    pose = np.r_[state.flange_pos + offset * np.array([1.0, -0.5, 0.3]), 3.0 * goal_quat]  # not unit: normalised
    np.testing.assert_allclose(driver._pose_servo_twist(pose), reference_pose_twist(driver, pose), rtol=1e-10,
                               atol=1e-12)


@pytest.mark.parametrize("cls", [SimDriver, LimitAvoidingSimDriver])
@pytest.mark.parametrize("gravity", [True, False])
@pytest.mark.parametrize("command", [Command.hold(), Command.joint_velocity([0.3, -0.2, 0.1, 0.2, -0.1, 0.3, 0.4]),
                                     Command.joint_position(Q0 + 0.05), Command.cartesian_velocity([0.02, 0, -0.01, 0, 0.1, 0])])
def test_the_physics_step_is_the_documented_controller(scene, cls, gravity, command):
    """Before each mj_step: targets += rates h (clipped to the actuators' range) into ctrl; the
    velocity loop kd (rates - qd) plus the gravity model qfrc_bias into qfrc_applied; the patient's
    wrench moved from the handle to its body's centre of mass into xfrc_applied."""
    driver = cls(scene, handle_site="handle", gravity_compensation=gravity)
    driver.set_joint_positions(Q0)
    wander(driver, 0.05)
    wrench = np.array([4.0, -1.0, 2.0, 0.3, -0.2, 0.1])
    driver.set_patient_wrench(wrench)
    driver.send(command)
    d, m, h = driver.data, driver.model, driver.model.opt.timestep
    for _ in range(3):
        target, qvel, bias = driver._target.copy(), d.qvel[driver._dadr].copy(), d.qfrc_bias[driver._dadr].copy()
        handle, com = d.site_xpos[driver._handle].copy(), d.xipos[driver._handle_body].copy()
        if command.mode == "cartesian_velocity":
            rates = driver._joint_rates(command.values)
        elif command.mode == "joint_velocity":
            rates = command.values
        else:
            rates = None
        if command.mode == "joint_position":
            target = command.values
        if rates is not None:
            target = target + rates * h
        target = np.clip(target, *m.actuator_ctrlrange[driver._act].T)
        servo = driver._servo_damping * ((0.0 if rates is None else rates) - qvel)
        driver.advance_to(driver.time + h)
        np.testing.assert_allclose(d.ctrl[driver._act], target, rtol=0, atol=1e-15)
        np.testing.assert_allclose(d.qfrc_applied[driver._dadr], servo + bias if gravity else servo, rtol=1e-14,
                                   atol=1e-14)
        np.testing.assert_allclose(d.xfrc_applied[driver._handle_body], np.r_[wrench[:3], wrench[3:] + np.cross(handle - com, wrench[:3])],
                                   rtol=1e-14, atol=1e-15)


def run(driver, seconds):
    states = []
    for _ in range(int(round(seconds * 1000))):
        driver.advance_to(driver.time + 0.001)
        states.append(driver.read())
    return states


@pytest.mark.parametrize("cls", [SimDriver, LimitAvoidingSimDriver])
def test_a_held_arm_stays_put_for_10_s(scene, cls):
    driver = make(scene, cls)
    start = driver.read()
    states = run(driver, 10.0)
    q = np.array([s.q for s in states])
    assert np.abs(q - start.q).max() < 1e-4
    assert np.abs(np.array([s.flange_pos for s in states]) - start.flange_pos).max() < 1e-4
    assert np.abs(np.array([s.flange_twist for s in states])).max() < 1e-3


def circle(t, speed=0.02, period=10.0):
    """A slow circle in the base's x-y plane: one turn in `period` s."""
    omega = 2 * np.pi / period
    return speed * np.array([np.cos(omega * t), np.sin(omega * t), 0.0])


def run_circle(driver, seconds=10.0):
    start, pos, expected, states = driver.read(), driver.read().flange_pos.copy(), [], []
    for k in range(int(seconds * 1000)):
        v = circle(k * 0.001)
        driver.send(Command.cartesian_velocity([*v, 0.0, 0.0, 0.0]))
        driver.advance_to(driver.time + 0.001)
        pos = pos + v * 0.001
        expected.append(pos)
        states.append(driver.read())
    return start, np.array(expected), states


@pytest.mark.parametrize("cls, free, max_speed_error, max_drift",
                         [(SimDriver, None, 1e-3, 2e-3), (LimitAvoidingSimDriver, None, 1.5e-3, 6e-3),
                          (LimitAvoidingSimDriver, (1.0, 0.0, 0.0), 1.5e-3, 6e-3)])
def test_a_commanded_twist_is_followed_for_10_s(scene, cls, free, max_speed_error, max_drift):
    """A slow circle (2 cm/s) for 10 s: the flange moves with the command (the servo lags by
    ~v 2/omega; the limit push, damped, leaks a little into the flange's motion) and, with all six
    held, its rotation stays put."""
    driver = make(scene, cls)
    if free is not None:
        driver.set_free_rotation(free)
    start, expected, states = run_circle(driver)
    twist = np.array([s.flange_twist for s in states])
    command = np.array([circle(k * 0.001) for k in range(len(states))])
    settled = slice(300, None)
    assert np.abs(twist[settled, :3] - command[settled]).max() < max_speed_error
    assert np.abs(np.array([s.flange_pos for s in states]) - expected).max() < max_drift
    if free is None:
        assert np.abs(twist[settled, 3:]).max() < 1e-3
        assert abs(abs(np.dot(states[-1].flange_quat, start.flange_quat)) - 1.0) < 1e-6


def test_from_near_the_limits_the_push_keeps_margins_that_the_plain_servo_loses(scene):
    margins = {}
    for cls in (SimDriver, LimitAvoidingSimDriver):
        driver = make(scene, cls, NEAR_LIMITS)
        lo, hi = driver.model.jnt_range[driver._qadr].T
        q = np.array([s.q for s in run_circle(driver)[2]])
        margins[cls] = np.abs(q - (lo + hi) / 2) / ((hi - lo) / 2)  # 0 at the middle, 1 at a limit
    plain, pushed = margins[SimDriver], margins[LimitAvoidingSimDriver]
    assert plain[0].max() > 0.9
    assert pushed[-1].max() < plain[-1].max() - 0.02 and pushed[-1].max() < pushed[0].max() - 0.02


class Reference:
    """The driver's controller spelled out with numpy and MuJoCo on a data of its own: rates by
    np.linalg.solve on mj_jacSite's Jacobian (an SVD basis across a free axis, the limit push by
    its formula), the pose servo by `reference_pose_twist`, targets, velocity loop, gravity
    model, the patient's wrench at the centre of mass, then mj_step."""

    def __init__(self, driver):
        self.driver, self.m = driver, driver.model
        self.d = mujoco.MjData(self.m)
        mujoco.mj_copyData(self.d, self.m, driver.data)
        self.target = driver._target.copy()

    def rates(self, twist):
        drv, d = self.driver, self.d
        rot = d.xmat[drv._base].reshape(3, 3)
        v = np.r_[rot @ twist[:3], rot @ twist[3:]]
        jacp, jacr = np.zeros((3, self.m.nv)), np.zeros((3, self.m.nv))
        mujoco.mj_jacSite(self.m, d, jacp, jacr, drv._flange)
        jac = np.vstack([jacp, jacr])[:, drv._dadr]
        free = getattr(drv, "free_axis", None)
        if isinstance(free, str):
            jac, v = jac[:3], v[:3]
        elif free is not None:
            basis = np.linalg.svd((d.site_xmat[drv._flange].reshape(3, 3) @ free)[None])[2][1:]
            jac, v = np.vstack([jac[:3], basis @ jac[3:]]), np.r_[v[:3], basis @ v[3:]]
        grad = np.zeros(7)
        if isinstance(drv, LimitAvoidingSimDriver):
            x = (d.qpos[drv._qadr] - drv._mid) / drv._half
            grad = -4.0 * drv.null_gain * np.sign(x) * (np.maximum(np.abs(x) - 0.5, 0.0) / 0.5) ** 2
        damped = jac @ jac.T + drv.dls_damping ** 2 * np.eye(len(jac))
        return jac.T @ np.linalg.solve(damped, v - jac @ grad) + grad

    def step(self, command, patient):
        drv, m, d, h = self.driver, self.m, self.d, self.m.opt.timestep
        rates = None
        if command.mode == "joint_velocity":
            rates = command.values
        elif command.mode == "cartesian_velocity":
            rates = self.rates(command.values)
        elif command.mode == "cartesian_position":
            saved, drv.data = drv.data, d
            try:
                rates = self.rates(reference_pose_twist(drv, command.values))
            finally:
                drv.data = saved
        elif command.mode == "joint_position":
            self.target = command.values.copy()
        if rates is not None:
            self.target = self.target + rates * h
        self.target = np.clip(self.target, *m.actuator_ctrlrange[drv._act].T)
        d.ctrl[drv._act] = self.target
        servo = drv._servo_damping * ((0.0 if rates is None else rates) - d.qvel[drv._dadr])
        d.qfrc_applied[drv._dadr] = servo + (d.qfrc_bias[drv._dadr] if drv.gravity_compensation else 0.0)
        lever = d.site_xpos[drv._handle] - d.xipos[drv._handle_body]
        d.xfrc_applied[drv._handle_body] = np.r_[patient[:3], patient[3:] + np.cross(lever, patient[:3])]
        mujoco.mj_step(m, d)


@pytest.mark.parametrize("cls, q, free, mode", [
    (SimDriver, Q0, None, "hold"), (SimDriver, Q0, None, "pose"),
    (SimDriver, Q0, None, "joints"), (LimitAvoidingSimDriver, NEAR_LIMITS, None, "twist"),
    (LimitAvoidingSimDriver, Q0, (0.3, -0.2, 0.9), "twist"), (LimitAvoidingSimDriver, NEAR_LIMITS, "all", "twist"),
    (LimitAvoidingSimDriver, NEAR_LIMITS, None, "pose")])
def test_a_10_s_run_is_the_spelled_out_controllers_joint_trajectory(scene, cls, q, free, mode):
    driver = make(scene, cls, q)
    if free is not None:
        driver.set_free_rotation(free)
    reference = Reference(driver)
    start = driver.read()
    turn, goal_quat = np.empty(4), np.empty(4)
    mujoco.mju_axisAngle2Quat(turn, np.array([0.6, 0.0, 0.8]), 0.6)
    mujoco.mju_mulQuat(goal_quat, turn, start.flange_quat)
    pose_goal = np.r_[start.flange_pos + [0.04, -0.03, 0.02], goal_quat]
    rng, previous = np.random.default_rng(3), "hold"
    for k in range(10000):
        t = k * 0.001
        patient = np.r_[3.0 * np.sin(2 * t), 2.0, -1.0 + np.cos(3 * t), 0.0, 0.1, 0.0]
        if mode == "hold":
            command = Command.hold()
        elif mode == "twist":
            command = Command.cartesian_velocity([*circle(t), 0.0, 0.05 * np.sin(t), 0.0])
        elif mode == "pose":
            command = Command.cartesian_position(pose_goal[:3], pose_goal[3:]) if t < 6 else Command.hold()
        else:
            command = Command.joint_velocity(rng.normal(scale=0.2, size=7)) if k % 2000 < 1000 else \
                Command.joint_position(Q0 + 0.1 * np.sin(t))
        driver.set_patient_wrench(patient)
        driver.send(command)
        if command.mode == "hold" and previous != "hold":
            reference.target = reference.d.qpos[driver._qadr].copy()  # send(): hold where the arm is now
        previous = command.mode
        driver.advance_to(driver.time + 0.001)
        reference.step(command, patient)
    np.testing.assert_allclose(driver.data.qpos, reference.d.qpos, rtol=0, atol=1e-9)
    np.testing.assert_allclose(driver.data.qvel, reference.d.qvel, rtol=0, atol=1e-8)
    assert np.abs(driver.data.qpos[driver._qadr] - start.q).max() > (1e-3 if mode != "hold" else 0.0)


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="no compiled kernels")
def test_the_kernels_are_compiled_at_construction_not_on_the_first_tick(scene):
    driver = LimitAvoidingSimDriver(scene, handle_site="handle")
    compiled = {k: len(getattr(kernels, k).signatures) for k in ("physics_step_table", "read_state_table", "accept_command",
                                                                 "take_patient_wrench")}
    assert all(compiled.values())
    for command in (Command.joint_velocity(np.arange(14.0)[::2] * 0.01), Command.joint_position(Q0),
                    Command.cartesian_velocity([0.01, 0, 0, 0, 0, 0]),
                    Command.cartesian_position(driver.read().flange_pos, driver.read().flange_quat), Command.hold()):
        driver.send(command)
        driver.set_patient_wrench(np.array([1.0, 2.0, 3.0, 0.0, 0.0, 0.0])[::-1])  # strided: copied in
        driver.advance_to(driver.time + 0.002)
        driver.read()
    assert {k: len(getattr(kernels, k).signatures) for k in compiled} == compiled


def test_settings_changed_at_run_time_reach_the_servo(scene):
    driver = make(scene, LimitAvoidingSimDriver, NEAR_LIMITS)
    twist = np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    rates = driver._joint_rates(twist)
    driver.null_gain = 0.0
    assert not np.allclose(driver._joint_rates(twist), rates)
    driver.dls_damping = 0.2
    slow = driver._joint_rates(twist)
    driver.dls_damping = 0.01
    assert np.linalg.norm(slow) < np.linalg.norm(driver._joint_rates(twist))
    driver.gravity_compensation = False
    driver.advance_to(driver.time + 0.001)
    assert driver._idx[kernels.I_GRAVITY] == 0
