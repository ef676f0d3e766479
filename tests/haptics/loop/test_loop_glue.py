"""The haptic loop's glue between the parts: the sensor rotation from the flange quaternion, the
finiteness checks, hand + contact, the velocity command's Command; against scipy / numpy spelled
out here and against the checked paths."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from haptics.admittance import Admittance
from haptics.drivers.base import Command
from haptics.forces import ToolLoad, WrenchProcessing, WrenchProcessor
from haptics.loop import HapticLoop
from haptics.robot import SIA5
from haptics.robot.rotations import rotation_rows
from haptics.safety import SafetyLimits, SafetyMonitor

from .conftest import HANDLE, arm_with_handle


def make_loop(driver, admittance, renderer=None):
    safety = SafetyMonitor(SafetyLimits.for_arm(SIA5, ramp_time_s=0.0))
    processor = WrenchProcessor(WrenchProcessing(tool=ToolLoad(0.3, HANDLE)))
    loop = HapticLoop(driver, admittance, safety, renderer, processor)
    safety.enable(0.0)
    return loop


def test_the_sensor_rotation_equals_scipys_and_rotation_rows_bit_for_bit():
    loop = make_loop(arm_with_handle(), Admittance(1.0, 30.0))
    rng = np.random.default_rng(0)
    for seed in range(200):
        quat = Rotation.random(random_state=seed).as_quat()[[3, 0, 1, 2]] * rng.uniform(0.2, 5.0)
        got = loop._rotation(quat)
        np.testing.assert_allclose(got, Rotation.from_quat(quat[[1, 2, 3, 0]]).as_matrix(), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(got, np.array(rotation_rows(quat)))
    assert np.all(np.isnan(loop._rotation([np.nan, 0.0, 0.0, 1.0])))  # unchecked: a NaN reaches safety
    with pytest.raises(ZeroDivisionError):
        loop._rotation(np.zeros(4))
    with pytest.raises(ValueError):
        loop._rotation(np.ones(3))


class StubRenderer:
    """Renders a set contact wrench; the tool's velocity is zero."""

    def __init__(self):
        self.contact = np.zeros(6)
        self.tool_state = type("ToolState", (), {"velocity": np.zeros(3)})()

    def render(self, pos, quat, twist):
        return self.contact.copy()


def test_a_nan_contact_wrench_is_never_integrated_and_the_admittance_rests():
    driver, renderer = arm_with_handle(), StubRenderer()
    driver.set_patient_wrench([3.0, 0, 0, 0, 0, 0])
    admittance = Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0])
    loop = make_loop(driver, admittance, renderer)
    loop.run(0.1)
    assert loop.velocity_command[0] > 0.01
    renderer.contact = np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0])
    loop.scheduler.step()
    assert np.all(loop.velocity_command == 0) and np.all(admittance._xw == 0) and not loop.sensor_fault
    assert np.all(np.isfinite(loop.hand_wrench))
    renderer.contact = np.array([-1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    loop.scheduler.step()
    hand = loop.hand_wrench
    expected = Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0]).step(hand + renderer.contact)  # from rest
    np.testing.assert_allclose(loop.velocity_command, expected, rtol=1e-12, atol=1e-15)
    assert np.array_equal(loop.contact_wrench, renderer.contact)


def test_the_public_vectors_are_new_arrays_every_tick():
    driver, renderer = arm_with_handle(), StubRenderer()
    driver.set_patient_wrench([3.0, 0, 0, 0, 0, 0])
    loop = make_loop(driver, Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0]), renderer)
    loop.run(0.05)
    kept = [loop.hand_wrench, loop.contact_wrench, loop.velocity_command, loop.sent.values]
    copies = [a.copy() for a in kept]
    loop.run(0.05)
    for before, copy, now in zip(kept, copies, [loop.hand_wrench, loop.contact_wrench, loop.velocity_command,
                                                loop.sent.values]):
        assert now is not before and np.array_equal(before, copy)
    assert not np.array_equal(kept[2], loop.velocity_command)  # it did move on


def test_the_loops_command_equals_the_checked_one_and_outside_values_are_still_checked():
    v = np.array([0.1, -0.2, 0.3, 0.0, 0.01, -0.02])
    trusted, checked = Command._trusted("cartesian_velocity", v), Command.cartesian_velocity(v)
    assert trusted.mode == checked.mode and np.array_equal(trusted.values, checked.values)
    assert trusted.values.dtype == np.float64 and np.shares_memory(trusted.values, v)
    hold = Command.hold()
    assert hold.mode == "hold" and hold.values.shape == (0,) and hold.values.dtype == np.float64
    with pytest.raises(ValueError, match="cartesian_velocity needs 6 numbers, got 5"):
        Command.cartesian_velocity(np.zeros(5))
    with pytest.raises(ValueError, match="command.mode"):
        Command("fly", np.zeros(6))

    class FiveAxes:  # an admittance of the wrong size: its command is refused as before
        output = "velocity"

        def step(self, wrench):
            return np.zeros(5)

    safety = SafetyMonitor(SafetyLimits(ramp_time_s=0.0))
    loop = HapticLoop(arm_with_handle(), FiveAxes(), safety)
    safety.enable(0.0)
    with pytest.raises(ValueError, match="cartesian_velocity needs 6 numbers, got 5"):
        loop.run(0.002)
