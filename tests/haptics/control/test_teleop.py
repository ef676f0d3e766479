"""Teleoperation in simulation: a scripted hand moves the master, the slave arm (MuJoCo) follows,
touches a wall, and the master feels the wall through the slave's F/T sensor."""
import mujoco
import numpy as np
import pytest

from haptics import (
    DifferentialIK,
    HapticMaster,
    MasterDevice,
    ScriptedHand,
    Teleoperation,
    TeleopScaling,
    ToolLoad,
    WrenchProcessing,
    WrenchProcessor,
    load_from_mujoco,
)
from haptics.robot import SIA5, add_arm, build_pinocchio
from haptics.robot.kinematics import rotation_from_wxyz, flange_pose

DT = 0.001
Q0 = np.array([0.0, 1.0, 0.0, 1.9, 0.0, -1.4, 0.0])  # flange 0.58 m from the shoulder, tool forward-down
TOOL_MASS = 0.3
TIP_RADIUS = 0.02
SERVO_SCALE = 0.15
TIP_OFFSET = 0.05  # a short stylus: the round tip 5 cm out along the approach axis


def _slave_world(wall_x):
    """The arm with a small round tool, and (optionally) a wall whose face is at x = wall_x."""
    spec = mujoco.MjSpec()
    spec.option.timestep = DT
    # Softer servos than the defaults: with position-forward/force-feedback teleoperation the
    # master feels the slave servo's stiffness at the wall, and it must stay within the device range.
    kp = np.array([j.position_kp for j in SIA5.joints]) * SERVO_SCALE
    kv = np.array([j.position_kv for j in SIA5.joints]) * np.sqrt(SERVO_SCALE)
    flange = add_arm(spec, spec.worldbody, kp=kp, kv=kv)
    tool = flange.add_body(name="tool")
    tool.add_geom(name="tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[TIP_RADIUS, 0, 0], pos=[0, 0, TIP_OFFSET],
                  mass=TOOL_MASS)
    if wall_x is not None:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.5, 0.5], pos=[wall_x + 0.05, 0, 0.5],
                                solref=[0.01, 1.0])
    model = spec.compile()
    return model, mujoco.MjData(model)


def _servo_step(model, data):
    """One step with the slave controller's gravity (and Coriolis) feed-forward, as an industrial
    controller adds to its position servos; MuJoCo's own bias force of the last state stands in."""
    data.qfrc_applied[:] = data.qfrc_bias
    mujoco.mj_step(model, data)


def _run(wall_x, path, seconds, scaling=TeleopScaling()):
    model, data = _slave_world(wall_x)
    pmodel = build_pinocchio()
    data.qpos[:] = Q0
    data.ctrl[:] = Q0
    for _ in range(500):  # let the servos settle, then tare at rest
        _servo_step(model, data)
    site = model.site("robot/ft_site").id
    rot = lambda: data.site_xmat[site].reshape(3, 3).copy()  # noqa: E731
    ft = WrenchProcessor(WrenchProcessing(tool=ToolLoad(TOOL_MASS, (0.0, 0.0, TIP_OFFSET)), filter="butterworth", cutoff_hz=50.0))
    ft.tare(load_from_mujoco(data.sensor("robot/ft_force").data, data.sensor("robot/ft_torque").data), rot())
    pos0, quat0 = flange_pose(pmodel, pmodel.createData(), Q0)
    master, hand = HapticMaster(), ScriptedHand(path)
    teleop = Teleoperation(scaling)
    teleop.engage(master.position, master.rotation, pos0, rotation_from_wxyz(quat0))
    ik = DifferentialIK(pmodel, Q0, DT)
    log = {k: [] for k in ("master", "slave", "target", "f_slave", "f_master", "tip_x")}
    tip = model.geom("tip").id
    for k in range(int(seconds / DT)):
        load = load_from_mujoco(data.sensor("robot/ft_force").data, data.sensor("robot/ft_torque").data)
        f_slave = ft.step(load, rot())
        f_master = teleop.feedback(f_slave)
        master.step(hand.wrench(k * DT, master), f_master, DT)
        target_pos, target_rot = teleop.slave_target(master.position, master.rotation)
        data.ctrl[:] = ik.command(target_pos, target_rot)
        _servo_step(model, data)
        log["master"].append(master.position.copy())
        log["slave"].append(data.site_xpos[site].copy())
        log["tip_x"].append(data.geom_xpos[tip][0] + TIP_RADIUS)
        log["target"].append(target_pos)
        log["f_slave"].append(f_slave)
        log["f_master"].append(master.feedback_applied.copy())
    return {k: np.array(v) for k, v in log.items()}, data.geom_xpos[tip][0] + TIP_RADIUS


