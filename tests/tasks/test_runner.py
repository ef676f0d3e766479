"""Simulated time costs linearly (issue 15 item 13): the goal trackers keep a state of fixed size, so
neither a tick nor a frame's scoring grows with the time already simulated."""

import numpy as np
import pytest

from tasks import goals
from tasks.compile import compile_task
from tasks.runner import frames
from tasks.templates import make, names


def state_size(value, seen=None) -> int:
    """How many values an object holds: elements of its lists, tuples, dicts and arrays, and of
    the objects they hold, counted through instance attributes."""
    seen = set() if seen is None else seen
    if id(value) in seen or isinstance(value, (str, bytes, int, float, bool, type(None))):
        return 1
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        return value.size
    if isinstance(value, dict):
        return sum(state_size(v, seen) for v in value.values()) + len(value)
    if isinstance(value, (list, tuple, set)):
        return sum(state_size(v, seen) for v in value) + len(value)
    if hasattr(value, "__dict__"):
        return sum(state_size(v, seen) for k, v in vars(value).items() if k != "goal")
    return 1


def final_trackers(scene, seconds):
    last = None
    for last in frames(scene, seconds, "scripted", every=100):
        pass
    return last.trackers


@pytest.mark.parametrize("name", names())
def test_tracker_state_stays_the_same_size_however_long_the_run(name):
    scene = compile_task(make(name))
    short = final_trackers(scene, 0.5)
    long = final_trackers(scene, 4.0)
    assert short.keys() == long.keys()
    for goal_id in short:
        assert state_size(long[goal_id]) == state_size(short[goal_id]), goal_id


def test_a_frames_score_reads_the_state_and_does_not_rescan_samples(monkeypatch):
    """Scoring a frame never calls the series scorers (which walk every sample so far)."""
    from tasks import scoring

    scanned = []
    for name in ("drawer_open", "bar_hold", "crate_transfers", "gait_steps", "level_sequence", "swings"):
        original = getattr(scoring, name)
        monkeypatch.setattr(scoring, name, lambda *a, _o=original, _n=name, **k: (scanned.append(_n), _o(*a, **k))[1])
    for name in names():
        final_trackers(compile_task(make(name)), 0.5)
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
