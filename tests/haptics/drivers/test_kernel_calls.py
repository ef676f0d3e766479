"""`haptics._kernel_calls`: the array tables and the compiled entry points the 1 kHz path calls.

The reference is the same kernel called through numba's dispatcher with the arrays themselves:
the sim driver's physics step and sample on tables must give those numbers bit for bit, and
write into the same arrays. With numba disabled the tables are numpy views of the same memory."""
import mujoco
import numpy as np
import pytest
from numba import njit

from haptics._kernel_calls import ArrayTable, entry, f8_1, f8_2, i8_1, i8_2
from haptics.drivers import _sim_kernels as kernels
from haptics.drivers.base import Command
from haptics.drivers.sim_limits import LimitAvoidingSimDriver

@njit
def _scale_all(t, factor):
    """Each table array times factor, in place; returns the sum of what it read."""
    total = 0.0
    a, b, c, d = f8_1(t, 0), f8_2(t, 1), i8_1(t, 2), i8_2(t, 3)
    for i in range(a.shape[0]):
        total += a[i]
        a[i] *= factor
    for i in range(b.shape[0]):
        for j in range(b.shape[1]):
            total += b[i, j]
            b[i, j] *= factor
    for i in range(c.shape[0]):
        total += c[i]
        c[i] *= 2
    for i in range(d.shape[0]):
        for j in range(d.shape[1]):
            total += d[i, j]
            d[i, j] *= 2
    return total


def test_a_kernel_reads_and_writes_the_tables_arrays_in_place_with_their_shapes():
    a, b = np.arange(5.0), np.arange(12.0).reshape(3, 4)
    c, d = np.arange(4, dtype=np.int64), np.arange(6, dtype=np.int64).reshape(2, 3)
    expected = a.sum() + b.sum() + c.sum() + d.sum()
    before = [x.copy() for x in (a, b, c, d)]
    table = ArrayTable((a, b, c, d))
    assert _scale_all(table.addresses, 3.0) == expected
    np.testing.assert_array_equal(a, before[0] * 3.0)
    np.testing.assert_array_equal(b, before[1] * 3.0)
    np.testing.assert_array_equal(c, before[2] * 2)
    np.testing.assert_array_equal(d, before[3] * 2)


@pytest.mark.parametrize("bad, what", [
    (np.zeros(6)[::2], "argument 1 must be a C-contiguous"),
    (np.zeros((3, 3)).T, "argument 1 must be a C-contiguous"),
    (np.zeros(3, np.float32), "float32 (3,)"),
    (np.zeros((2, 2, 2)), "(2, 2, 2)"),
    ([0.0, 1.0], "list"),
])
def test_a_table_refuses_an_array_a_kernel_could_not_read_naming_which(bad, what):
    with pytest.raises(ValueError) as err:
        ArrayTable((np.zeros(3), bad))
    assert what in str(err.value)


