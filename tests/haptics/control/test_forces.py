"""F/T processing: tare, tool gravity compensation against MuJoCo, filters against scipy,
deadband, saturation, NaN handling."""
import mujoco
import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

from haptics import (
    ButterworthLowPass,
    FirstOrderLowPass,
    SensorFault,
    ToolLoad,
    WrenchProcessing,
    WrenchProcessor,
    load_from_mujoco,
)
from haptics.forces import sensor_rotation
from haptics.robot import SIA5, add_arm, build_pinocchio

TOOL_MASS, TOOL_COM = 1.2, np.array([0.01, -0.02, 0.09])


def _arm_with_tool():
    spec = mujoco.MjSpec()
    flange = add_arm(spec, spec.worldbody)
    tool = flange.add_body(name="tool")
    tool.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.03, 0, 0], pos=list(TOOL_COM), mass=TOOL_MASS,
                  contype=0, conaffinity=0)
    model = spec.compile()
    return model, mujoco.MjData(model), model.body("tool").id


def _static_load(model, data, q, tool_body, external_world=np.zeros(3)):
    """MuJoCo's sensor load with the arm held still at q and a force applied at the tool's origin."""
    data.qpos[:] = q
    data.qvel[:] = 0.0
    data.qacc[:] = 0.0
    data.xfrc_applied[:] = 0.0
    mujoco.mj_kinematics(model, data)
    data.xfrc_applied[tool_body, :3] = external_world
    # xfrc_applied acts at the body's centre of mass: add the torque that moves it to the flange.
    lever = data.xipos[tool_body] - data.xpos[tool_body]
    data.xfrc_applied[tool_body, 3:] = -np.cross(lever, external_world)
    mujoco.mj_inverse(model, data)
    return load_from_mujoco(data.sensor("robot/ft_force").data, data.sensor("robot/ft_torque").data)


def test_gravity_compensation_cancels_the_tool_in_every_pose_and_recovers_an_external_force():
    model, data, tool = _arm_with_tool()
    pmodel = build_pinocchio()
    pdata = pmodel.createData()
    proc = WrenchProcessor(WrenchProcessing(tool=ToolLoad(TOOL_MASS, tuple(TOOL_COM)), filter="none",
                                            gravity_base=tuple(model.opt.gravity)))
    rng = np.random.default_rng(0)
    q0 = rng.uniform(SIA5.lower, SIA5.upper)
    offset = np.array([1.5, -2.0, 0.7, 0.05, -0.02, 0.01])  # sensor bias
    proc.tare(_static_load(model, data, q0, tool) + offset, sensor_rotation(pmodel, pdata, q0))
    np.testing.assert_allclose(proc.bias, offset, atol=1e-9)
    for q in rng.uniform(SIA5.lower, SIA5.upper, size=(10, 7)):
        push = rng.normal(scale=10.0, size=3)
        raw = _static_load(model, data, q, tool, push) + offset
        wrench = proc.step(raw, sensor_rotation(pmodel, pdata, q))
        np.testing.assert_allclose(wrench[:3], push, atol=1e-9)
        np.testing.assert_allclose(wrench[3:], 0.0, atol=1e-9)  # pushed at the sensor origin


def test_changing_the_tool_and_retaring():
    proc = WrenchProcessor(WrenchProcessing(filter="none"))
    rot = Rotation.from_euler("xyz", [0.3, -0.5, 1.0]).as_matrix()
    new_tool = ToolLoad(2.0, (0.0, 0.0, 0.1))
    weight = new_tool.wrench_sensor(rot, np.array([0, 0, -9.81]))
    proc.set_tool(new_tool, raw_load=weight, rotation_base_sensor=rot)
    np.testing.assert_allclose(proc.bias, 0.0, atol=1e-12)
    np.testing.assert_allclose(proc.step(weight, rot), 0.0, atol=1e-12)
    # Seen from the base, the weight of a 2 kg tool points down: 19.62 N along -z.
    np.testing.assert_allclose(rot @ weight[:3], [0, 0, -19.62], atol=1e-12)


