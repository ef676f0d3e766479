"""The per-sample float-math paths of F/T processing and admittance equal straightforward numpy
implementations of the same equations (to 1e-12 relative) on random inputs."""
import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

from haptics import Admittance, ButterworthLowPass, FirstOrderLowPass, ToolLoad, WrenchProcessing, WrenchProcessor

RTOL, ATOL = 1e-12, 1e-12


class ReferenceWrenchProcessor:
    """The processing chain of haptics.forces written plainly with numpy arrays."""

    def __init__(self, s: WrenchProcessing):
        self.s, self.bias = s, np.zeros(6)
        self.filter = {"none": None, "first_order": FirstOrderLowPass(s.cutoff_hz, s.dt),
                       "butterworth": ButterworthLowPass(s.cutoff_hz, s.dt, s.filter_order)}[s.filter]

    def tool_load(self, rot):
        force = self.s.tool.mass_kg * (rot.T @ np.asarray(self.s.gravity_base))
        return np.concatenate([force, np.cross(self.s.tool.com_sensor_m, force)])

    def tare(self, raw, rot):
        self.bias = raw - self.tool_load(rot)

    def step(self, raw, rot):
        external = raw - self.bias - self.tool_load(rot)
        wrench = np.concatenate([rot @ external[:3], rot @ external[3:]])
        for part, limit in ((slice(0, 3), self.s.saturation_n), (slice(3, 6), self.s.saturation_nm)):
            norm = np.linalg.norm(wrench[part])
            if limit is not None and norm > limit:
                wrench[part] *= limit / norm
        if self.filter is not None:
            wrench = self.filter.step(wrench)
        for part, width in ((slice(0, 3), self.s.deadband_n), (slice(3, 6), self.s.deadband_nm)):
            norm = np.linalg.norm(wrench[part])
            if width > 0:
                wrench[part] *= 0.0 if norm <= width else 1.0 - width / norm
        return wrench


class ReferenceButterworth:
    """Second-order sections stepped sample by sample with numpy (scipy's sosfilt recursion)."""

    def __init__(self, sos, x0):
        self.sos, self.z = sos, signal.sosfilt_zi(sos)[:, :, None] * x0[None, None, :]

    def step(self, x):
        for (b0, b1, b2, _, a1, a2), z in zip(self.sos, self.z):
            out = b0 * x + z[0]
            z[0], z[1] = b1 * x - a1 * out + z[1], b2 * x - a2 * out
            x = out
        return x


@pytest.mark.parametrize("filter_kind", ["none", "first_order", "butterworth"])
def test_wrench_processor_equals_the_numpy_reference(filter_kind):
    rng = np.random.default_rng(7)
    settings = WrenchProcessing(tool=ToolLoad(0.7, (0.02, -0.01, 0.08)), filter=filter_kind, filter_order=3,
                                deadband_n=0.8, deadband_nm=0.05, saturation_n=25.0, saturation_nm=20.0)
    fast, ref = WrenchProcessor(settings), ReferenceWrenchProcessor(settings)
    raw0, rot0 = rng.normal(size=6), Rotation.random(random_state=1).as_matrix()
    fast.tare(raw0, rot0)
    ref.tare(raw0, rot0)
    saturated = 0
    for i in range(400):
        raw, rot = rng.normal(scale=12.0, size=6), Rotation.random(random_state=i + 2).as_matrix()
        np.testing.assert_allclose(fast.step(raw, rot), ref.step(raw, rot), rtol=RTOL, atol=ATOL)
        saturated += fast.saturated
    assert 0 < saturated < 400  # both clipped and unclipped samples were compared


@pytest.mark.parametrize("order", [1, 2, 5])
def test_butterworth_float_steps_equal_the_array_recursion(order):
    rng = np.random.default_rng(order)
    x = rng.normal(size=(300, 6)) + 2.0
    fast = ButterworthLowPass(40.0, 0.001, order=order)
    ref = ReferenceButterworth(fast.sos, x[0])
    for row in x:
        np.testing.assert_allclose(fast.step_floats(row.tolist()), ref.step(row), rtol=RTOL, atol=ATOL)


def _reference_axis(m, b, k, output, dt):
    """(Ad, Bd, C) of one axis with state (x, v), discretised with scipy (ZOH)."""
    a, bb = np.array([[0.0, 1.0], [-k / m, -b / m]]), np.array([[0.0], [1.0 / m]])
    c = np.array([[1.0, 0.0]]) if output == "position" else np.array([[0.0, 1.0]])
    ad, bd, *_ = signal.cont2discrete((a, bb, c, np.zeros((1, 1))), dt, method="zoh")
    return ad, bd[:, 0], c[0]


@pytest.mark.parametrize("output", ["velocity", "position"])
def test_admittance_step_equals_per_axis_state_space_stepping(output):
    rng = np.random.default_rng(3)
    m, b = rng.uniform(0.5, 5.0, 6), rng.uniform(1.0, 50.0, 6)
    k = rng.uniform(0.0, 200.0, 6) * (rng.random(6) < 0.5 if output == "velocity" else 1.0)
    axes = np.array([1, 1, 0, 1, 1, 0], bool)
    fast = Admittance(m, b, k, dt=0.001, output=output, axes=axes)
    systems = [_reference_axis(*p, output, 0.001) for p in zip(m, b, k)]
    state = np.zeros((6, 2))
    for _ in range(500):
        w = rng.normal(scale=10.0, size=6)
        expected = np.array([c @ s for (_, _, c), s in zip(systems, state)])
        state = np.array([ad @ s + bd * wi for (ad, bd, _), s, wi in zip(systems, state, w * axes)])  # blocked: no input
        np.testing.assert_allclose(fast.step(w), expected, rtol=RTOL, atol=ATOL)
    assert np.all(expected[~axes] == 0) and np.all(np.abs(expected[axes]) > 0)
