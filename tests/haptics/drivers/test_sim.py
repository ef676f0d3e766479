"""The MuJoCo sim driver: base-frame state, wrist sensor, patient force, commands, determinism."""
import numpy as np
import pytest

from haptics.robot.rotations import quat_to_matrix
from haptics.drivers.base import Command
from haptics.drivers.sim import SimDriver
from haptics.robot import build_pinocchio, flange_jacobian, flange_pose


Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])  # as in conftest.arm_scene's fixture `arm`


def make(scene):
    driver = SimDriver(scene, handle_site="handle")
    driver.set_joint_positions(Q0)
    return driver


def run(driver, seconds, start=None):
    t0 = driver.time if start is None else start
    for k in range(1, int(round(seconds * 1000)) + 1):
        driver.advance_to(t0 + k * 0.001)


def test_flange_pose_and_twist_in_the_base_frame_match_pinocchio(scene):
    driver = make(scene)
    driver.send(Command.joint_velocity([0.1, -0.05, 0.2, 0.1, -0.1, 0.05, 0.3]))
    run(driver, 0.3)
    state = driver.read()
    model = build_pinocchio()
    data = model.createData()
    pos, quat = flange_pose(model, data, state.q)
    assert np.allclose(state.flange_pos, pos, atol=1e-9)
    assert abs(np.dot(state.flange_quat, quat)) == pytest.approx(1.0, abs=1e-9)
    assert np.allclose(state.flange_twist, flange_jacobian(model, data, state.q) @ state.dq, atol=1e-9)


def test_wrist_sensor_reads_patient_force_plus_tool_weight(scene, arm):
    driver = make(scene)
    push_world = np.array([10.0, 0.0, 0.0])
    driver.set_patient_wrench([*push_world, 0, 0, 0])
    run(driver, 2.0)
    state = driver.read()
    load_base = quat_to_matrix(state.flange_quat) @ state.wrench_sensor[:3]
    expected_world = push_world + arm.TOOL_MASS * np.array([0, 0, -9.81])
    assert np.allclose(load_base, quat_to_matrix(arm.STAND_QUAT).T @ expected_world, atol=0.05)


def test_cartesian_velocity_moves_the_flange_and_hold_stops_it(scene):
    driver = make(scene)
    start = driver.read().flange_pos
    driver.send(Command.cartesian_velocity([0.05, 0, -0.02, 0, 0, 0]))
    run(driver, 0.5)
    moving = driver.read()
    moved = moving.flange_pos - start
    assert np.allclose(moving.flange_twist[:3], [0.05, 0, -0.02], atol=1e-3)
    # The servo lags the integrated target by about v * 2/omega (~1.5 mm here).
    assert np.allclose(moved, [0.025, 0, -0.01], atol=2.5e-3)
    driver.send(Command.hold())
    run(driver, 0.3)
    held = driver.read()
    assert np.linalg.norm(held.flange_twist[:3]) < 1e-3
    assert np.linalg.norm(held.flange_pos - start - moved) < 2e-3


def test_stamps_advance_per_tick_and_runs_are_deterministic(scene):
    def trace():
        driver = make(scene)
        driver.set_patient_wrench([0, 5, 0, 0, 0, 0])
        out = []
        for k in range(1, 101):
            driver.advance_to(k * 0.001)
            out.append(driver.read())
        return out
    a, b = trace(), trace()
    assert [s.stamp for s in a] == list(range(1, 101))
    assert all(np.array_equal(x.q, y.q) and np.array_equal(x.wrench_sensor, y.wrench_sensor) for x, y in zip(a, b))
    driver = make(scene)
    driver.advance_to(0.0)  # no time passed: no new sample
    assert driver.read().stamp == 0


def test_a_model_without_the_arm_is_rejected():
    import mujoco

    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    with pytest.raises(ValueError, match="robot/S"):
        SimDriver(spec.compile())


def test_cartesian_position_command_servos_the_flange_to_the_pose(scene):
    driver = make(scene)
    start = driver.read()
    goal = start.flange_pos + np.array([0.03, -0.02, 0.02])
    half_turn_z = np.array([np.cos(0.1), 0, 0, np.sin(0.1)])  # +0.2 rad about base z
    w1, x1, y1, z1 = half_turn_z
    w2, x2, y2, z2 = start.flange_quat
    goal_quat = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                          w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    driver.send(Command.cartesian_position(goal, goal_quat))
    run(driver, 1.0)
    end = driver.read()
    assert np.allclose(end.flange_pos, goal, atol=1e-3)
    assert abs(np.dot(end.flange_quat, goal_quat)) == pytest.approx(1.0, abs=1e-5)


@pytest.mark.parametrize("bad", [
    Command.cartesian_velocity([np.nan, 0, 0, 0, 0, 0]),
    Command.joint_velocity([0, 0, 0, np.inf, 0, 0, 0]),
    Command.joint_position([0.0, 0.5, np.nan, -1.2, 0.0, 0.8, 0.0]),
])
def test_a_command_with_nan_is_refused_and_the_arm_holds(scene, bad):
    driver = make(scene)
    driver.send(Command.cartesian_velocity([0.05, 0, 0, 0, 0, 0]))
    run(driver, 0.2)
    driver.send(bad)
    run(driver, 0.3)
    state = driver.read()
    assert driver.rejected_commands == 1
    assert np.all(np.isfinite(state.q)) and np.all(np.isfinite(driver.data.qpos))
    assert np.linalg.norm(state.flange_twist[:3]) < 1e-3  # holding, not moving on the old command


def test_a_command_of_a_strided_or_read_only_array_is_obeyed_as_a_copy_of_it(scene):
    # the compiled send takes any float64 vector (a view into a bigger array, a frozen one)
    twist = np.zeros(12)
    twist[0] = 0.05
    frozen = np.array([0.05, 0, 0, 0, 0, 0])
    frozen.flags.writeable = False
    for values in (twist[::2], frozen):
        driver = make(scene)
        start = driver.read().flange_pos
        driver.send(Command.cartesian_velocity(values))
        run(driver, 0.3)
        assert driver.rejected_commands == 0
        assert driver.read().flange_pos[0] - start[0] > 0.005  # moving along x, as told


def test_the_patient_wrench_is_six_finite_numbers_copied_in_or_refused_leaving_the_last_one(scene):
    driver = make(scene)
    given = np.array([1.0, -2.0, 3.0, 0.1, 0.0, -0.2])
    driver.set_patient_wrench(given)
    given[0] = 99.0  # the driver took a copy
    np.testing.assert_array_equal(driver.patient_wrench_world, [1.0, -2.0, 3.0, 0.1, 0.0, -0.2])
    driver.set_patient_wrench([0, 5, 0, 0, 0, 0])  # any six numbers, as floats
    driver.set_patient_wrench(np.arange(6.0).reshape(6, 1))
    np.testing.assert_array_equal(driver.patient_wrench_world, np.arange(6.0))
    for bad in ([np.nan, 0, 0, 0, 0, 0], [0, 0, np.inf, 0, 0, 0], np.zeros(5), [1.0] * 7):
        with pytest.raises(ValueError, match="patient_wrench: must be 6 finite numbers"):
            driver.set_patient_wrench(bad)
    np.testing.assert_array_equal(driver.patient_wrench_world, np.arange(6.0))