def _ramp(distance, duration):
    def path(t):
        s = min(t / duration, 1.0)
        return np.array([distance * (3 * s**2 - 2 * s**3), 0.0, 0.0]), (1.0, 0.0, 0.0, 0.0)  # wrist held level
    return path


def test_slave_follows_the_master_in_free_space_with_unit_scaling():
    log, _ = _run(None, _ramp(0.06, 1.0), 1.6)
    master_disp = log["master"] - log["master"][0]
    slave_disp = log["slave"] - log["slave"][0]  # from where the servos hold the start pose
    assert master_disp[-1, 0] == pytest.approx(0.06, abs=0.005)  # the hand moved the master
    lag = 50  # compare over the settled last 0.3 s and allow the servo lag during the motion
    np.testing.assert_allclose(slave_disp[-300:], master_disp[-300:], atol=1e-3)
    assert np.max(np.abs(slave_disp[lag:] - master_disp[:-lag])) < 0.01
    # No contact: the master feels (almost) nothing.
    assert np.max(np.linalg.norm(log["f_master"][-300:, :3], axis=1)) < 1.0


def test_master_feels_the_wall_the_slave_touches():
    _, tip_x = _run(None, _ramp(0.0, 1.0), 0.001)  # the tool's start, to put the wall 2 cm ahead
    wall_x = tip_x + 0.02
    reach = 0.035  # the hand aims 1.5 cm beyond the wall
    log, _ = _run(wall_x, _ramp(reach, 1.0), 2.0)
    f_slave, f_master = log["f_slave"][:, :3], log["f_master"][:, :3]
    # The wall pushes back along -x on the slave...
    assert np.min(f_slave[:, 0]) < -3.0
    # ...and with unit scaling the master feels that same force every tick, up to its motor limit.
    within = np.linalg.norm(f_slave, axis=1) <= MasterDevice().max_force_n
    assert within.sum() > 1000
    np.testing.assert_allclose(f_master[within], f_slave[within], atol=1e-9)
    clipped = f_master[~within]
    np.testing.assert_allclose(np.linalg.norm(clipped, axis=1), MasterDevice().max_force_n)
    assert np.all(np.einsum("ij,ij->i", clipped, f_slave[~within]) > 0)  # same direction
    # The slave stops at the wall, and the felt force holds the master back from where the hand aims.
    assert np.max(log["tip_x"]) < wall_x + 0.005
    # (Against this stiff position-servoed slave the contact limit-cycles: judge the last second's mean.)
    held = np.mean(log["master"][-1000:, 0] - log["master"][0, 0])
    without_wall, _ = _run(None, _ramp(reach, 1.0), 2.0)
    free = np.mean(without_wall["master"][-1000:, 0] - without_wall["master"][0, 0])
    assert free == pytest.approx(reach, abs=1e-3)
    assert held < reach - 0.005


def test_scaling_maps_motion_and_force():
    teleop = Teleoperation(TeleopScaling(position_scale=2.0, force_scale=0.5,
                                         rotation_slave_master=((0, -1, 0), (1, 0, 0), (0, 0, 1))))
    teleop.engage(np.zeros(3), np.eye(3), np.array([0.4, 0.0, 0.5]), np.eye(3))
    pos, rot = teleop.slave_target(np.array([0.01, 0.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(pos, [0.4, 0.02, 0.5])  # master +x is slave +y, doubled
    np.testing.assert_allclose(teleop.feedback([0, 10.0, 0, 0, 0, 0])[:3], [5.0, 0, 0])
    with pytest.raises(ValueError, match="position_scale"):
        Teleoperation(TeleopScaling(position_scale=0.0))
