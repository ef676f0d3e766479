"""Teleoperation in simulation: a scripted hand moves the master, the slave arm (MuJoCo, the `sim`
driver with its default servo gains) follows, touches a stiff wall (a MuJoCo box), and the master
feels the wall through the slave's F/T sensor, the slave compliance and the passivity controller."""
import mujoco
import numpy as np
import pytest
from scipy import signal

from haptics import (
    DifferentialIK,
    HapticMaster,
    MasterDevice,
    ScriptedHand,
    SlaveCompliance,
    Teleoperation,
    TeleopScaling,
    ToolLoad,
    WrenchProcessing,
    WrenchProcessor,
)
from haptics.drivers import Command
from haptics.drivers.sim import SimDriver
from haptics.robot import add_arm, build_pinocchio
from haptics.robot.kinematics import flange_pose
from haptics.robot.rotations import quat_to_matrix as rotation_from_wxyz

DT = 0.001
Q0 = np.array([0.0, 1.0, 0.0, 1.9, 0.0, -1.4, 0.0])  # flange 0.58 m from the shoulder, tool forward-down
TOOL_MASS = 0.3
TIP_RADIUS = 0.02
TIP_OFFSET = 0.05  # a short stylus: the round tip 5 cm out along the approach axis
HAND = ScriptedHand(lambda t: (np.zeros(3), None))  # only for its default gains
DEVICE = MasterDevice()


def _slave_world(wall_x):
    """The arm (default servo gains) with a small round tool, and optionally a box wall whose face is
    at x = wall_x."""
    spec = mujoco.MjSpec()
    spec.option.timestep = DT
    flange = add_arm(spec, spec.worldbody)
    tool = flange.add_body(name="tool")
    tool.add_geom(name="tip", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[TIP_RADIUS, 0, 0], pos=[0, 0, TIP_OFFSET],
                  mass=TOOL_MASS)
    if wall_x is not None:
        spec.worldbody.add_geom(name="wall", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05, 0.5, 0.5],
                                pos=[wall_x + 0.05, 0, 0.5], solref=[0.01, 1.0])
    return spec.compile()


def _wall_force_on_tip(model, data) -> np.ndarray:
    """The wall's force on the tool tip (world axes) from MuJoCo's contact solver."""
    total, frame_force = np.zeros(3), np.zeros(6)
    tip = model.geom("tip").id
    for i in range(data.ncon):
        c = data.contact[i]
        if tip in (c.geom1, c.geom2):
            mujoco.mj_contactForce(model, data, i, frame_force)
            force = c.frame.reshape(3, 3).T @ frame_force[:3]  # on geom2 from geom1
            total += force if c.geom2 == tip else -force
    return total


def _run(wall_x, path, seconds, scaling=TeleopScaling(), **teleop_options):
    model = _slave_world(wall_x)
    driver = SimDriver(model)
    driver.set_joint_positions(Q0)
    for k in range(300):  # let the servos settle, then tare at rest
        driver.send(Command.joint_position(Q0))
        driver.advance_to((k + 1) * DT)
    state = driver.read()
    ft = WrenchProcessor(WrenchProcessing(tool=ToolLoad(TOOL_MASS, (0.0, 0.0, TIP_OFFSET)), filter="butterworth",
                                          cutoff_hz=50.0))
    ft.tare(state.wrench_sensor, rotation_from_wxyz(state.flange_quat))
    pmodel = build_pinocchio()
    pos0, quat0 = flange_pose(pmodel, pmodel.createData(), Q0)
    master, hand = HapticMaster(), ScriptedHand(path)
    teleop = Teleoperation(scaling, dt=DT, feedback_limits=(DEVICE.max_force_n, DEVICE.max_torque_nm),
                           **teleop_options)
    teleop.engage(master.position, master.rotation, pos0, rotation_from_wxyz(quat0))
    ik = DifferentialIK(pmodel, Q0, DT)
    keys = ("master", "master_v", "slave", "target", "mapped", "f_slave", "f_master", "hand", "alpha", "wall", "tip_x")
    log = {k: [] for k in keys}
    start, tip = driver.time, model.geom("tip").id
    kinetic, full_inertia = [], np.zeros((model.nv, model.nv))
    for k in range(int(seconds / DT)):
        state = driver.read()
        f_slave = ft.step(state.wrench_sensor, rotation_from_wxyz(state.flange_quat))
        log["master_v"].append(master.velocity.copy())
        out = teleop.step(master.position, master.rotation, master.velocity, f_slave)
        log["hand"].append(hand.wrench(k * DT, master))
        master.step(log["hand"][-1], out.feedback_wrench, DT)
        target_pos, target_rot = teleop.slave_target(master.position, master.rotation)
        driver.send(Command.joint_position(ik.command(target_pos, target_rot)))
        driver.advance_to(start + (k + 1) * DT)
        log["master"].append(master.position.copy())
        log["slave"].append(state.flange_pos)
        log["target"].append(target_pos)
        log["mapped"].append(target_pos - teleop.offset[:3])
        log["f_slave"].append(f_slave)
        log["f_master"].append(master.feedback_applied.copy())
        log["alpha"].append(out.passivity_damping)
        log["wall"].append(_wall_force_on_tip(model, driver.data) if wall_x is not None else np.zeros(3))
        log["tip_x"].append(driver.data.geom_xpos[tip][0] + TIP_RADIUS)
        mujoco.mj_fullM(model, driver.data, full_inertia)
        kinetic.append(0.5 * driver.data.qvel @ full_inertia @ driver.data.qvel)
    log = {k: np.array(v) for k, v in log.items()}
    log["energy"] = teleop.observer.energy
    log["slave_kinetic"] = np.array(kinetic)
    log["min_energy"] = teleop.observer.min_energy
    return log, driver.data.geom_xpos[tip][0] + TIP_RADIUS


