import numpy as np
import pytest

import lfd

TARGET = np.array([1.0, 2.0])


def spiral_demo(start, duration=3.0, n=150):
    """Demonstrations from a known curved, stable field (explicit Euler, so velocities are exact)."""
    dt = duration / (n - 1)
    x, xs, vs = np.array(start, dtype=float), [], []
    for _ in range(n):
        r = x - TARGET
        v = np.array([-1.2 * r[0] - 1.5 * r[1], 1.5 * r[0] - 1.2 * r[1] - 0.5 * np.sin(2 * r[0])])
        xs.append(x.copy())
        vs.append(v)
        x = x + dt * v
    return np.array(xs), np.array(vs)


@pytest.fixture(scope="module")
def seds_model():
    positions, velocities = zip(*[spiral_demo(s) for s in ([-3, 5], [-2, -1], [4, 6])])
    return lfd.fit_seds(positions, velocities, 4, target=TARGET, max_iter=200), positions, velocities


def test_all_random_starts_converge_to_the_target(seds_model):
    model, _, _ = seds_model
    report = lfd.check_stability(model, n_starts=100, seed=1)
    assert report.lyapunov_condition and report.lyapunov_decreasing
    assert report.n_converged == 100 and report.stable
    # far outside the demonstrations too
    starts = TARGET + np.random.default_rng(2).uniform(-50, 50, (100, 2))
    final = model.simulate(starts, dt=0.01, n_steps=3000)[-1]
    assert np.max(np.linalg.norm(final - TARGET, axis=1)) < 1e-3


def test_symmetric_parts_are_negative_definite(seds_model):
    model, _, _ = seds_model
    sym = 0.5 * (model.A + np.swapaxes(model.A, 1, 2))
    assert np.all(np.linalg.eigvalsh(sym) < 0)
    np.testing.assert_allclose(model.velocity(TARGET), 0.0, atol=1e-12)


def test_reproduces_the_demonstrated_velocities(seds_model):
    model, positions, velocities = seds_model
    X, V = np.vstack(positions), np.vstack(velocities)
    relative_error = np.mean(np.sum((model.velocity(X) - V) ** 2, axis=1)) / np.mean(np.sum(V ** 2, axis=1))
    assert relative_error < 0.01


def test_rejects_mismatched_demonstrations():
    x, v = spiral_demo([0, 0])
    with pytest.raises(lfd.LfdInputError, match="velocities"):
        lfd.fit_seds([x], [v[:-1]], 2)
    with pytest.raises(lfd.LfdInputError, match="same"):
        lfd.fit_seds([x, x], [v], 2)


def test_constructor_rejects_an_unstable_system(seds_model):
    model, _, _ = seds_model
    unstable = model.A.copy()
    unstable[0] = np.array([[0.1, 0.0], [0.0, -1.0]])
    with pytest.raises(lfd.LfdInputError, match=r"A\[0\]: A \+ A\^T must be negative definite"):
        lfd.SEDS(model.mixture, unstable, model.target)
    with pytest.raises(lfd.LfdInputError, match="target"):
        lfd.SEDS(model.mixture, model.A, [1.0, 2.0, 3.0])
    again = lfd.SEDS.from_dict(model.mixture, model.to_dict())
    np.testing.assert_array_equal(again.velocity(TARGET + 1), model.velocity(TARGET + 1))
