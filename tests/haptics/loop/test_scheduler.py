"""The multi-rate scheduler: exact explicit time, deterministic, real-time lateness report."""
import math
from fractions import Fraction

import pytest

from haptics.loop import LatenessReport, Scheduler


@pytest.mark.parametrize("command_rate", [125.0, 250.0, 500.0, 1000.0])
def test_rates_and_times_are_exact_on_simulated_time(command_rate):
    sched = Scheduler(1000.0)
    log = {"haptic": [], "command": [], "tracker": [], "ar": []}
    for name, rate in (("haptic", 1000.0), ("command", command_rate), ("tracker", 30.0), ("ar", 60.0)):
        sched.add(name, rate, lambda t, name=name: log[name].append(t))
    sched.run(2.0)
    assert len(log["haptic"]) == 2000 and log["haptic"][1234] == 1.234
    assert len(log["command"]) == 2.0 * command_rate
    period_ticks = int(1000 / command_rate)
    assert log["command"][:3] == [0.0, period_ticks / 1000, 2 * period_ticks / 1000]
    # 30 Hz on a 1 kHz grid: each run on the first tick at or after k/30 (exact rationals).
    expected = [math.ceil(Fraction(1000 * k, 30)) / 1000 for k in range(60)]
    assert log["tracker"] == expected
    assert len(log["ar"]) == 120


@pytest.mark.parametrize("base", [1000.0, 1024.0, 2000.0])
def test_every_rate_runs_on_the_first_tick_at_or_after_each_k_over_rate(base):
    # whole ratios (1 kHz, 125 Hz, 10 Hz, ...) take a shortcut, the others the ceil: both must give
    # the exact rational schedule, computed here with Fractions of the floats given
    rates = [base, base / 2, base / 8, 125.0, 100.0, 30.0, 7.0, 333.0, 1.0]
    sched, ticks = Scheduler(base), [[] for _ in rates]
    for i, rate in enumerate(rates):
        sched.add(f"r{i}", rate, lambda t, i=i: ticks[i].append(sched.tick), offset_ticks=i)
    sched.run(3.0)
    n = int(round(3.0 * base))
    for i, rate in enumerate(rates):
        expected = [i + math.ceil(Fraction(base) * k / Fraction(rate)) for k in range(int(3.0 * rate) + 2)]
        assert ticks[i] == [tick for tick in expected if tick < n], rate


def test_same_tick_tasks_run_in_the_order_added_and_runs_are_deterministic():
    def trace():
        sched, order = Scheduler(1000.0), []
        sched.add("a", 1000.0, lambda t: order.append(("a", t)))
        sched.add("b", 125.0, lambda t: order.append(("b", t)))
        sched.run(0.05)
        return order
    first = trace()
    assert first[:3] == [("a", 0.0), ("b", 0.0), ("a", 0.001)]
    assert first == trace()


def test_tasks_added_later_start_on_the_current_tick():
    sched, seen = Scheduler(1000.0), []
    sched.run(0.010)
    sched.add("late", 500.0, seen.append)
    sched.run(0.004)
    assert seen == [0.010, 0.012]


def test_offset_tasks_keep_their_rate_and_never_share_a_tick():
    sched, ticks = Scheduler(1000.0), {"goals": [], "markers": [], "progress": []}
    for name, rate, offset in (("goals", 100.0, 0), ("markers", 100.0, 3), ("progress", 10.0, 5)):
        sched.add(name, rate, lambda t, name=name: ticks[name].append(round(t * 1000)), offset_ticks=offset)
    sched.run(1.0)
    assert ticks["goals"] == list(range(0, 1000, 10))
    assert ticks["markers"] == list(range(3, 1000, 10))
    assert ticks["progress"] == list(range(5, 1000, 100))
    assert not set(ticks["goals"]) & set(ticks["markers"]) and not set(ticks["markers"]) & set(ticks["progress"])


def test_bad_rates_are_refused():
    sched = Scheduler(1000.0)
    with pytest.raises(ValueError, match=r"tasks\[x\].rate_hz"):
        sched.add("x", 2000.0, print)
    with pytest.raises(ValueError, match=r"tasks\[y\].offset_ticks"):
        sched.add("y", 10.0, print, offset_ticks=-1)
    with pytest.raises(ValueError, match="base_rate_hz"):
        Scheduler(0)


def test_realtime_mode_runs_every_tick_and_reports_lateness():
    sched, count = Scheduler(1000.0), []
    sched.add("haptic", 1000.0, count.append)
    report = sched.run(0.2, realtime=True)
    assert isinstance(report, LatenessReport) and report.ticks == 200 == len(count)
    assert 0 <= report.p50_s <= report.p99_s <= report.max_s
    assert count[-1] == pytest.approx(0.199)
