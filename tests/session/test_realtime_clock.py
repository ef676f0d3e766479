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


def test_the_periods_let_go_are_told_at_the_wait_that_let_them_go():
    fake = FakeTime()
    clock = clock_on(fake, skip_missed=True)
    clock.wait()
    assert clock.missed == 0
    fake.stall(0.0075)
    clock.wait()
    assert clock.missed == 6 and clock.skipped == 6
    clock.wait()
    assert clock.missed == 0 and clock.skipped == 6


def test_a_stall_let_go_counts_as_the_late_ticks_it_would_have_run():
    """`Session.note_lateness(late, missed)`: a long stall trips late_ticks as its ticks back to back
    would (each one period less late), a short one does not; the log holds the tick that ran."""
    import studio.session as session_api
    from tasks import templates

    for stall_ms, trips in ((6.0, False), (30.0, True)):
        session = session_api.build(templates.make("bar_lift"))
        safety = session.loop.safety
        late = stall_ms * 1e-3 - DT
        session.note_lateness(late, int(late / DT))
        assert (safety.tripped == "late_ticks") is trips
        assert session.lateness_log == [late]
        if not trips:  # caught up by its last period (under 1 ms late): the run starts afresh after it
            for _ in range(safety.limits.max_late_ticks - 1):
                session.note_lateness(0.002)
            assert safety.tripped is None
            session.note_lateness(0.002)
            assert safety.tripped == "late_ticks"
        session.close()
