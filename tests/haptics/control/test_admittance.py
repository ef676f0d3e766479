"""Admittance: exact ZOH discretisation against scipy's continuous-time solution, presets, masks,
bumpless gain changes."""
import numpy as np
import pytest
from scipy import signal

from haptics import ADMITTANCE_PRESETS, Admittance

DT = 0.001


def _continuous(mass, damping, stiffness, output):
    """The continuous transfer function of one axis, built independently of the module."""
    den = [c for c in (mass, damping, stiffness)]
    while den and den[0] == 0:
        den = den[1:]
    num = [1.0, 0.0] if output == "velocity" else [1.0]
    return signal.lti(num, den)


def _assert_close(actual, expected):
    scale = np.max(np.abs(expected))
    np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-9 * scale)


@pytest.mark.parametrize(
    "mass, damping, stiffness, output",
    [
        (0.0, 5000.0, 100.0, "position"),  # thesis ch. 5 values in SI
        (2.0, 40.0, 300.0, "position"),
        (2.0, 40.0, 0.0, "position"),
        (8.0, 80.0, 0.0, "velocity"),  # ch. 7 form
        (3.0, 20.0, 500.0, "velocity"),
        (0.0, 50.0, 200.0, "velocity"),
    ],
)
def test_single_axis_step_response_equals_continuous_solution(mass, damping, stiffness, output):
    n = 2000
    t = np.arange(n) * DT
    force = 12.5
    adm = Admittance(mass, damping, stiffness, dt=DT, output=output)
    got = np.array([adm.step(np.full(6, force))[0] for _ in range(n)])
    _, expected = signal.step(_continuous(mass, damping, stiffness, output), T=t)
    _assert_close(got, force * expected)


@pytest.mark.parametrize("output", ["position", "velocity"])
def test_six_axis_response_to_a_varying_wrench_equals_lsim(output):
    rng = np.random.default_rng(4)
    mass = np.array([2.0, 3.0, 0.0, 0.1, 0.2, 0.3])
    damping = np.array([30.0, 60.0, 90.0, 1.0, 2.0, 3.0])
    stiffness = np.array([100.0, 0.0, 50.0, 5.0, 0.0, 10.0])
    n = 1500
    t = np.arange(n) * DT
    # A piecewise-constant wrench (held for 50 samples), as a ZOH controller sees it.
    wrench = np.repeat(rng.normal(scale=10.0, size=(n // 50, 6)), 50, axis=0)
    adm = Admittance(mass, damping, stiffness, dt=DT, output=output)
    got = np.array([adm.step(w) for w in wrench])
    for axis in range(6):
        system = _continuous(mass[axis], damping[axis], stiffness[axis], output)
        _, expected, _ = signal.lsim(system, U=wrench[:, axis], T=t, interp=False)
        _assert_close(got[:, axis], expected)


def test_thesis_presets_in_si_units():
    ch5 = ADMITTANCE_PRESETS["ch5_drawer"]
    assert ch5.output == "position"
    np.testing.assert_allclose(ch5.mass[:3], 0.0)
    np.testing.assert_allclose(ch5.damping[:3], 5000.0)  # 5 N s/mm
    np.testing.assert_allclose(ch5.stiffness[:3], 100.0)  # 0.1 N/mm
    adm = Admittance.from_preset("ch5_drawer")
    n = 20_000
    for _ in range(n):
        command = adm.step(np.array([10.0, 0, 0, 1.0, 1.0, 1.0]))
    # First order, time constant Psi/Gamma = 50 s (the thesis's heavy damping): x = F/G (1 - e^-t/tau).
    t = (n - 1) * DT
    assert command[0] == pytest.approx(10.0 / 100.0 * (1 - np.exp(-t / 50.0)), rel=1e-9)
    np.testing.assert_array_equal(command[3:], 0.0)  # rotations blocked
    ch7 = Admittance.from_preset("ch7_painting")
    assert ch7.output == "velocity"
    assert list(ch7.axes) == [True, True, True, True, False, False]
    with pytest.raises(ValueError, match="preset"):
        Admittance.from_preset("nope")


def test_blocked_axes_ignore_their_input():
    adm = Admittance(1.0, 10.0, axes=[True, False, True, True, False, True])
    for _ in range(100):
        out = adm.step(np.ones(6) * 5)
    assert out[1] == 0.0 and out[4] == 0.0 and out[0] > 0
    adm.set_axes([False] * 6)
    np.testing.assert_array_equal(adm.step(np.ones(6)), 0.0)


def test_gain_change_is_bumpless_and_matches_the_switched_continuous_system():
    m1, b1, m2, b2, force = 4.0, 40.0, 1.0, 25.0, 7.0
    n1, n2 = 300, 700
    adm = Admittance(m1, b1, dt=DT, output="velocity")
    first = np.array([adm.step(np.full(6, force))[0] for _ in range(n1)])
    adm.set_gains(mass=m2, damping=b2)
    second = np.array([adm.step(np.full(6, force))[0] for _ in range(n2)])
    # Continuous reference: the first system to t1, then the second from the state reached there.
    t1 = np.arange(n1 + 1) * DT
    _, v1, _ = signal.lsim(signal.lti([1.0], [m1, b1]), U=np.full(n1 + 1, force), T=t1)
    sys2 = signal.StateSpace([[-b2 / m2]], [[1.0 / m2]], [[1.0]], [[0.0]])
    _, v2, _ = signal.lsim(sys2, U=np.full(n2, force), T=np.arange(n2) * DT, X0=[v1[-1]])
    _assert_close(first, v1[:-1])
    _assert_close(second, v2)
    assert abs(second[0] - first[-1]) < 2 * force / m1 * DT  # no jump beyond one sample of motion


def test_position_output_gain_change_keeps_the_displacement():
    adm = Admittance(0.0, 5000.0, 100.0, output="position")
    unchanged = Admittance(0.0, 5000.0, 100.0, output="position")
    for _ in range(500):
        adm.step(np.full(6, 10.0))
        unchanged.step(np.full(6, 10.0))
    adm.set_gains(mass=1.0, damping=3000.0, stiffness=200.0)
    # The first command after the change is the displacement the old gains had reached.
    np.testing.assert_allclose(adm.step(np.full(6, 10.0)), unchanged.step(np.full(6, 10.0)), rtol=1e-12)


def test_reset_returns_to_rest():
    adm = Admittance(1.0, 10.0, 5.0, output="position")
    for _ in range(50):
        adm.step(np.ones(6))
    adm.reset()
    np.testing.assert_array_equal(adm.step(np.zeros(6)), 0.0)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"mass": -1.0, "damping": 1.0}, "mass"),
        ({"mass": [1.0] * 5, "damping": 1.0}, "mass"),
        ({"mass": 0.0, "damping": 0.0}, "axis x"),
        ({"mass": 1.0, "damping": 1.0, "output": "force"}, "output"),
        ({"mass": 1.0, "damping": 1.0, "dt": 0.0}, "dt"),
        ({"mass": 1.0, "damping": 1.0, "axes": [True] * 3}, "axes"),
    ],
)
def test_bad_parameters_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Admittance(**kwargs)


