"""Colgate's bound and the Hannaford-Ryu passivity observer."""
import pytest
from scipy.integrate import solve_ivp

from haptics.passivity import PassivityError, PassivityObserver, passivity_margin, require_passive


def test_margin_is_b_minus_kt_over_2_minus_abs_b():
    assert passivity_margin(2000.0, 0.0, 0.001, physical_damping=5.0) == pytest.approx(4.0)
    assert passivity_margin(2000.0, -3.0, 0.001, 5.0) == pytest.approx(1.0)  # |B| counts either sign
    assert passivity_margin(2000.0, 3.0, 0.001, 5.0) == pytest.approx(1.0)
    assert passivity_margin(1000.0, 0.0, 0.001) < 0  # no device damping: never passive with a spring


@pytest.mark.parametrize("field,args", [
    ("stiffness", (-1.0, 0.0, 0.001, 1.0)), ("dt", (1.0, 0.0, 0.0, 1.0)),
    ("physical_damping", (1.0, 0.0, 0.001, -1.0)), ("damping", (1.0, float("nan"), 0.001, 1.0)),
])
def test_bad_inputs_name_the_field(field, args):
    with pytest.raises(ValueError, match=f"^{field}:"):
        passivity_margin(*args)


def test_require_passive_names_where():
    with pytest.raises(PassivityError, match="wall: .*Colgate"):
        require_passive(4000.0, 0.0, 0.001, 1.9, where="wall")


def _sampled_wall_energy(k, b_device, dt, steps=6000, mass=1.0):
    """A mass with damping b against a ZOH-sampled spring wall, integrated continuously between
    samples (scipy). The observer watches the port of everything the mass pushes on, the sampled
    wall plus the device's own damper (the damper's work over a sample is at least b dx^2/dt)."""
    observer = PassivityObserver(dt)
    x, v = -0.001, 0.5  # entering the wall (x > 0 is inside) at 0.5 m/s
    for _ in range(steps):
        f_wall = k * x if x > 0 else 0.0  # force on the mass is -f_wall
        sol = solve_ivp(lambda t, s: [s[1], (-f_wall - b_device * s[1]) / mass], (0, dt), [x, v], rtol=1e-10, atol=1e-13)
        x_new, v_new = sol.y[:, -1]
        v_mean = (x_new - x) / dt
        observer.update(f_wall + b_device * v_mean, v_mean)  # exact work of the held wall force
        x, v = x_new, v_new
    return observer


def test_observer_agrees_with_the_bound_on_a_sampled_wall():
    dt = 0.001
    passive = _sampled_wall_energy(k=20000.0, b_device=12.0, dt=dt)  # margin 2 > 0
    active = _sampled_wall_energy(k=20000.0, b_device=2.0, dt=dt)  # margin -8 < 0
    assert passivity_margin(20000.0, 0, dt, 12.0) > 0 > passivity_margin(20000.0, 0, dt, 2.0)
    assert passive.min_energy >= -1e-9 and passive.passive
    assert active.min_energy < -1e-3 and not active.passive


def test_observer_integrates_power():
    obs = PassivityObserver(0.01)
    for _ in range(100):
        obs.update([2.0, 0, 0], [0.5, 1.0, 0])
    assert obs.energy == pytest.approx(1.0) and obs.samples == 100
    obs.reset()
    assert obs.energy == 0.0
