"""`studio.session.realtime.realtime_clock` on a clock the test moves: the ticks a stall owes run
back to back (a session's time counts its ticks), or with `skip_missed` they are let go and the
next tick waits for its own time (the approach's path, set in real time)."""
import pytest

from studio.session.realtime import realtime_clock

DT = 0.001


class FakeTime:
    """perf_counter's stand-in: only sleeping (wait_until) and `stall` move it."""

    def __init__(self, start: float = 100.0):
        self.now = start

    def wait_until(self, target: float) -> None:
        self.now = max(self.now, target)

    def stall(self, seconds: float) -> None:
        self.now += seconds


def clock_on(fake, **options) -> realtime_clock:
    clock = realtime_clock(DT, **options)
    clock.start, clock._now, clock._wait_until = fake.now, lambda: fake.now, fake.wait_until
    return clock


def test_on_time_every_tick_wakes_at_its_period():
    fake = FakeTime()
    for skip in (False, True):
        clock = clock_on(fake, skip_missed=skip)
        start = fake.now
        for k in range(1, 50):
            assert clock.wait() == 0.0
            assert clock.i == k and fake.now == pytest.approx(start + (k - 1) * DT)
        assert clock.skipped == 0


def test_behind_the_clock_the_owed_ticks_run_back_to_back_by_default():
    fake = FakeTime()
    clock = clock_on(fake)
    clock.wait()
    fake.stall(0.0055)
    lateness = [clock.wait() for _ in range(7)]
    # the ticks due at 1..5 ms all woke at 5.5 ms, one after the other (no sleep); the 6 ms one on time
    assert lateness == pytest.approx([0.0045, 0.0035, 0.0025, 0.0015, 0.0005, 0.0, 0.0], abs=1e-12)
    assert fake.now == pytest.approx(100.007)
    assert clock.skipped == 0


def test_with_skip_missed_a_stall_lets_its_periods_go_and_the_next_tick_waits_for_its_time():
    fake = FakeTime()
    clock = clock_on(fake, skip_missed=True)
    clock.wait()
    fake.stall(0.0055)
    late = clock.wait()
    assert late == pytest.approx(0.0045)  # the tick due at 1 ms woke at 5.5 ms
    assert clock.skipped == 4 and clock.i * DT == pytest.approx(0.006)  # the path's time: where the wall clock is
    woke = fake.now
    assert clock.wait() == 0.0 and fake.now == pytest.approx(100.006)  # slept to the next period
    assert fake.now > woke
    assert clock.wait() == 0.0 and fake.now == pytest.approx(100.007)