def test_ch7_preset_blocks_rotation_about_two_axes_and_moves_on_the_others():
    adm = Admittance.from_preset("ch7_painting")
    p = ADMITTANCE_PRESETS["ch7_painting"]
    wrench = np.array([8.0, -4.0, 2.0, 0.3, 0.3, 0.3])
    for _ in range(3000):  # 30 time constants M/B: at the steady velocity W/B
        command = adm.step(wrench)
    np.testing.assert_allclose(command[:4], wrench[:4] / np.array(p.damping[:4]), rtol=1e-9)
    np.testing.assert_array_equal(command[4:], 0.0)  # ry, rz blocked: g_beta = g_gamma = 0


@pytest.mark.parametrize("output", ["position", "velocity"])
def test_second_order_gain_change_keeps_displacement_and_velocity_continuous(output):
    """Across a change of M, B and K the state (x, x') carries over: the command continues from
    its value (no jump beyond one sample's motion) and then follows the new continuous system."""
    m1, b1, k1, m2, b2, k2, force = 2.0, 30.0, 200.0, 0.5, 60.0, 800.0, 9.0
    adm = Admittance(m1, b1, k1, output=output)
    before = np.array([adm.step(np.full(6, force))[0] for _ in range(150)])
    c = [[1.0, 0.0]] if output == "position" else [[0.0, 1.0]]

    def physical(m, b, k):  # states (x, x'), independent of the module's realisation
        return signal.StateSpace([[0.0, 1.0], [-k / m, -b / m]], [[0.0], [1.0 / m]], c, [[0.0]])

    x0 = signal.lsim(physical(m1, b1, k1), U=np.full(151, force), T=np.arange(151) * DT, interp=False)[2][-1]
    adm.set_gains(mass=m2, damping=b2, stiffness=k2)
    after = np.array([adm.step(np.full(6, force))[0] for _ in range(400)])
    sys2 = physical(m2, b2, k2)
    _, expected, _ = signal.lsim(sys2, U=np.full(400, force), T=np.arange(400) * DT, X0=x0, interp=False)
    _assert_close(after, expected)
    slope = np.max(np.abs(np.diff(before[-20:])))
    assert abs(after[0] - before[-1]) <= 2 * slope + 1e-12


@pytest.mark.parametrize("bad", [np.full(3, 1.0), np.ones((6, 1)), 5.0, [1, 2, 3, 4, 5, 6, 7]])
def test_a_wrench_of_the_wrong_shape_names_the_field(bad):
    adm = Admittance(1.0, 10.0)
    with pytest.raises(ValueError, match="wrench: must be 6 numbers"):
        adm.step(bad)


@pytest.mark.parametrize("bad_value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("axis", [0, 4])  # a free axis and one blocked by the mask
def test_a_non_finite_wrench_is_refused_and_the_state_is_kept(bad_value, axis):
    adm = Admittance(1.0, 10.0, 50.0, output="position", axes=[1, 1, 1, 1, 0, 1])
    twin = Admittance(1.0, 10.0, 50.0, output="position", axes=[1, 1, 1, 1, 0, 1])
    for _ in range(100):
        adm.step(np.ones(6))
        twin.step(np.ones(6))
    bad = np.ones(6)
    bad[axis] = bad_value
    with pytest.raises(ValueError, match="wrench: NaN or infinite"):
        adm.step(bad)
    np.testing.assert_array_equal(adm.step(np.ones(6)), twin.step(np.ones(6)))


def test_zero_or_negative_or_non_finite_parameters_are_refused():
    for kwargs, field in [({"dt": -0.001}, "dt"), ({"dt": np.nan}, "dt"), ({"mass": [1, 1, 1, 1, 1, -1]}, "mass"),
                          ({"damping": np.inf}, "damping"), ({"stiffness": -5.0}, "stiffness")]:
        with pytest.raises(ValueError, match=field):
            Admittance(**{"mass": 1.0, "damping": 1.0, **kwargs})