def _ramp(distance, duration, axis=0):
    def path(t):
        s = min(t / duration, 1.0)
        position = np.zeros(3)
        position[axis] = distance * (3 * s**2 - 2 * s**3)
        return position, (1.0, 0.0, 0.0, 0.0)  # wrist held level
    return path


@pytest.fixture(scope="module")
def wall_x():
    _, tip_x = _run(None, _ramp(0.0, 1.0), 0.001)  # the tool's start, to put the wall 2 cm ahead
    return tip_x + 0.02


REACH = 0.035  # the hand aims 1.5 cm beyond the wall


@pytest.fixture(scope="module")
def at_wall(wall_x):
    log, _ = _run(wall_x, _ramp(REACH, 1.0), 3.0)
    return log


def test_slave_follows_the_master_in_free_space_with_unit_scaling():
    log, _ = _run(None, _ramp(0.06, 1.0), 1.6)
    master_disp = log["master"] - log["master"][0]
    slave_disp = log["slave"] - log["slave"][0]  # from where the servos hold the start pose
    assert master_disp[-1, 0] == pytest.approx(0.06, abs=0.005)  # the hand moved the master
    lag = 50  # compare over the settled last 0.3 s and allow the servo lag during the motion
    np.testing.assert_allclose(slave_disp[-300:], master_disp[-300:], atol=1e-3)
    assert np.max(np.abs(slave_disp[lag:] - master_disp[:-lag])) < 0.01
    # No contact: the master feels (almost) nothing, and the compliance barely moves the target.
    assert np.max(np.linalg.norm(log["f_master"][-300:, :3], axis=1)) < 1.0
    assert np.max(np.linalg.norm(log["target"] - log["mapped"], axis=1)) < 1e-3


def test_position_scale_and_axis_mapping_in_free_space():
    scaling = TeleopScaling(position_scale=2.0, rotation_slave_master=((0, -1, 0), (1, 0, 0), (0, 0, 1)))
    log, _ = _run(None, _ramp(-0.02, 0.8, axis=1), 1.4, scaling=scaling)  # master -y is slave +x
    master_disp = log["master"][-300:] - log["master"][0]
    slave_disp = log["slave"][-300:] - log["slave"][0]
    assert master_disp[-1, 1] == pytest.approx(-0.02, abs=0.002)
    expected = 2.0 * (np.array(scaling.rotation_slave_master, float) @ master_disp.T).T
    np.testing.assert_allclose(slave_disp, expected, atol=1e-3)
    assert slave_disp[-1, 0] == pytest.approx(-2.0 * master_disp[-1, 1], rel=0.03)


def test_contact_settles_at_a_stiff_wall(wall_x, at_wall):
    log = at_wall
    f_slave, wall = log["f_slave"][:, :3], log["wall"]
    # The wall pushes back along -x on the slave, as MuJoCo's contact solver says it does.
    assert np.min(f_slave[:, 0]) < -3.0
    settled = slice(-1000, None)  # the last second, after a 2 s transient
    np.testing.assert_allclose(f_slave[settled], wall[settled], atol=0.2)
    # No limit cycle: the master rests (oscillation well under 1 mm) and the contact force is steady.
    assert np.ptp(log["master"][settled, 0]) < 1e-3
    assert np.max(np.ptp(log["master"][settled], axis=0)) < 1e-3
    assert np.ptp(wall[settled, 0]) < 0.2
    assert np.all(wall[settled, 0] < -1.0)  # in contact throughout, never bouncing off
    # The slave stops at the wall, and the felt force holds the master back from where the hand aims.
    assert np.max(log["tip_x"]) < wall_x + 0.005
    assert np.mean(log["master"][settled, 0] - log["master"][0, 0]) < REACH - 0.005


def test_master_feels_the_contact_force_at_equilibrium(at_wall):
    log = at_wall
    settled = slice(-500, None)
    contact = log["wall"][settled].mean(axis=0)  # MuJoCo's wall force on the tip
    # The hand's force on the master, from the spring-damper law of the scripted hand, balances the
    # felt force, which is the contact force (unit force scale).
    hand_x = HAND.k * (REACH - log["master"][settled, 0]) - HAND.b * log["master_v"][settled, 0]
    assert np.mean(hand_x) == pytest.approx(-contact[0], rel=0.03)
    np.testing.assert_allclose(log["f_master"][settled, :3].mean(axis=0), contact, atol=0.1)
    np.testing.assert_allclose(log["f_master"][settled, :3] + log["hand"][settled, :3], 0.0, atol=0.2)
    # Never beyond the device's motor limit.
    assert np.max(np.linalg.norm(log["f_master"][:, :3], axis=1)) <= DEVICE.max_force_n + 1e-9


