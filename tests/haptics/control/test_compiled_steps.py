"""The compiled per-sample steps (numba) of F/T processing, admittance and the passivity observer
against independent references spelled out here: scipy.signal.sosfilt / lfilter for the filters,
numpy for the tool's gravity compensation, scipy.signal.cont2discrete for the admittance; and their
NaN and shape errors."""

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

from haptics import (
    Admittance,
    ButterworthLowPass,
    FirstOrderLowPass,
    PassivityObserver,
    SensorFault,
    ToolLoad,
    WrenchProcessing,
    WrenchProcessor,
)
from haptics.robot.rotations import rotation_rows

RTOL, ATOL = 1e-12, 1e-12


@pytest.mark.parametrize("order", [1, 2, 3, 6, 8])
@pytest.mark.parametrize("channels", [6, 3])
def test_butterworth_steps_equal_sosfilt_started_at_the_first_samples_steady_state(order, channels):
    rng = np.random.default_rng(order * 10 + channels)
    x = rng.normal(size=(400, channels)) + rng.normal(size=channels) * 5.0
    filt = ButterworthLowPass(25.0, 0.001, order=order, channels=channels)
    sos = signal.butter(order, 25.0, btype="low", fs=1000.0, output="sos")
    zi = signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :]
    expected, _ = signal.sosfilt(sos, x, axis=0, zi=zi)
    got = np.array([filt.step(row) for row in x])
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)
    filt.reset()  # after a reset it starts over, primed on its next sample
    np.testing.assert_allclose([filt.step_floats(row.tolist()) for row in x[:50]], expected[:50], rtol=RTOL, atol=ATOL)


def test_butterworth_prime_sets_the_steady_state_of_a_constant():
    filt = ButterworthLowPass(10.0, 0.001, order=4)
    level = np.array([1.0, -2.0, 3.5, 0.0, 1e3, -1e-3])
    filt.prime(level)
    for _ in range(200):
        np.testing.assert_allclose(filt.step(level), level, rtol=1e-11, atol=1e-12)


def test_first_order_steps_equal_lfilter_of_the_exact_discretisation():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(300, 6)) * 3.0
    filt = FirstOrderLowPass(12.0, 0.001)
    alpha = 1.0 - np.exp(-2.0 * np.pi * 12.0 * 0.001)
    # y[k] = alpha x[k] + (1 - alpha) y[k-1], y[0] = x[0]
    expected = np.empty_like(x)
    expected[0] = x[0]
    expected[1:], _ = signal.lfilter([alpha], [1.0, -(1.0 - alpha)], x[1:], axis=0, zi=((1.0 - alpha) * x[0])[None, :])
    got = np.array([filt.step(row) for row in x])
    np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-12)


def test_filters_refuse_a_sample_of_the_wrong_length_naming_the_field():
    for filt in (ButterworthLowPass(10.0, 0.001), FirstOrderLowPass(10.0, 0.001)):
        for bad in (np.zeros(5), [1.0] * 7, np.zeros((2, 3))):
            with pytest.raises(ValueError, match="x: must be 6 numbers"):
                filt.step(bad)
            if np.size(bad) != 6:
                with pytest.raises(ValueError, match="x: must be 6 numbers"):
                    filt.step_floats(list(np.ravel(bad)))


def _numpy_chain(raw, rot, bias, mass, com, gravity, saturation, deadband):
    """The processing chain before and after the filter, spelled out in numpy."""
    force_sensor = mass * (rot.T @ gravity)
    tool = np.concatenate([force_sensor, np.cross(com, force_sensor)])
    external = raw - bias - tool
    wrench = np.concatenate([rot @ external[:3], rot @ external[3:]])
    for part, limit in zip((slice(0, 3), slice(3, 6)), saturation):
        norm = np.linalg.norm(wrench[part])
        if norm > limit:
            wrench[part] *= limit / norm
    return wrench


def _numpy_deadband(wrench, deadband):
    wrench = wrench.copy()
    for part, width in zip((slice(0, 3), slice(3, 6)), deadband):
        norm = np.linalg.norm(wrench[part])
        wrench[part] *= 0.0 if norm <= width else 1.0 - width / norm
    return wrench


