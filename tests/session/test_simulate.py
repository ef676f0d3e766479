"""Headless runs on the session runtime (`studio.session.simulate`, what `rehab-studio simulate` and
the editor's Preview run): the summary, progress from the virtual patient's forces, an idle robot
holding still, and simulated time costing linearly (issue 15 item 13): the goal state keeps a fixed
size and the work per simulated second does not grow with the time already simulated."""

import sys
import types

import numpy as np
import pytest

from studio.session import SessionError
from studio.session.simulate import frames, session_for, simulate
from tasks import goals
from tasks.templates import make, names


CODE = (types.ModuleType, types.FunctionType, types.BuiltinFunctionType, types.MethodType)


def state_size(value, seen=None) -> int:
    """How many values an object holds: elements of its lists, tuples, dicts and arrays, and of
    the objects they hold, counted through instance attributes."""
    seen = set() if seen is None else seen
    if id(value) in seen or isinstance(value, (str, bytes, int, float, bool, type(None))):
        return 1
    seen.add(id(value))
    if isinstance(value, CODE) or type(value).__module__.split(".")[0] == "numba":
        return 1  # code, not state: a kernel module or compiled kernel an object keeps at hand
    if isinstance(value, np.ndarray):
        return value.size
    if isinstance(value, dict):
        return sum(state_size(v, seen) for v in value.values()) + len(value)
    if isinstance(value, (list, tuple, set)):
        return sum(state_size(v, seen) for v in value) + len(value)
    if hasattr(value, "__dict__"):
        return sum(state_size(v, seen) for k, v in vars(value).items() if k not in ("goal", "place"))
    return 1


def final_scenarios(name, seconds):
    last = None
    for last in frames(make(name), seconds, "scripted", every_s=seconds):
        pass
    return last.scenarios


@pytest.mark.slow
@pytest.mark.parametrize("name", names())
def test_goal_state_stays_the_same_size_however_long_the_run(name):
    """Sizes after 2 s (the humans at work, a roller's contact state allocated) and after 6 s."""
    session = session_for(make(name), "scripted")
    session.run(2.0)
    early = {gid: state_size(sc) for gid, sc in session.scenarios.items()}
    session.run(4.0)
    assert {gid: state_size(sc) for gid, sc in session.scenarios.items()} == early


def calls_per_chunk(session, seconds: float) -> int:
    """Python and C function calls made while the session runs `seconds` more: the work, counted."""
    count = [0]

    def profile(frame, event, arg):
        if event in ("call", "c_call"):
            count[0] += 1

    sys.setprofile(profile)
    try:
        session.run(seconds, every_s=seconds)
    finally:
        sys.setprofile(None)
    return count[0]


@pytest.mark.parametrize("name, mode", [("treadmill_gait", "idle"), ("bar_lift", "scripted")])
def test_work_per_simulated_second_does_not_grow_with_the_time_simulated(name, mode):
    session = session_for(make(name), mode)
    session.run(0.5)
    early = calls_per_chunk(session, 0.2)
    session.run(8.0)
    late = calls_per_chunk(session, 0.2)
    assert late == pytest.approx(early, rel=0.1), (early, late)


def test_the_call_count_sees_more_work():
    """The measure itself: twice the simulated time is about twice the calls."""
    session = session_for(make("treadmill_gait"), "idle")
    one, two = calls_per_chunk(session, 0.1), calls_per_chunk(session, 0.2)
    assert two == pytest.approx(2 * one, rel=0.1)


def test_a_frames_score_reads_the_state_and_does_not_rescan_samples(monkeypatch):
    """Scoring a frame never calls the series scorers (which walk every sample so far)."""
    from tasks import scoring

    scanned = []
    for name in ("drawer_open", "bar_hold", "crate_transfers", "gait_steps", "level_sequence", "swings"):
        original = getattr(scoring, name)
        monkeypatch.setattr(scoring, name, lambda *a, _o=original, _n=name, **k: (scanned.append(_n), _o(*a, **k))[1])
    for name in names():
        final_scenarios(name, 0.3)
    assert scanned == []


def test_state_size_sees_a_growing_series():
    """The measure itself: a tracker that kept every sample would be caught."""

    class Keeper:
        def __init__(self):
            self.values = []

    a, b = Keeper(), Keeper()
    a.values += [0.1] * 5
    b.values += [0.1] * 50
    assert state_size(b) > state_size(a)
    assert goals.names()  # the registry is populated


@pytest.mark.slow
@pytest.mark.parametrize("name", names())
def test_every_template_runs_idle_and_scripted_without_nan(name):
    task = make(name)
    for mode in ("idle", "scripted"):
        summary = simulate(task, 1.0, mode)
        assert not summary.nan and summary.mode == mode
        assert summary.steps == 1000 and summary.simulated_s == pytest.approx(1.0)  # 1 kHz ticks
        assert set(summary.goals) == {g["id"] for g in task.goals}
        assert all(0.0 <= g["progress"] <= 1.0 and isinstance(g["summary"], str) for g in summary.goals.values())


def test_painting_coverage_grows_from_the_patients_strokes():
    coverage = [f.scores["paint"].details["coverage"] for f in frames(make("painting_wall"), 6.0, every_s=1.5)]
    assert len(coverage) == 4
    assert all(b >= a for a, b in zip(coverage, coverage[1:])) and coverage[-1] > coverage[0]


def test_idle_painting_paints_nothing_and_holds_still():
    session = session_for(make("painting_wall"), "idle")
    start = None
    for frame in frames(session.task, 2.0, "idle", every_s=0.5, session=session):
        start = session.sample.tool_position.copy() if start is None else start
    assert frame.scores["paint"].details["coverage"] == 0.0
    assert np.linalg.norm(session.sample.tool_position - start) < 0.01


def test_seconds_and_mode_are_checked():
    task = make("drawer")
    with pytest.raises(SessionError, match="seconds"):
        simulate(task, -1.0)
    with pytest.raises(SessionError, match="mode"):
        simulate(task, 1.0, "dance")


def test_a_fallback_start_is_a_warning():
    task = make("painting_wall")
    task.data["objects"][1]["pose"]["pos"] = [2.0, 0.0, 0.5]
    summary = simulate(task, 0.2, "idle")
    assert any(w.startswith("home: default") for w in summary.warnings), summary.warnings