def test_force_scale_is_felt_at_equilibrium(wall_x):
    log, _ = _run(wall_x, _ramp(REACH, 1.0), 3.0, scaling=TeleopScaling(force_scale=0.5))
    settled = slice(-500, None)
    contact = log["wall"][settled].mean(axis=0)
    assert np.ptp(log["master"][settled, 0]) < 1e-3
    np.testing.assert_allclose(log["f_master"][settled, :3].mean(axis=0), 0.5 * contact, atol=0.1)
    hand_x = HAND.k * (REACH - log["master"][settled, 0])
    assert np.mean(hand_x) == pytest.approx(-0.5 * contact[0], rel=0.03)


def test_feedback_is_the_contact_force_through_the_compliance(at_wall):
    """Every tick, the felt force is the measured contact force filtered by K/(M s^2 + B s + K) of
    the slave compliance (scipy's zero-order-hold solution), plus the passivity controller's damper."""
    log = at_wall
    c = SlaveCompliance()
    m, b, k = c.mass[0], c.damping[0], c.stiffness[0]
    t = np.arange(len(log["f_slave"])) * DT
    _, expected, _ = signal.lsim(([k], [m, b, k]), log["f_slave"][:, 0], t, interp=False)
    damper = -log["alpha"] * log["master_v"][:, 0]
    np.testing.assert_allclose(log["f_master"][:, 0] - damper, expected, atol=1e-6)
    # The same force is the compliance's spring: K times the target's displacement from the master.
    np.testing.assert_allclose(log["f_master"][:, 0] - damper, k * (log["target"] - log["mapped"])[:, 0], atol=1e-9)
    # The passivity controller damps the impact transient; once settled its damper adds next to nothing.
    assert np.max(np.abs(damper)) > 0.1
    assert np.max(np.abs(damper[-1000:])) < 0.05


def test_feedback_port_is_passive(at_wall):
    log = at_wall
    # The hand's energy into the teleoperator through the master's feedback port, summed here from
    # the applied feedback and the master's velocity (as the Hannaford-Ryu observer samples them).
    power = -np.einsum("ij,ij->i", log["f_master"], log["master_v"])
    energy = np.cumsum(power) * DT
    assert energy[-1] == pytest.approx(log["energy"], abs=1e-9)
    # It may dip only by a sliver of the kinetic energy the slave arm brings into the impact (the
    # passivity controller's damper is capped), and by under a millijoule.
    assert log["slave_kinetic"].max() > 0.01
    assert np.min(energy) > -min(1e-3, 0.02 * log["slave_kinetic"].max())
    assert log["min_energy"] > -1e-3
    # The work the feedback did on the master as it actually moved (not the observer's sampling):
    # the teleoperator never gives back more than it took.
    work = -np.cumsum(np.einsum("ij,ij->i", log["f_master"][1:, :3], np.diff(log["master"], axis=0)))
    assert np.min(work) > -1e-4


def test_without_compliance_the_stiff_slave_limit_cycles(wall_x):
    """The problem the compliance solves (so the settling test above can fail)."""
    log, _ = _run(wall_x, _ramp(REACH, 1.0), 2.0, compliance=None, passivity=None)
    assert np.ptp(log["master"][-1000:, 0]) > 5e-3


def test_each_layer_alone_is_not_enough(wall_x):
    """Compliance without the passivity controller still oscillates; the passivity controller
    without compliance calms the master but leaves the slave chattering on the wall."""
    log, _ = _run(wall_x, _ramp(REACH, 1.0), 3.0, passivity=None)
    assert np.ptp(log["master"][-1000:, 0]) > 1e-3
    log, _ = _run(wall_x, _ramp(REACH, 1.0), 3.0, compliance=None)
    assert np.ptp(log["wall"][-1000:, 0]) > 1.0


def test_scaling_maps_motion_and_force():
    teleop = Teleoperation(TeleopScaling(position_scale=2.0, force_scale=0.5,
                                         rotation_slave_master=((0, -1, 0), (1, 0, 0), (0, 0, 1))))
    teleop.engage(np.zeros(3), np.eye(3), np.array([0.4, 0.0, 0.5]), np.eye(3))
    pos, rot = teleop.slave_target(np.array([0.01, 0.0, 0.0]), np.eye(3))
    np.testing.assert_allclose(pos, [0.4, 0.02, 0.5])  # master +x is slave +y, doubled
    np.testing.assert_allclose(teleop.feedback([0, 10.0, 0, 0, 0, 0])[:3], [5.0, 0, 0])
    with pytest.raises(ValueError, match="position_scale"):
        Teleoperation(TeleopScaling(position_scale=0.0))
    with pytest.raises(ValueError, match="compliance.stiffness"):
        Teleoperation(compliance=SlaveCompliance(stiffness=(0.0,) * 6))