@pytest.mark.parametrize("filter_kind", ["none", "butterworth"])
def test_wrench_processor_equals_numpy_gravity_compensation_then_sosfilt(filter_kind):
    rng = np.random.default_rng(11)
    mass, com, gravity = 0.9, np.array([0.03, 0.01, -0.07]), np.array([0.0, 0.0, -9.81])
    saturation, deadband = (20.0, 1.5), (0.5, 0.02)
    settings = WrenchProcessing(tool=ToolLoad(mass, tuple(com)), filter=filter_kind, filter_order=2, cutoff_hz=40.0,
                                deadband_n=deadband[0], deadband_nm=deadband[1], saturation_n=saturation[0],
                                saturation_nm=saturation[1])
    processor = WrenchProcessor(settings)
    raw0, rot0 = rng.normal(size=6), Rotation.random(random_state=3).as_matrix()
    processor.tare(raw0, rot0)
    f0 = mass * (rot0.T @ gravity)
    bias = raw0 - np.concatenate([f0, np.cross(com, f0)])
    np.testing.assert_allclose(processor.bias, bias, rtol=RTOL, atol=ATOL)
    rots = Rotation.random(300, random_state=4).as_matrix()
    tool = np.array([np.concatenate([mass * (m.T @ gravity), np.cross(com, mass * (m.T @ gravity))]) for m in rots])
    scale = np.repeat(rng.choice([0.05, 12.0], size=10), 30)[:, None]  # blocks of small and large pushes
    raws = bias + tool + rng.normal(size=(300, 6)) * scale
    got, saturated = [], 0
    for r, m in zip(raws, rots):
        got.append(processor.step(r, m))
        saturated += processor.saturated
    got = np.array(got)
    pre = np.array([_numpy_chain(r, m, bias, mass, com, gravity, saturation, deadband) for r, m in zip(raws, rots)])
    if filter_kind == "butterworth":
        sos = signal.butter(2, 40.0, btype="low", fs=1000.0, output="sos")
        pre, _ = signal.sosfilt(sos, pre, axis=0, zi=signal.sosfilt_zi(sos)[:, :, None] * pre[0][None, None, :])
    expected = np.array([_numpy_deadband(w, deadband) for w in pre])
    np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL)
    assert np.any(np.all(got[:, :3] == 0, axis=1)) and np.any(np.all(got[:, :3] != 0, axis=1))  # both sides of the band
    assert 0 < saturated < 300


def test_a_step_from_the_sensor_quaternion_is_a_step_from_its_rotation_matrix_bit_for_bit():
    # scipy's random rotations as quaternions wxyz, scaled off unit length: step_quat normalises them
    rng = np.random.default_rng(21)
    settings = WrenchProcessing(tool=ToolLoad(0.9, (0.03, 0.01, -0.07)), filter="butterworth", cutoff_hz=40.0,
                                saturation_n=20.0, deadband_n=0.5, on_nan="flag")
    by_matrix, by_quat = WrenchProcessor(settings), WrenchProcessor(settings)
    xyzw = Rotation.random(400, random_state=8).as_quat()
    quats = np.roll(xyzw, 1, axis=1) * rng.uniform(0.5, 2.0, size=(400, 1))
    raws = rng.normal(size=(400, 6)) * 15.0
    raws[123, 2] = np.nan  # a NaN sample: a fault on both, the filter left as it was
    for raw, q in zip(raws, quats):
        w, x, y, z = q / np.linalg.norm(q)
        matrix = Rotation.from_quat([x, y, z, w]).as_matrix()
        np.testing.assert_allclose(matrix @ matrix.T, np.eye(3), atol=1e-12)
        expected = by_matrix.step(raw, np.array(rotation_rows(q)))
        got = by_quat.step_quat(raw, q)
        assert np.array_equal(got, expected) and (by_quat.faulted, by_quat.saturated) == (by_matrix.faulted,
                                                                                          by_matrix.saturated)
        np.testing.assert_allclose(by_quat._rot, matrix, atol=1e-12)  # the rotation it made is scipy's
    assert by_quat.fault_count == by_matrix.fault_count == 1
    with pytest.raises(ZeroDivisionError):  # as rotation_rows of a zero quaternion
        by_quat.step_quat(np.zeros(6), np.zeros(4))
    with pytest.raises(ValueError):
        by_quat.step_quat(np.zeros(6), np.ones(3))
    with pytest.raises(ValueError, match="raw_load: must be 6 numbers"):
        by_quat.step_quat(np.zeros(5), np.array([1.0, 0.0, 0.0, 0.0]))


