"""The goal-type registry: a toy goal type registered from this test module at run time validates,
compiles, tracks, scores and appears in the editor's goal form; the live trackers agree with the
pure scorers on the same samples and keep a fixed-size state."""

from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

import tasks
from tasks import goals, scoring
from tasks.compile import compile_task
from tasks.goals import FieldHint, GoalSpec, GoalState, GoalType, SceneNeeds, Tracker
from tasks.schema_blocks import num
from tasks.templates import make


@dataclass(frozen=True)
class ReachHeight(GoalSpec):
    min_height_m: float


class HeightTracker(Tracker):
    """The highest the tool's working point has been."""

    def __init__(self, goal, scene):
        super().__init__(goal)
        self.reset()

    def reset(self):
        self.best = 0.0

    def update(self, state, t):
        self.best = max(self.best, float(state.tool_pos[2]))

    def score(self):
        return scoring.GoalScore(min(1.0, self.best / self.goal.min_height_m), self.best >= self.goal.min_height_m,
                                 {"highest_m": self.best})


class ReachHeightType(GoalType):
    name = "reach_height"
    title = "Raise the tool"
    spec = ReachHeight
    properties = {"min_height_m": num(exclusive_min=0, maximum=3.0, description="height to reach [m]")}
    required = ("min_height_m",)
    needs = SceneNeeds()
    form = {"min_height_m": FieldHint("height [m]")}
    defaults = {"min_height_m": 1.0}
    id_stem = "raise"

    def tracker(self, goal, scene):
        return HeightTracker(goal, scene)

    def describe(self, goal, score):
        return f"tool raised to {100 * score['highest_m']:.0f} cm of {100 * goal.min_height_m:.0f} cm"


@pytest.fixture
def toy():
    goals.register(ReachHeightType())
    yield
    goals.unregister("reach_height")


def with_toy_goal(height_m) -> dict:
    doc = make("bar_lift").to_json()
    doc["goals"] = [{"id": "raise", "type": "reach_height", "min_height_m": height_m}]
    return doc


def test_a_toy_goal_type_validates_compiles_tracks_and_scores(toy):
    assert "reach_height" in tasks.schema.GOAL_TYPES and "reach_height" in tasks.schema.GOAL_SCHEMAS
    assert tasks.validation_errors(with_toy_goal(5.0)) == [("goals[0].min_height_m", "must be <= 3")]
    task = tasks.Task.from_json(with_toy_goal(2.0))
    assert type(task.spec.goals[0]) is ReachHeight and tasks.dumps(task.spec.to_json()) == tasks.dumps(task)
    scene = compile_task(task)
    # the scene stepped with the arm's servos holding the start, the toy's tracker fed each step
    data = scene.make_data()
    tracker = goals.make_trackers(scene)["raise"]
    state = goals.GoalState(scene.model, data)
    for _ in range(150):
        mujoco.mj_step(scene.model, data)
        state.tool_pos[:] = data.site_xpos[scene.ids.tcp_site]
        tracker.update(state, float(data.time))
    scored = tracker.score().to_json()
    goal = {"type": "reach_height", **scored, "summary": goals.goal_type("reach_height").describe(task.spec.goals[0], scored)}
    # independent: MuJoCo's forward kinematics of the start, by the tool site's name (the arm holds it)
    start_height = float(scene.make_data().site_xpos[scene.model.site("tool/grasp/grip").id][2])
    assert scene.resolved.tool_site == "tool/grasp/grip"
    assert goal["type"] == "reach_height" and goal["highest_m"] == pytest.approx(start_height, abs=0.02)
    assert goal["progress"] == pytest.approx(start_height / 2.0, abs=0.01) and not goal["done"]
    assert goal["summary"] == f"tool raised to {100 * goal['highest_m']:.0f} cm of 200 cm"


def test_without_the_toy_its_goals_are_refused(toy):
    goals.unregister("reach_height")
    assert ("goals[0].type", "must be one of " + ", ".join(goals.names())) in tasks.validation_errors(with_toy_goal(1.0))
    goals.register(ReachHeightType())
    assert tasks.validation_errors(with_toy_goal(1.0)) == []


