"""Acceptance: each template runs 60 simulated seconds in practice with its virtual patient, who
acts only through a force at the handle; the goal's progress rises because of force and physics.
The same patient with the admittance removed (a rigid arm) or the contact removed (no task
rendered) makes no progress, so the progress is the admittance's and the rendered task's doing."""
import numpy as np
import pytest

from tasks import templates

import studio.session as session_api

TEMPLATES = ("painting_wall", "drawer", "crate_lift", "bar_lift", "treadmill_gait")
# how far each patient gets in 60 s at least (the drawer's ch. 5 patient cannot finish alone)
AT_LEAST = {"painting_wall": 0.5, "drawer": 0.1, "crate_lift": 0.25, "bar_lift": 1.0, "treadmill_gait": 0.5}
# when the removal variants are compared with the full session (the crate's first transfer takes ~25 s)
CHECK_AT_S = {"painting_wall": 12.0, "drawer": 12.0, "crate_lift": 30.0, "bar_lift": 12.0, "treadmill_gait": 12.0}


def _progress(session) -> float:
    return session.mean_progress()


@pytest.fixture(scope="module", params=TEMPLATES)
def practised(request):
    """(template, progress after CHECK_AT_S, progress after 60 s, the session)."""
    session = session_api.build(templates.make(request.param), mode="practice")
    early = {}

    def note(s):
        if "p" not in early and s.time >= CHECK_AT_S[request.param] - 1e-9:
            early["p"] = _progress(s)
    session.run(60.0, callback=note, every_s=1.0)
    return request.param, early["p"], _progress(session), session


@pytest.mark.slow
def test_sixty_seconds_of_practice_make_progress_through_force_alone(practised):
    name, early, final, session = practised
    assert final >= AT_LEAST[name], f"{name}: {final:.2f} of the goal after 60 s"
    assert final >= early
    assert session.loop.safety.tripped is None  # the patient worked within every safety limit
    state = session.loop.state
    assert np.all(np.isfinite(state.q)) and np.all(np.isfinite(session.loop.hand_wrench))
    # the patient only pushed: their force never exceeded what a person can give
    assert np.linalg.norm(session.primary.hand.force) <= session.primary.hand.abilities.strength + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("removed", ["admittance", "contact"])
def test_without_the_admittance_or_the_rendered_task_the_same_patient_gets_nowhere(practised, removed):
    name, early, _, _ = practised
    assert early > 0.05, f"{name}: the full session had progressed by {CHECK_AT_S[name]:g} s"
    session = session_api.build(templates.make(name), mode="practice", remove=(removed,))
    session.run(CHECK_AT_S[name])
    assert _progress(session) < 0.5 * early


def test_the_patient_acts_only_through_the_handle_wrench_the_sensor_measures():
    """After the tare, the processed hand force equals the virtual patient's force (base frame)
    within the filter's lag: nothing else pushes the arm."""
    session = session_api.build(templates.make("drawer"), mode="practice")
    forces, measured = [], []
    session.listeners.append(lambda s: (forces.append(s.sample.patient_force.copy()),
                                        measured.append(s.loop.hand_wrench[:3].copy())))
    session.run(3.0)
    forces, measured = np.array(forces[1000:]), np.array(measured[1000:])
    # the sensor sees the force one tick later, through a 30 Hz low-pass: compare slow parts
    assert np.allclose(np.mean(measured, axis=0), np.mean(forces, axis=0), atol=0.5)
    assert np.linalg.norm(np.mean(forces, axis=0)) > 5.0


def test_a_session_on_simulated_time_is_deterministic():
    def trace():
        session = session_api.build(templates.make("bar_lift"), mode="practice", seed=3)
        session.run(1.0)
        return session.loop.state.q.tobytes(), session.primary.bar.angle

    assert trace() == trace()


def test_bad_requests_name_the_field():
    task = templates.make("drawer")
    with pytest.raises(session_api.SessionError, match="mode"):
        session_api.build(task, mode="dance")
    with pytest.raises(session_api.SessionError, match="robot"):
        session_api.build(task, robot="tcp")
    with pytest.raises(session_api.SessionError, match="model"):
        session_api.build(task, mode="assist")
