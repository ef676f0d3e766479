"""The haptic chain on the scheduler: command rate, safety last before the driver, position output,
and a grasped drawer rendered through the arm."""
import numpy as np
import pytest

from haptics.admittance import Admittance
from haptics.contact import ContactRenderer, Coupling, PrismaticObject, Tool
from haptics.forces import ToolLoad, WrenchProcessing, WrenchProcessor
from haptics.loop import HapticLoop
from haptics.robot import SIA5
from haptics.safety import SafetyLimits, SafetyMonitor

from .conftest import HANDLE, arm_with_handle


class Recording:
    """Wraps a driver and keeps every command it is sent, with the time."""

    def __init__(self, driver):
        self.inner, self.sent = driver, []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def send(self, command):
        self.sent.append((self.inner.time, command))
        self.inner.send(command)


def make_loop(driver, admittance, renderer=None, command_rate_hz=1000.0, on_nan="raise", **limits):
    safety = SafetyMonitor(SafetyLimits.for_arm(SIA5, ramp_time_s=0.0, **limits))
    processor = WrenchProcessor(WrenchProcessing(tool=ToolLoad(0.3, HANDLE), on_nan=on_nan))
    loop = HapticLoop(driver, admittance, safety, renderer, processor, command_rate_hz=command_rate_hz)
    safety.enable(0.0)
    return loop


@pytest.mark.parametrize("rate", [125.0, 500.0])
def test_commands_go_out_at_the_command_rate_through_safety(rate):
    driver = Recording(arm_with_handle())
    driver.set_patient_wrench([3.0, 0, 0, 0, 0, 0])
    loop = make_loop(driver, Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0]), command_rate_hz=rate,
                     max_command_rate_hz=rate)
    loop.run(0.4)
    times = [t for t, _ in driver.sent]
    assert len(times) == 0.4 * rate
    assert np.allclose(np.diff(times), 1.0 / rate)
    assert loop.safety.tripped is None
    # Free motion under a 3 N push: the admittance's steady velocity F/B = 0.1 m/s.
    assert loop.state.flange_twist[0] == pytest.approx(3.0 / 30.0, rel=0.1)


def test_a_push_above_the_force_limit_stops_and_holds_the_arm():
    driver = Recording(arm_with_handle())
    loop = make_loop(driver, Admittance(1.0, 300.0, axes=[1, 1, 1, 0, 0, 0]))
    driver.set_patient_wrench([20.0, 0, 0, 0, 0, 0])
    loop.run(0.3)
    assert loop.safety.tripped is None
    driver.set_patient_wrench([150.0, 0, 0, 0, 0, 0])
    loop.run(0.3)
    assert loop.safety.tripped == "force"
    assert driver.sent[-1][1].mode == "hold"
    assert np.linalg.norm(loop.state.flange_twist[:3]) < 0.01  # held against the push


def test_position_output_admittance_is_differenced_into_a_velocity():
    driver = arm_with_handle()
    driver.set_patient_wrench([2.0, 0, 0, 0, 0, 0])
    k = 100.0  # a spring so the displacement settles at F/k = 20 mm
    loop = make_loop(driver, Admittance(0.0, 20.0, stiffness=k, output="position", axes=[1, 1, 1, 0, 0, 0]))
    start = driver.read().flange_pos.copy()
    loop.run(1.5)
    assert driver.read().flange_pos[0] - start[0] == pytest.approx(2.0 / k, rel=0.05)


def test_pulling_a_drawer_through_the_arm_feels_its_spring():
    driver = arm_with_handle()
    start = driver.read()
    tool = Tool(offset_m=HANDLE)
    handle_pos = ContactRenderer([], 0.001, 30.0, tool).tool_point(start.flange_pos, start.flange_quat, np.zeros(6)).position
    drawer = PrismaticObject.drawer(handle_pos, (-1, 0, 0), mass_kg=1.0, spring_n_per_m=50.0, friction_n=1.0,
                                    coupling=Coupling(1000.0, 10.0))
    renderer = ContactRenderer([drawer], 0.001, 30.0, tool)
    loop = make_loop(driver, Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0]), renderer)
    driver.set_patient_wrench([-4.0, 0, 0, 0, 0, 0])  # the hand pulls the drawer open with 4 N
    loop.run(3.0)
    opened = drawer.dynamics.s
    # Static balance: hand = spring +- friction (4 N = 50 N/m * s +- 1 N).
    assert 3.0 / 50.0 - 1e-3 <= opened <= 5.0 / 50.0 + 1e-3
    assert abs(loop.state.flange_twist[0]) < 2e-3


class Faulty(Recording):
    """A recording driver whose samples can be corrupted or frozen from a given time on."""

    def __init__(self, driver):
        super().__init__(driver)
        self.corrupt = None  # RobotState -> RobotState, while set

    def read(self):
        state = self.inner.read()
        if self.corrupt is not None:
            state = self.corrupt(state)
        return state


def _with_wrench(value):
    import dataclasses

    return lambda state: dataclasses.replace(state, wrench_sensor=np.asarray(value, dtype=float))