def test_each_step_returns_a_new_array():
    processor, adm = WrenchProcessor(), Admittance(2.0, 20.0, dt=0.001)
    first, a1 = processor.step(np.ones(6), np.eye(3)), adm.step(np.ones(6))
    kept, kept_a = first.copy(), a1.copy()
    second, a2 = processor.step(np.full(6, 5.0), np.eye(3)), adm.step(np.full(6, 5.0))
    assert second is not first and np.array_equal(first, kept) and not np.array_equal(second, first)
    assert a2 is not a1 and np.array_equal(a1, kept_a) and not np.array_equal(a2, a1)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_flagged_nan_sample_reads_zero_and_leaves_the_filter_as_it_was(bad):
    rng = np.random.default_rng(5)
    flagged, clean = (WrenchProcessor(WrenchProcessing(on_nan="flag", filter_order=3)) for _ in range(2))
    samples = rng.normal(size=(40, 6))
    for i, raw in enumerate(samples):
        expected = clean.step(raw, np.eye(3))
        np.testing.assert_array_equal(flagged.step(raw, np.eye(3)), expected)
        assert not flagged.faulted
        if i % 7 == 3:
            sample = raw.copy()
            sample[i % 6] = bad
            out = flagged.step(sample, np.eye(3))
            assert flagged.faulted and np.array_equal(out, np.zeros(6))
    assert flagged.fault_count == 6 and flagged.last_fault == "nan"
    raising = WrenchProcessor()
    raising.step(samples[0], np.eye(3))
    with pytest.raises(SensorFault, match="raw_load: NaN or infinite"):
        raising.step(np.full(6, bad), np.eye(3))
    assert raising.faulted and raising.fault_count == 1


def test_a_rotation_that_is_not_3x3_raises_a_value_error_after_the_nan_check():
    processor = WrenchProcessor(WrenchProcessing(on_nan="flag"))
    for bad in (np.eye(4), np.zeros(9), np.zeros((3, 2))):
        with pytest.raises(ValueError):
            processor.step(np.ones(6), bad)
    out = processor.step(np.full(6, np.nan), np.eye(4))  # the NaN sample is found first, as before
    assert processor.faulted and np.array_equal(out, np.zeros(6))
    with pytest.raises(ValueError, match="raw_load: must be 6 numbers"):
        processor.step(np.ones(5), np.eye(3))


def _reference_admittance(m, b, k, output, dt, mask):
    """Per axis (Ad, Bd, C, D) from scipy.signal.cont2discrete of M x'' + B x' + K x = f."""
    systems = []
    for mi, bi, ki, on in zip(m, b, k, mask):
        if mi > 0:
            a, bb = np.array([[0.0, 1.0], [-ki / mi, -bi / mi]]), np.array([[0.0], [1.0 / mi]])
            c = np.array([[1.0, 0.0]]) if output == "position" else np.array([[0.0, 1.0]])
            d = np.zeros((1, 1))
        else:  # first order in x: x' = (f - K x) / B
            a, bb = np.array([[-ki / bi]]), np.array([[1.0 / bi]])
            c, d = (np.array([[1.0]]), np.zeros((1, 1))) if output == "position" else \
                (np.array([[-ki / bi]]), np.array([[1.0 / bi]]))
        ad, bd, cd, dd, _ = signal.cont2discrete((a, bb, c, d), dt, method="zoh")
        systems.append((ad, bd[:, 0] * on, cd[0], dd[0, 0] * on))
    return systems


