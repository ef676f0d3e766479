"""A running session's difficulty level changed at a tick boundary (`studio.session.difficulty.set_difficulty`):
the rendered force follows the new level's stiffness (Hooke, analytically), the safety limits
and goal thresholds follow its loads and geometry, the live state carries on without a jump, and
a level the task doesn't define or the patient's limits don't allow is refused, naming both."""
import numpy as np
import pytest

from haptics.contact import ToolState
from haptics.safety import LimitSet
from tasks import templates
from tasks.editing import TaskEditor

import studio.session as session_api
from studio.session.difficulty import RAMP_S, Crossfade, active_level, set_difficulty
from studio.session.runtime import PERSON_PUSH_N, SessionError


def _with_levels(name: str, **levels) -> object:
    editor = TaskEditor(templates.make(name))
    for level, overrides in levels.items():
        editor.set_difficulty(level, overrides)
    return editor.task


def _pressed_force(element, depth_m: float) -> np.ndarray:
    """The force of a fresh touch at `depth_m` into the element's surface, the tool at rest."""
    q, n, _ = element.surface.closest(element.surface.center)
    element.reset()
    x = q + n * (element.tool_radius - depth_m)
    return element.render(ToolState(x, np.zeros(3)))


@pytest.fixture(scope="module")
def painting():
    task = _with_levels("painting_wall", hard={"wall": {"stiffness_n_per_m": 6000.0}},
                        closer={"wall": {"thickness_m": 0.08}})
    session = session_api.build(task)
    session.run(4.0)  # the roller is on the wall and pressing
    return session


def test_the_rendered_force_for_a_penetration_follows_the_new_levels_stiffness(painting):
    s = painting
    live = s.scenarios["paint"].elements[0]
    before = _pressed_force(live, 0.004)
    assert np.linalg.norm(before) == pytest.approx(3000.0 * 0.004, rel=1e-9)
    change = set_difficulty(s, "hard")
    assert change["from"] == "standard" and change["to"] == "hard" and active_level(s.task) == "hard"
    assert isinstance(s.loop.renderer.elements[0], Crossfade)
    s.run(RAMP_S + 0.05)
    assert s.loop.renderer.elements[0] is live  # the crossfade is done and gone
    after = _pressed_force(live, 0.004)
    assert np.linalg.norm(after) == pytest.approx(6000.0 * 0.004, rel=1e-9)  # F = k d at the new k
    assert s.task.data["difficulty"]["active"] == "hard"


def test_a_face_moved_onto_the_tool_pushes_it_out_along_the_ramp_without_a_kick(painting):
    s = painting
    set_difficulty(s, "standard")
    s.run(RAMP_S + 0.5)  # pressing again at the standard wall
    live = s.scenarios["paint"].elements[0]
    assert live.in_contact
    old_face = live.surface
    forces = []
    s.listeners.append(lambda session: forces.append(session.loop.contact_wrench[:3].copy()))
    s.run(0.05)
    set_difficulty(s, "closer")  # the face 25 mm nearer: the tool is suddenly deep inside it
    q, n, sd = live.surface.closest(s.sample.tool_position)
    inside = live.tool_radius - sd
    assert live.surface is not old_face and inside > 0.02
    s.run(RAMP_S + 0.1)
    steps = np.linalg.norm(np.diff(np.asarray(forces), axis=0), axis=1)
    kick = live.stiffness * inside  # what starting the proxy on the surface at once would give
    assert steps.max() < 0.25 * kick, f"largest force step {steps.max():.1f} N vs a {kick:.1f} N kick"
    q, n, sd = live.surface.closest(live.proxy)
    assert sd == pytest.approx(live.tool_radius, abs=1e-9)  # the proxy on the new surface


@pytest.fixture(scope="module")
def drawer():
    session = session_api.build(templates.make("drawer"), patient_limits=LimitSet(max_force_n=150.0, source="patient"))
    session.run(3.0)
    return session


def test_safety_limits_follow_the_levels_loads_and_the_drawer_keeps_its_opening(drawer):
    s = drawer
    assert s.loop.safety.limits.max_force_n == pytest.approx(PERSON_PUSH_N)  # light: 1.5 x 31 N < 100 N
    opening = s.scenarios["open"].opening()
    set_difficulty(s, "heavy")
    heavy = 200.0 * 0.3 + 8.0  # return spring at full travel + rail friction (N)
    assert s.loop.safety.limits.max_force_n == pytest.approx(1.5 * heavy)  # above a push, below the patient
    dynamics = s.scenarios["open"].drawer.dynamics
    assert dynamics.params.stiffness == 200.0 and dynamics.params.static_friction == 8.0
    assert s.scenarios["open"].opening() == pytest.approx(opening, abs=1e-12)  # state kept


def test_a_level_the_task_lacks_or_the_patient_cannot_do_is_refused_naming_both(drawer):
    s = drawer
    with pytest.raises(SessionError, match=r"difficulty: the task has no level 'brutal' \(levels: heavy, light, loaded\)"):
        set_difficulty(s, "brutal")
    strict = session_api.build(templates.make("drawer"), patient_limits=LimitSet(max_force_n=50.0, source="patient"))
    with pytest.raises(SessionError, match=r"task needs 68 N, the patient's limit is 50 N"):
        set_difficulty(strict, "heavy")
    assert active_level(strict.task) == "light"  # nothing changed


def test_goal_thresholds_follow_the_levels_geometry_and_the_count_is_kept():
    task = _with_levels("crate_lift", high={"table": {"height_m": 0.9}})
    s = session_api.build(task)
    s.run(0.2)
    tracker = s.scenarios["lift"].tracker
    tracker.count = 2
    heights = dict(tracker.visits.levels)
    set_difficulty(s, "high")
    raised = dict(tracker.visits.levels)
    assert raised["to"] == pytest.approx(heights["to"] + 0.15)  # the table top 15 cm higher
    assert raised["from"] == pytest.approx(heights["from"]) and tracker.count == 2