@pytest.mark.parametrize("bad_wrench", [
    [np.nan, 0, 0, 0, 0, 0],
    [0, 0, 0, np.inf, 0, 0],
    [1.0, 2.0, 3.0],  # a sample of the wrong shape
])
def test_a_bad_sensor_sample_stops_and_holds_and_the_loop_recovers_after_reset(bad_wrench):
    driver = Faulty(arm_with_handle())
    driver.set_patient_wrench([3.0, 0, 0, 0, 0, 0])
    admittance = Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0])
    loop = make_loop(driver, admittance)
    loop.run(0.2)
    assert driver.sent[-1][1].mode == "cartesian_velocity" and loop.safety.tripped is None
    driver.corrupt = _with_wrench(bad_wrench)
    loop.run(0.01)
    driver.corrupt = None
    assert loop.safety.tripped == "nan"
    assert all(c.mode == "hold" for _, c in driver.sent[-9:])
    assert np.all(np.isfinite(loop.velocity_command)) and np.all(np.isfinite(admittance.step(np.zeros(6))))
    loop.run(0.3)  # good samples again, but the trip is latched: still holding
    assert driver.sent[-1][1].mode == "hold"
    assert np.linalg.norm(loop.state.flange_twist[:3]) < 0.01
    loop.safety.reset()
    loop.safety.enable(loop.scheduler.time)
    loop.run(0.5)
    assert loop.safety.tripped is None and driver.sent[-1][1].mode == "cartesian_velocity"
    assert loop.state.flange_twist[0] == pytest.approx(3.0 / 30.0, rel=0.1)  # moving under the push again


@pytest.mark.parametrize("on_nan", ["raise", "flag"])
@pytest.mark.parametrize("command_rate_hz", [1000.0, 125.0])
def test_one_nan_sample_in_either_mode_trips_and_holds_until_an_explicit_reset(on_nan, command_rate_hz):
    """One NaN sample, on a haptic tick between command ticks at 125 Hz (the next samples are good
    again before safety runs): the fault still reaches safety, which latches."""
    driver = Faulty(arm_with_handle())
    driver.set_patient_wrench([3.0, 0, 0, 0, 0, 0])
    loop = make_loop(driver, Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0]), command_rate_hz=command_rate_hz,
                     on_nan=on_nan, max_command_rate_hz=command_rate_hz)
    loop.run(0.2)
    loop.scheduler.step()  # a command tick: the next one is 1 ms (or 8 ms at 125 Hz) later
    assert loop.safety.tripped is None and driver.sent[-1][1].mode == "cartesian_velocity"
    driver.corrupt = _with_wrench([0, 0, np.nan, 0, 0, 0])
    nan_time = loop.scheduler.step()
    driver.corrupt = None
    assert loop.wrench_processor.fault_count == 1 and np.all(np.isnan(loop.hand_wrench))
    loop.run(0.05)
    assert loop.safety.tripped == "nan" and loop.safety.status.trips["nan"] == 1
    assert loop.safety.status.trip_time == pytest.approx(nan_time - 0.001 + 1.0 / command_rate_hz)  # next command
    assert all(c.mode == "hold" for t, c in driver.sent if t >= loop.safety.status.trip_time)
    assert np.isfinite(loop.hand_observer.energy)
    with pytest.raises(RuntimeError, match="reset"):
        loop.safety.enable(loop.scheduler.time)  # a latched trip cannot be re-enabled away
    loop.run(0.3)
    assert loop.safety.tripped == "nan" and all(c.mode == "hold" for _, c in driver.sent[-30:])
    assert np.linalg.norm(loop.state.flange_twist[:3]) < 0.01
    loop.safety.reset()
    loop.safety.enable(loop.scheduler.time)
    loop.run(0.5)
    assert loop.safety.tripped is None and driver.sent[-1][1].mode == "cartesian_velocity"
    assert loop.state.flange_twist[0] == pytest.approx(3.0 / 30.0, rel=0.1)


def test_a_sensor_that_stops_updating_trips_the_watchdog_on_the_third_missed_tick():
    import dataclasses

    driver = Faulty(arm_with_handle())
    driver.set_patient_wrench([3.0, 0, 0, 0, 0, 0])
    loop = make_loop(driver, Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0]))
    loop.run(0.1)
    frozen = driver.inner.read()
    driver.corrupt = lambda state: dataclasses.replace(state, stamp=frozen.stamp)
    n_before = len(driver.sent)
    loop.run(0.01)
    modes = [c.mode for _, c in driver.sent[n_before:]]
    # The monitor saw stamp `frozen.stamp` on the last tick already: two repeats pass, the third stops the arm.
    assert modes[:2] == ["cartesian_velocity"] * 2 and set(modes[2:]) == {"hold"}
    assert loop.safety.tripped == "stale_sensor"


def test_two_runs_of_the_whole_chain_on_simulated_time_are_identical():
    def trace():
        driver = Recording(arm_with_handle())
        driver.set_patient_wrench([4.0, -2.0, 1.0, 0, 0, 0])
        loop = make_loop(driver, Admittance(1.0, 30.0, axes=[1, 1, 1, 0, 0, 0]), command_rate_hz=250.0,
                         max_command_rate_hz=250.0)
        loop.run(0.3)
        return [(t, c.mode, c.values.tobytes()) for t, c in driver.sent], loop.state.q.tobytes()

    first = trace()
    assert len(first[0]) == 75 and first == trace()


@pytest.mark.parametrize("rate", [100.0, 1500.0])
def test_a_command_rate_outside_125_hz_to_the_haptic_rate_is_refused(rate):
    with pytest.raises(ValueError, match="command_rate_hz"):
        HapticLoop(arm_with_handle(), Admittance(1.0, 30.0), SafetyMonitor(), command_rate_hz=rate)
