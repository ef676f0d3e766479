"""The real-time mode's lateness report on an injected clock: known wake-up delays and a tick that
overruns give the p50/p99/max and overrun count they must."""
from types import SimpleNamespace

import numpy as np
import pytest

import haptics.loop as loop_module
from haptics.loop import Scheduler


class FakeClock:
    """perf_counter for the scheduler; waiting lands on the target plus a scripted wake-up delay."""

    def __init__(self, wake_delays_s):
        self.now, self.delays = 1000.0, iter(wake_delays_s)

    def wait_until(self, target):
        self.now = max(self.now, target) + next(self.delays)


def run_on(monkeypatch, clock, task, seconds=1.0):
    monkeypatch.setattr(loop_module, "time", SimpleNamespace(perf_counter=lambda: clock.now))
    monkeypatch.setattr(loop_module, "wait_until", clock.wait_until)
    sched = Scheduler(1000.0)
    sched.add("haptic", 1000.0, task)
    return sched.run(seconds, realtime=True), sched


def test_percentiles_of_known_wake_up_delays(monkeypatch):
    delays_us = np.random.default_rng(0).permutation(1000)  # each tick late by a distinct 0..999 us
    report, sched = run_on(monkeypatch, FakeClock(delays_us * 1e-6), lambda t: None)
    assert report.ticks == 1000 == sched.tick
    # linear interpolation between order statistics: p50 of 0..999 is 499.5, p99 is 989.01
    assert report.p50_s == pytest.approx(499.5e-6, abs=1e-9)
    assert report.p99_s == pytest.approx(989.01e-6, abs=1e-9)
    assert report.max_s == pytest.approx(999e-6, abs=1e-9)
    assert report.overruns == 0


def test_an_overrunning_tick_delays_the_next_ones_until_the_schedule_catches_up(monkeypatch):
    clock = FakeClock([0.0] * 1000)
    starts = []

    def task(t):
        starts.append(clock.now)
        if round(t * 1000) == 500:
            clock.now += 3.5e-3  # this tick's work takes 3.5 periods

    report, _ = run_on(monkeypatch, clock, task)
    late = np.array(starts) - (starts[0] + np.arange(1000) * 1e-3)
    np.testing.assert_allclose(late[501:504], [2.5e-3, 1.5e-3, 0.5e-3], atol=1e-9)  # back-to-back catch-up
    assert np.all(np.abs(np.delete(late, [501, 502, 503])) < 1e-9)  # the schedule itself does not slip
    assert report.max_s == pytest.approx(2.5e-3, abs=1e-9) and report.overruns == 2  # 2.5 and 1.5 ms > 1 period
    assert report.p50_s == pytest.approx(0.0, abs=1e-9) and report.p99_s == pytest.approx(0.0, abs=1e-9)