def test_the_toy_goal_appears_in_the_editors_goal_form(toy, tmp_path):
    from studio.editor.server import EditorServer
    from studio.editor.session import EditorSession
    from studio.editor.storage import TaskFolder

    session = EditorSession(TaskFolder(tmp_path), make("bar_lift"), None, autosave_delay_s=None)
    server = EditorServer(session, host="127.0.0.1", port=0).start()
    try:
        panel = server.app.goals
        assert "reach_height" in panel.kind.options
        session.select(None)
        panel.add("reach_height")  # needs no object
        goal = session.task.goals[-1]
        assert goal == {"id": "raise", "type": "reach_height", "min_height_m": 1.0}
        panel.refresh()
        form = panel.forms["raise"]["inputs"]
        assert list(form) == ["min_height_m"] and form["min_height_m"].label == "height [m]"
        assert "at most 3" in form["min_height_m"].hint
        form["min_height_m"].value = 4.0
        panel.apply("raise")
        assert "goals[1].min_height_m: must be <= 3" in panel.forms["raise"]["error"].content
    finally:
        server.stop()


# ---------------------------------------------------------------- trackers against the pure scorers

class FakeData:
    def __init__(self, nq=1, nbody=2):
        self.qpos = np.zeros(nq)
        self.xpos = np.zeros((nbody, 3))


def _scene_for(name):
    return compile_task(make(name))


