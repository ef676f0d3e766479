"""The sim driver's per-step closed forms against the general routines they replace: the basis
across a free rotation axis against an SVD's, the damped least-squares solve against
`np.linalg.solve`, and the limit-avoiding joint rates against the formula with both."""
import numpy as np
import pytest

from haptics.drivers.base import Command
from haptics.drivers.sim import damped_solve
from haptics.drivers.sim_limits import LimitAvoidingSimDriver, perpendicular_basis

RNG = np.random.default_rng(7)


def unit_vectors(n):
    v = RNG.normal(size=(n, 3))
    axes = [np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0]),
            np.array([0.0, 0.0, -1.0 + 1e-9]) / np.linalg.norm([0.0, 0.0, -1.0 + 1e-9])]
    return list(v / np.linalg.norm(v, axis=1, keepdims=True)) + axes


@pytest.mark.parametrize("axis", unit_vectors(200))
def test_the_perpendicular_basis_is_orthonormal_and_spans_what_the_svd_spans(axis):
    basis = perpendicular_basis(axis)
    svd = np.linalg.svd(axis[None])[2][1:]
    assert basis.shape == (2, 3)
    assert np.allclose(basis @ basis.T, np.eye(2), atol=1e-12)
    assert np.allclose(basis @ axis, 0.0, atol=1e-12)
    assert np.allclose(basis.T @ basis, svd.T @ svd, atol=1e-12)  # the same plane: the same projector


@pytest.mark.parametrize("rows", [3, 5, 6])
def test_the_damped_solve_equals_numpys(rows):
    for _ in range(50):
        jac = RNG.normal(size=(rows, 7))
        rhs = RNG.normal(size=rows)
        expected = np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(rows), rhs)
        assert np.allclose(damped_solve(jac, rhs, 1e-4), expected, rtol=1e-10, atol=1e-12)


def reference_rates(driver, twist):
    """The joint rates by the formula the driver's docstring states, with an SVD basis and LU."""
    d = driver.data
    q = d.qpos[driver._qadr]
    x = (q - driver._mid) / driver._half
    grad = (-4.0 * driver.null_gain) * np.sign(x) * (np.maximum(np.abs(x) - 0.5, 0.0) / 0.5) ** 2
    rot = d.xmat[driver._base].reshape(3, 3)
    v = (twist.reshape(2, 3) @ rot.T).reshape(-1)
    import mujoco

    jac = np.zeros((6, driver.model.nv))
    mujoco.mj_jacSite(driver.model, d, jac[:3], jac[3:], driver._flange)
    jac = jac[:, driver._dadr]
    if isinstance(driver.free_axis, str):
        jac, v = jac[:3], v[:3]
    elif driver.free_axis is not None:
        axis = d.site_xmat[driver._flange].reshape(3, 3) @ driver.free_axis
        basis = np.linalg.svd(axis[None])[2][1:]
        jac, v = np.vstack([jac[:3], basis @ jac[3:]]), np.concatenate([v[:3], basis @ v[3:]])
    return jac.T @ np.linalg.solve(jac @ jac.T + driver.dls_damping ** 2 * np.eye(len(jac)), v - jac @ grad) + grad


@pytest.mark.parametrize("free", [None, "all", (1.0, 0.0, 0.0), (0.3, -0.2, 0.9)])
@pytest.mark.parametrize("q, pushed", [([0.0, 0.5, 0.0, 0.2, 0.0, 0.5, 0.0], False),
                                       ([2.6, 1.4, -2.5, -1.5, 1.5, 1.6, 1.5], True)])
def test_limit_avoiding_joint_rates_match_the_formula(scene, free, q, pushed):
    driver = LimitAvoidingSimDriver(scene, handle_site="handle")
    driver.set_joint_positions(np.clip(q, *driver.model.jnt_range[driver._qadr].T * 0.99))
    driver.set_free_rotation(free)
    assert (driver._limit_push() is not None) == pushed  # both branches: the middle half and the outer quarters
    for _ in range(5):
        twist = RNG.normal(scale=0.1, size=6)
        rates = driver._joint_rates(twist)
        assert np.allclose(rates, reference_rates(driver, twist), rtol=1e-9, atol=1e-12)
        driver.send(Command.cartesian_velocity(twist * 0.1))
        driver.advance_to(driver.time + 0.001)