def test_the_sim_drivers_step_and_sample_on_tables_are_the_kernels_on_the_arrays_bit_for_bit(scene):
    """Two drivers from one start: one steps through the tables (as the driver does), the other's
    state is stepped by the array-argument kernels on the same arrays; every command mode."""
    on_tables, on_arrays = (LimitAvoidingSimDriver(scene, handle_site="handle") for _ in range(2))
    h = scene.opt.timestep
    rng = np.random.default_rng(3)
    start = on_tables.read()
    commands = [Command.joint_velocity(rng.normal(scale=0.3, size=7)), Command.cartesian_velocity(
        [0.03, -0.02, 0.01, 0.0, 0.1, 0.0]), Command.cartesian_position(start.flange_pos + [0.02, 0, 0],
                                                                         start.flange_quat), Command.hold()]
    for command in commands:
        for driver in (on_tables, on_arrays):
            driver.send(command)
            driver.set_patient_wrench(np.array([1.0, -2.0, 0.5, 0.0, 0.0, 0.1]))
        for _ in range(150):
            on_tables.advance_to(on_tables.time + h)
            d = on_arrays.data
            kernels.physics_step(h, on_arrays._values, on_arrays._patient, on_arrays._idx, on_arrays._joints,
                                 on_arrays._par, on_arrays._jpar, on_arrays._jstate, on_arrays._jac,
                                 on_arrays._scratch, d.qpos, d.qvel, d.ctrl, d.qfrc_bias, d.qfrc_applied,
                                 d.xfrc_applied, d.xpos, d.xmat, d.xipos, d.site_xpos, d.site_xmat, d.cdof,
                                 d.subtree_com)
            mujoco.mj_step(on_arrays.model, d)
            tabled = on_tables.read()
            kernels.read_state(on_arrays._idx, on_arrays._joints, on_arrays._jstate, on_arrays._scratch, d.xpos,
                               d.xmat, d.site_xpos, d.site_xmat, d.cvel, d.subtree_com, d.sensordata, on_arrays._out)
            np.testing.assert_array_equal(on_tables._out, on_arrays._out)
            np.testing.assert_array_equal(np.concatenate([tabled.q, tabled.dq, tabled.flange_pos]),
                                          np.concatenate([on_arrays._out[:7], on_arrays._out[16:23],
                                                          on_arrays._out[kernels.O_POS:kernels.O_POS + 3]]))
        np.testing.assert_array_equal(on_tables.data.qpos, on_arrays.data.qpos)
        np.testing.assert_array_equal(on_tables.data.xfrc_applied, on_arrays.data.xfrc_applied)
    assert np.abs(on_tables.data.qpos - on_tables.model.qpos0).max() > 1e-3  # it moved


@njit
def _first_plus(a, x):
    return a[0] + x


def test_an_entry_point_is_the_kernel_for_its_types_and_refuses_another_dtype_as_the_dispatcher_does():
    call = entry(_first_plus, np.array([2.0, 0.0]), 1.5)
    assert call(np.array([4.0]), 0.5) == 4.5
    assert call(np.array([4.0]), 1) == 5.0  # an int for a float, as the dispatcher converts it
    for bad in (np.array([4.0], np.float32), [4.0]):
        with pytest.raises(TypeError):
            call(bad, 0.5)


def test_an_entry_point_of_an_explicit_signature_takes_the_arrays_it_was_declared_for():
    call = entry(kernels.accept_command, np.zeros(6), kernels.HOLD, np.zeros(kernels.IDX, np.int64),
                 np.zeros((4, 7), np.int64), np.zeros((3, 7)), np.zeros(7), np.zeros(7))
    values = np.zeros(7)
    assert call(np.arange(12.0)[::2], kernels.JOINT_VELOCITY, np.zeros(kernels.IDX, np.int64),
                np.zeros((4, 7), np.int64), np.zeros((3, 7)), np.zeros(7), values)  # strided: 'A' layout
    np.testing.assert_array_equal(values[:6], np.arange(12.0)[::2])
    with pytest.raises(TypeError, match="No matching definition"):  # no entry for types no signature takes
        entry(kernels.take_patient_wrench, np.zeros(6), np.zeros(12)[::2])  # declared for a contiguous patient


def test_the_sim_driver_runs_the_same_with_numba_disabled(compiled_and_python):
    script = (
        "import numpy as np, mujoco\n"
        "from haptics.drivers.base import Command\n"
        "from haptics.drivers.sim_limits import LimitAvoidingSimDriver\n"
        "from haptics.drivers.loopback import arm_alone\n"
        "model = arm_alone()\n"
        "d = LimitAvoidingSimDriver(model)\n"
        "d.set_joint_positions([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])\n"
        "d.send(Command.cartesian_velocity([0.02, 0.0, -0.01, 0.0, 0.0, 0.05]))\n"
        "d.set_patient_wrench(np.array([1.0, 0.0, -2.0, 0.0, 0.0, 0.0]))\n"
        "rows = []\n"
        "for i in range(100):\n"
        "    d.advance_to(d.time + 0.001)\n"
        "    s = d.read()\n"
        "    rows.append(np.concatenate([s.q, s.dq, s.wrench_sensor, s.flange_pos, s.flange_quat, s.flange_twist]))\n"
        "print(repr(np.array(rows).tolist()))\n"
    )
    runs = compiled_and_python(script)
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-12, atol=1e-12)
    assert np.abs(runs[0][-1, 14:] - runs[0][0, 14:]).max() > 1e-4  # it moved