def test_trackers_agree_with_the_scorers_on_the_same_samples():
    """Random walks through each tracker and through the pure scorer give the same score."""
    rng = np.random.default_rng(3)
    t = np.arange(2000) * 0.01
    drawer = _scene_for("drawer")
    bar = _scene_for("bar_lift")
    crate = _scene_for("crate_lift")
    gait = _scene_for("treadmill_gait")
    cases = []
    opening = np.clip(np.cumsum(rng.normal(0, 0.01, len(t))), -0.05, 0.3)
    goal = drawer.spec.goals[0]
    cases.append((drawer, goal, "qpos", drawer.goals[goal.id].joint_qpos[0], opening,
                  scoring.drawer_open(opening, goal.min_distance_m)))
    angle = np.cumsum(rng.normal(0, 0.02, len(t))) * 0.3
    goal = bar.spec.goals[0]
    adr = bar.model.jnt_qposadr[goal_hinge(bar, goal)]
    cases.append((bar, goal, "qpos", adr, angle,
                  scoring.bar_hold(t, angle, goal.angle_rad, goal.tolerance_rad, goal.seconds)))
    goal = crate.spec.goals[0]
    lo, hi = crate.resolved.level_height(goal.from_level), crate.resolved.level_height(goal.to_level)
    height = np.where((t // 1.5) % 2 == 0, lo, hi) + rng.normal(0, 0.01, len(t))
    cases.append((crate, goal, "xpos", crate.ids.bodies[goal.object], height,
                  scoring.crate_transfers(t, height, lo, hi, goal.repetitions)))
    for scene, goal, field, index, series, expected in cases:
        tracker = goals.goal_type(goal.type).tracker(goal, scene)
        state = GoalState(scene.model, FakeData(scene.model.nq, scene.model.nbody))
        for ti, value in zip(t, series):
            if field == "qpos":
                state.data.qpos[index] = value
            else:
                state.data.xpos[index, 2] = value
            tracker.update(state, float(ti))
        assert tracker.score().to_json() == expected.to_json(), goal.type
    # gait: both toes, scored on the affected one (left)
    goal = gait.spec.goals[0]
    toes = np.clip(np.sin(t[:, None] * 4 + [0, 1.5]) * 0.06 + rng.normal(0, 0.003, (len(t), 2)), 0, None)
    tracker = goals.goal_type(goal.type).tracker(goal, gait)
    state = GoalState(gait.model, FakeData())
    for ti, row in zip(t, toes):
        state.toe_heights_m[:] = row
        tracker.update(state, float(ti))
    expected = scoring.gait_steps(toes[:, 0], goal.steps, goal.min_toe_clearance_m)
    assert tracker.score().to_json() == pytest.approx(expected.to_json())
    tracker.reset()
    assert tracker.score().progress == 0.0


def goal_hinge(scene, goal):
    from tasks.goals.bar_hold import hinge_joint

    return hinge_joint(scene, goal)


def test_one_sample_paint_matches_the_array_path():
    """`CoverageGrid.paint` (the tracker's per-tick path) paints exactly the cells `add` paints."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        size = rng.uniform(0.1, 1.0, 2)
        footprint = rng.uniform(0.005, 0.2, 2)
        u, v = rng.uniform(-0.7, 0.7, 2) * size
        one, many = scoring.CoverageGrid(size, footprint), scoring.CoverageGrid(size, footprint)
        one.paint(float(u), float(v))
        many.add([[u, v]], [1.0], 0.5)
        assert np.array_equal(one.painted, many.painted)


def test_a_cached_spec_follows_the_registry(toy):
    task = tasks.Task.from_json(with_toy_goal(1.0))
    assert task.spec.goals[0].type == "reach_height"
    goals.unregister("reach_height")
    with pytest.raises(tasks.TaskValidationError) as refused:
        task.validate()
    assert "goals[0].type" in [path for path, _ in refused.value.errors]
    goals.register(ReachHeightType())
    assert task.validate().spec.goals[0].min_height_m == 1.0


def test_the_paint_sensor_sees_what_the_contacts_say():
    """Independent: MuJoCo's own contact list (`mj_contactForce` of each tool-face contact) gives the
    press and the force-weighted point the paint tracker reads from its contact sensor."""
    import mujoco

    from studio.session.simulate import frames
    from tasks.goals.paint_coverage import CONTACT_SIZE

    scene = compile_task(make("painting_wall"))
    model, targets = scene.model, scene.goals["paint"]
    tool, face = set(scene.ids.tool_geoms.tolist()), set(targets.geom_ids.tolist())
    normal_axis = None
    compared = 0
    wrench = np.zeros(6)
    data = scene.make_data()
    for frame in frames(make("painting_wall"), 6.0, "scripted", every_s=0.02):
        # the arm where the session's virtual patient moved it, and MuJoCo's contacts of the scene there
        data.qpos[:] = frame.data.qpos
        mujoco.mj_forward(model, data)
        if normal_axis is None:
            normal_axis = data.site_xmat[targets.site_ids[0]].reshape(3, 3)[:, 2]
        press, point = 0.0, np.zeros(3)
        for i in range(data.ncon):
            g1, g2 = data.contact.geom[i]
            if (g1 in tool and g2 in face) or (g2 in tool and g1 in face):
                mujoco.mj_contactForce(model, data, i, wrench)
                press += abs(wrench[0])
                point += abs(wrench[0]) * data.contact.pos[i]
        found, *force, px, py, pz = data.sensordata[targets.sensor_adrs[0]:targets.sensor_adrs[0] + CONTACT_SIZE]
        assert (found > 0) == (press > 0), frame.time
        if press > 1.0:
            assert abs(np.dot(force, normal_axis)) == pytest.approx(press, rel=0.05)
            assert np.linalg.norm(point / press - [px, py, pz]) < 0.01
            compared += 1
    assert compared > 20


def test_paint_from_a_rendered_contact():
    """A runtime that renders contact itself (a session: `simulated=False`) paints where the tool's
    working point presses along the face's normal, and not when it presses too lightly."""
    scene = compile_task(make("painting_wall"))
    goal = scene.spec.goals[0]
    tracker = goals.goal_type(goal.type).tracker(goal, scene)
    data = scene.make_data()
    state = GoalState(scene.model, data, simulated=False)
    site = scene.goals["paint"].site_ids[0]
    rot, origin = data.site_xmat[site].reshape(3, 3), data.site_xpos[site]
    state.tool_pos[:] = origin + rot @ [0.1, -0.2, 0.0]  # on the face, 10 cm along u, 20 cm down v
    state.tool_force[:] = -rot[:, 2] * (goal.min_force_n / 2)
    tracker.update(state, 0.0)
    assert not tracker.grid.painted.any()
    state.tool_force[:] = -rot[:, 2] * (2 * goal.min_force_n)
    tracker.update(state, 0.001)
    rows, cols = np.nonzero(tracker.grid.painted)
    u, v = tracker.grid._u[cols], tracker.grid._v[rows]
    assert abs(u.mean() - 0.1) < 0.01 and abs(v.mean() + 0.2) < 0.01