@pytest.mark.parametrize("output", ["velocity", "position"])
def test_admittance_steps_equal_the_cont2discrete_recursion_on_mixed_axes(output):
    rng = np.random.default_rng(8)
    m = np.array([2.0, 0.0, 1.5, 0.0, 0.3, 0.2])
    b = np.array([20.0, 40.0, 10.0, 3.0, 2.0, 1.0])
    k = np.array([50.0, 30.0, 0.0, 4.0, 0.0, 2.0])
    mask = np.array([1.0, 1.0, 1.0, 0.0, 1.0, 1.0])
    adm = Admittance(m, b, k, dt=0.002, output=output, axes=mask > 0)
    systems = _reference_admittance(m, b, k, output, 0.002, mask)
    states = [np.zeros(ad.shape[0]) for ad, *_ in systems]
    for _ in range(400):
        w = rng.normal(scale=8.0, size=6)
        expected = np.array([c @ x + d * wi for (_, _, c, d), x, wi in zip(systems, states, w)])
        states = [ad @ x + bd * wi for (ad, bd, _, _), x, wi in zip(systems, states, w)]
        np.testing.assert_allclose(adm.step(w), expected, rtol=RTOL, atol=ATOL)
    assert expected[3] == 0.0 and np.all(expected[mask > 0] != 0.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_admittance_refuses_a_non_finite_or_misshapen_wrench_and_keeps_its_state(bad):
    adm, twin = Admittance(2.0, 20.0, dt=0.001), Admittance(2.0, 20.0, dt=0.001)
    for _ in range(5):
        adm.step(np.ones(6))
        twin.step(np.ones(6))
    for wrench in (np.array([1.0, 1.0, bad, 1.0, 1.0, 1.0]), [bad] * 6):
        with pytest.raises(ValueError, match="wrench: NaN or infinite value"):
            adm.step(wrench)
    for wrench in (np.zeros(5), np.zeros((6, 1)), [1.0] * 7):
        with pytest.raises(ValueError, match="wrench: must be 6 numbers"):
            adm.step(wrench)
    np.testing.assert_array_equal(adm.step(np.ones(6)), twin.step(np.ones(6)))


def test_passivity_observer_integrates_the_dot_product_spelled_out():
    rng = np.random.default_rng(9)
    for n in (1, 3, 6):
        obs = PassivityObserver(0.001)
        energy, lowest = 0.0, 0.0
        for _ in range(300):
            f, v = rng.normal(size=n), rng.normal(size=n)
            energy += sum(fi * vi for fi, vi in zip(f.tolist(), v.tolist())) * 0.001
            lowest = min(lowest, energy)
            assert obs.update(f, v) == pytest.approx(energy, rel=1e-12, abs=1e-15)
        assert obs.min_energy == pytest.approx(lowest, rel=1e-12, abs=1e-15) and obs.samples == 300
    obs = PassivityObserver(0.5)  # other types take numpy's path, to the same sum
    assert obs.update([1, 2, 3], np.array([1, 1, 1])) == 3.0 and obs.update([[1.0], [2.0]], [2.0, 0.5]) == 4.5
    with pytest.raises(ValueError):
        obs.update(np.ones(3), np.ones(4))
    obs.update(np.array([np.nan, 0.0, 0.0]), np.ones(3))  # NaN energy: never a new minimum, as min() keeps it
    assert np.isnan(obs.energy) and obs.min_energy == 0.0


def test_a_reaction_observer_is_an_observer_given_minus_the_force_bit_for_bit():
    rng = np.random.default_rng(4)
    plain, reaction = PassivityObserver(0.001), PassivityObserver(0.001, reaction=True)
    for _ in range(500):
        f, v = rng.normal(size=3) * 30.0, rng.normal(size=3)
        assert reaction.update(f, v) == plain.update(-f, v)
    assert (reaction.energy, reaction.min_energy, reaction.samples) == (plain.energy, plain.min_energy, 500)
    assert reaction.min_energy < 0.0  # random forces: the minimum was tracked, not left at zero


def test_the_kernels_run_as_python_with_numba_disabled(compiled_and_python):
    script = (
        "import numpy as np\n"
        "from haptics import Admittance, WrenchProcessing, WrenchProcessor, PassivityObserver\n"
        "from scipy.spatial.transform import Rotation\n"
        "rng = np.random.default_rng(0)\n"
        "p = WrenchProcessor(WrenchProcessing(saturation_n=5.0, deadband_n=0.3))\n"
        "a, o = Admittance(2.0, 20.0, 5.0, dt=0.001), PassivityObserver(0.001)\n"
        "rows = []\n"
        "for i in range(50):\n"
        "    w = p.step(rng.normal(scale=4.0, size=6), Rotation.random(random_state=i).as_matrix())\n"
        "    rows.append(np.concatenate([w, a.step(w), [o.update(w[:3], w[3:])]]))\n"
        "print(repr(np.array(rows).tolist()))\n"
    )
    runs = compiled_and_python(script)
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-12, atol=1e-12)
    assert np.any(runs[0] != 0)


def test_the_loops_ports_call_sums_the_wrenches_and_both_powers_as_numpy_and_the_observers_do():
    from haptics import _loop_kernels

    rng = np.random.default_rng(17)
    for _ in range(200):
        hand, contact, velocity, twist = rng.normal(size=6) * 20, rng.normal(size=6) * 50, rng.normal(size=3), \
            rng.normal(size=6)
        total = np.empty(6)
        contact_power, hand_power, finite = _loop_kernels.ports(hand, contact, velocity, twist, total)
        assert np.array_equal(total, hand + contact) and finite
        reaction, plain = PassivityObserver(0.001, reaction=True), PassivityObserver(0.001)
        assert reaction.add_power(contact_power) == PassivityObserver(0.001).update(-contact[:3], velocity)
        assert plain.add_power(hand_power) == PassivityObserver(0.001).update(hand[:3], twist[:3])
    hand[4] = np.nan
    assert _loop_kernels.ports(hand, contact, velocity, twist, total)[2] is False
    with pytest.raises(ValueError, match="must be 6 numbers"):
        _loop_kernels.ports(np.zeros(5), contact, velocity, twist, total)
    with pytest.raises(TypeError):  # not float64 vectors: the loop converts them and calls again
        _loop_kernels.ports([0.0] * 6, contact, velocity, twist, total)
