"""`studio.session.realtime.for_the_loop`: the loop's process set up for real time (collector off,
one CPU, SCHED_FIFO, idle CPUs quick to wake) and everything put back afterwards; what it cannot
do is said in a note that names why. The CPUs' sleep is read back from the kernel's own figure."""
import gc
import os
import struct

import pytest

from haptics import loop
from studio.session.realtime import for_the_loop

pytestmark = pytest.mark.xdist_group("realtime")  # (a held request keeps the other tests' CPUs awake too)


def _kernels_cpu_latency_us() -> int:
    with open(loop.CPU_LATENCY_DEVICE, "rb") as device:
        return struct.unpack("=i", device.read(4))[0]


def _may_request_cpu_latency() -> bool:
    return os.path.exists(loop.CPU_LATENCY_DEVICE) and os.access(loop.CPU_LATENCY_DEVICE, os.R_OK | os.W_OK)


def test_the_loop_is_set_up_for_real_time_and_put_back_after():
    policy, cpus = os.sched_getscheduler(0), os.sched_getaffinity(0)
    with for_the_loop() as setup:
        assert not gc.isenabled() and len(os.sched_getaffinity(0)) == 1
        if os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK != os.SCHED_FIFO:
            assert any("SCHED_FIFO not allowed" in note for note in setup.notes)
        if _may_request_cpu_latency():
            assert _kernels_cpu_latency_us() == 0  # every CPU now idles in a state it wakes from at once
            request = loop._cpu_latency_request
            assert not any(loop.CPU_LATENCY_DEVICE in note for note in setup.notes)
        else:
            request = None
            assert any(loop.CPU_LATENCY_DEVICE in note for note in setup.notes)
    assert gc.isenabled() and os.sched_getscheduler(0) == policy and os.sched_getaffinity(0) == cpus
    assert loop._cpu_latency_request is None
    if request is not None:
        with pytest.raises(OSError):  # withdrawn: the device this process held is closed
            os.fstat(request)


def test_idle_cpus_not_held_awake_says_which_device_and_why(monkeypatch, tmp_path):
    missing = tmp_path / "cpu_dma_latency"
    monkeypatch.setattr(loop, "CPU_LATENCY_DEVICE", str(missing))
    note = loop.hold_cpus_awake()
    assert str(missing) in note and "No such file" in note and loop._cpu_latency_request is None
    loop.let_cpus_sleep()  # nothing held: nothing to do, no error


def test_holding_twice_keeps_one_request():
    if not _may_request_cpu_latency():
        pytest.skip(f"{loop.CPU_LATENCY_DEVICE} is not this user's to open")
    try:
        assert loop.hold_cpus_awake() is None
        first = loop._cpu_latency_request
        assert loop.hold_cpus_awake() is None and loop._cpu_latency_request == first
    finally:
        loop.let_cpus_sleep()
    assert loop._cpu_latency_request is None


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one CPU: the recorder can only share the loop's")
def test_the_recorder_a_real_time_loop_starts_runs_beside_it_at_normal_priority(tmp_path):
    """It inherits the loop's pinning (and priority): on the loop's CPU at SCHED_FIFO, each chunk's
    work would hold the loop's ticks until done. Read back from the kernel for the live process."""
    from tasks import templates

    import studio.session as session_api
    from studio.session import record

    session = session_api.build(templates.make("drawer"))
    with for_the_loop() as setup:
        recorder = record.start(tmp_path / "s", session, {"mode": "practice"})  # returns once it is ready
        try:
            pid = recorder.recording.recorder_pid
            assert os.sched_getaffinity(pid).isdisjoint(os.sched_getaffinity(0))
            assert os.sched_getscheduler(pid) == os.SCHED_OTHER
            if not any("SCHED_FIFO" in note for note in setup.notes):
                assert os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
        finally:
            recorder.close("completed")


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one CPU: nowhere else to go")
def test_the_recorder_of_a_loop_at_normal_priority_stays_on_the_cpus_its_user_chose(tmp_path):
    from tasks import templates

    import studio.session as session_api
    from studio.session import record

    session = session_api.build(templates.make("drawer"))
    cpus = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cpus)})  # as `taskset -c` would, with no real-time set-up
    try:
        recorder = record.start(tmp_path / "s", session, {"mode": "practice"})
        try:
            assert os.sched_getaffinity(recorder.recording.recorder_pid) == {min(cpus)}
        finally:
            recorder.close("completed")
    finally:
        os.sched_setaffinity(0, cpus)
