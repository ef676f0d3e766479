"""OrientationHold's compiled angular command on bad quaternions, and its gain and arrays."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from haptics.admittance import Admittance
from studio.session.runtime import ROTATIONS_BLOCKED, OrientationHold


class _State:
    def __init__(self, quat):
        self.flange_quat = np.asarray(quat, float)


def _hold(state, free=None, target=(1.0, 0.0, 0.0, 0.0)):
    return OrientationHold(Admittance(2.0, 20.0, dt=0.001, axes=ROTATIONS_BLOCKED), lambda: state, target,
                           free_axis_flange=free)


def test_a_nan_quaternion_gives_a_nan_angular_command_where_no_rotation_is_needed():
    state = _State([np.nan, 0.0, 0.0, 1.0])
    out = _hold(state).step(np.ones(6))
    assert np.all(np.isnan(out[3:])) and np.all(np.isfinite(out[:3]))
    assert np.array_equal(_hold(state, "all").step(np.ones(6))[3:], np.zeros(3))
    with pytest.raises(ValueError, match="quat_wxyz"):  # the free axis needs the rotation: refused
        _hold(state, (0.0, 0.0, 1.0)).step(np.ones(6))


def test_a_quaternion_of_the_wrong_shape_raises():
    for free in (None, (0.0, 0.0, 1.0)):
        with pytest.raises(ValueError):
            _hold(_State([1.0, 0.0, 0.0]), free).step(np.zeros(6))


def test_the_gain_follows_the_time_constant_and_a_change_of_it_and_each_step_is_a_new_array():
    target = Rotation.from_rotvec([0.0, 0.0, 0.02]).as_quat()[[3, 0, 1, 2]]
    hold = _hold(_State([1.0, 0.0, 0.0, 0.0]), None, target)
    assert hold.gain == 10.0
    first = hold.step(np.zeros(6))
    # small angle: the command is 2 gain times the error quaternion's vector part, ~ gain * angle
    np.testing.assert_allclose(first[3:], [0.0, 0.0, 2.0 * 10.0 * np.sin(0.01)], rtol=1e-12, atol=1e-15)
    kept = first.copy()
    hold.gain = 2.0
    second = hold.step(np.zeros(6))
    np.testing.assert_allclose(second[3:], [0.0, 0.0, 2.0 * 2.0 * np.sin(0.01)], rtol=1e-12, atol=1e-15)
    assert second is not first and np.array_equal(first, kept)