def test_butterworth_per_sample_equals_scipy_sosfilt():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, 6)) + 3.0
    filt = ButterworthLowPass(25.0, 0.001, order=4)
    got = np.array([filt.step(row) for row in x])
    zi = signal.sosfilt_zi(filt.sos)[:, :, None] * x[0][None, None, :]
    expected, _ = signal.sosfilt(filt.sos, x, axis=0, zi=zi)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_first_order_low_pass_equals_the_continuous_response_to_a_held_step():
    filt = FirstOrderLowPass(10.0, 0.001)
    filt.step(np.zeros(6))
    got = np.array([filt.step(np.ones(6))[0] for _ in range(300)])
    t = np.arange(1, 301) * 0.001
    np.testing.assert_allclose(got, 1 - np.exp(-2 * np.pi * 10.0 * t), rtol=1e-12)


def test_deadband_and_saturation():
    proc = WrenchProcessor(WrenchProcessing(filter="none", deadband_n=1.0, deadband_nm=0.1,
                                            saturation_n=50.0, saturation_nm=5.0))
    eye = np.eye(3)
    np.testing.assert_array_equal(proc.step([0.5, 0.5, 0, 0.05, 0, 0], eye), 0.0)
    out = proc.step([3.0, 4.0, 0, 0, 0, 0], eye)  # |f| = 5 -> 4 along the same direction
    np.testing.assert_allclose(out[:3], [2.4, 3.2, 0.0])
    assert not proc.saturated
    out = proc.step([300.0, 400.0, 0, 0, 0, 30.0], eye)
    assert proc.saturated
    assert np.linalg.norm(out[:3]) == pytest.approx(49.0)  # clipped to 50, then the deadband
    assert out[5] == pytest.approx(4.9)


def test_nan_raises_or_flags():
    raising = WrenchProcessor(WrenchProcessing(filter="none"))
    with pytest.raises(SensorFault, match="NaN"):
        raising.step([np.nan, 0, 0, 0, 0, 0], np.eye(3))
    flagging = WrenchProcessor(WrenchProcessing(on_nan="flag"))
    np.testing.assert_array_equal(flagging.step([0, np.inf, 0, 0, 0, 0], np.eye(3)), 0.0)
    assert flagging.fault_count == 1 and flagging.last_fault == "nan"
    assert flagging.faulted  # the zero is not a measurement: the loop reads this and trips safety
    out = flagging.step(np.ones(6), np.eye(3))
    assert np.isfinite(out).all()
    assert not flagging.faulted and flagging.fault_count == 1
    flagging.step([np.nan] * 6, np.eye(3))
    flagging.reset()
    assert not flagging.faulted and flagging.fault_count == 0


@pytest.mark.parametrize(
    "settings, field",
    [
        ({"filter": "kalman"}, "filter"),
        ({"cutoff_hz": 600.0}, "cutoff_hz"),
        ({"deadband_n": -1.0}, "deadband_n"),
        ({"on_nan": "ignore"}, "on_nan"),
        ({"tool": ToolLoad(-1.0)}, "tool.mass_kg"),
        ({"tool": ToolLoad(1.0, (0.0, 0.1))}, "tool.com_sensor_m"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"saturation_n": 0.0}, "saturation_n"),
        ({"filter_order": 9}, "order"),
    ],
)
def test_bad_settings_name_the_field(settings, field):
    with pytest.raises(ValueError, match=field):
        WrenchProcessor(WrenchProcessing(**settings))


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((6, 1)), np.zeros(7), 1.0])
def test_a_sample_of_the_wrong_shape_names_the_field(bad):
    proc = WrenchProcessor()
    with pytest.raises(ValueError, match="raw_load: must be 6 numbers"):
        proc.step(bad, np.eye(3))
    with pytest.raises(ValueError, match="raw_load"):
        proc.tare(bad, np.eye(3))
    with pytest.raises(ValueError, match="rotation_base_sensor"):
        proc.tare(np.zeros(6), np.diag([1.0, 1.0, 2.0]))
