"""A recorder process killed mid-session is replaced: the owner notices (`Recording.supervise`), a
new recorder goes on from the ring's read position into a new segment file, and the session reads
as one continuous stream (no tick missing but the counted drops), marked in the events and the
summary."""

import os
import signal
import time

import numpy as np

from studio.recording import SignalSpec, open_session, start_recording
from studio.recording import folder as files
from studio.recording.exports import export
from studio.recording.reading import read_signals
from studio.recording.recorder import McapSink
from studio.recording.ring import RECORDER_STATE, RecorderState
from studio.recording.signals import channels

SPECS = [SignalSpec("robot.position", 3, "m"), SignalSpec("sensor.wrench", 6, "N")]


def _rows(k0, n):
    k = np.arange(k0, k0 + n)
    return k * 1e-3, np.sin(k[:, None] * 1e-3 + np.arange(9))


def _kill_recorder(rec):
    os.kill(rec.recorder_pid, signal.SIGKILL)
    rec._process.wait()


def _wait(predicate, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.002)


def _wait_ready(rec, timeout=30.0):
    deadline = time.monotonic() + timeout
    while int(rec._views.counters[RECORDER_STATE]) != RecorderState.READY:
        assert time.monotonic() < deadline and rec.recorder_alive, "the recorder did not start"
        time.sleep(0.005)


def test_a_killed_recorder_is_replaced_and_nothing_the_ring_held_is_lost(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {})
    writer = rec.writer()
    written = 0
    for _ in range(3):  # write, kill the recorder whatever it has written so far, write on, replace it
        for t, row in zip(*_rows(written, 700)):
            assert writer.write(t, row)
        written += 700
        _kill_recorder(rec)
        for t, row in zip(*_rows(written, 300)):  # while no recorder runs: the ring keeps them
            assert writer.write(t, row)
        written += 300
        assert rec.supervise() and rec.recorder_alive
        _wait_ready(rec)
    summary = rec.close()
    assert summary.closed_cleanly and summary.ticks == written and summary.dropped == 0

    session = open_session(tmp_path / "s")
    t, position = session.signal("robot.position")
    expected_t, expected = _rows(0, written)
    np.testing.assert_allclose(t, expected_t, atol=1e-9)  # every tick once, in order
    np.testing.assert_array_equal(position, expected[:, :3])
    np.testing.assert_array_equal(session.signal("sensor.wrench")[1], expected[:, 3:])
    assert session.summary["segments"] == ["signals.mcap", "signals.1.mcap", "signals.2.mcap", "signals.3.mcap"]
    assert session.summary["recorder_restarts"] == 3
    faults = session.events("fault")
    assert [f.payload["reason"] for f in faults] == ["recorder_lost"] * 3
    assert [f.payload["segment"] for f in faults] == [0, 1, 2] and all(f.payload["restarted"] for f in faults)
    resumed = session.events("recording.resumed")
    assert [e.payload["file"] for e in resumed] == ["signals.1.mcap", "signals.2.mcap", "signals.3.mcap"]
    assert [e.payload["rows_dropped_total"] for e in resumed] == [0, 0, 0]
    # what learn and compare read: the export holds the one stream too
    csv = export(tmp_path / "s", "csv", tmp_path / "s.csv").path
    exported = np.loadtxt(csv, delimiter=",", skiprows=1)
    np.testing.assert_allclose(exported[:, 0], expected_t, atol=1e-9)
    np.testing.assert_allclose(exported[:, 1:4], expected[:, :3], rtol=1e-12)


def test_rows_the_full_ring_refused_while_no_recorder_ran_are_counted_and_marked(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {}, capacity=256)
    writer = rec.writer()
    t, rows = _rows(0, 2000)
    for ti, row in zip(t[:200], rows[:200]):
        assert writer.write(ti, row)
    _kill_recorder(rec)
    accepted = [writer.write(ti, row) for ti, row in zip(t[200:1200], rows[200:1200])]
    stored_before = int(rec._views.counters[1])  # the dead recorder's read position (tail)
    room = 256 - (200 - stored_before)
    assert accepted == [True] * room + [False] * (1000 - room) and writer.dropped == 1000 - room
    rec.supervise()
    _wait_ready(rec)
    for k in range(1200, 2000, 200):  # on, a block at a time once the new recorder has drained the ring
        _wait(lambda: int(rec._views.counters[1]) == writer.written)
        for ti, row in zip(t[k:k + 200], rows[k:k + 200]):
            assert writer.write(ti, row)
    summary = rec.close()
    dropped_rows = 1000 - room
    session = open_session(tmp_path / "s")
    recorded_t, position = session.signal("robot.position")
    kept = np.r_[0:200 + room, 1200:2000]  # the refused rows are the ones after the ring filled
    assert summary.dropped == dropped_rows and summary.ticks == len(recorded_t) == len(kept)
    np.testing.assert_allclose(recorded_t, t[kept], atol=1e-9)  # every tick recorded or counted as dropped
    np.testing.assert_array_equal(position, rows[kept, :3])
    assert session.events("recording.resumed")[0].payload["rows_dropped_total"] == dropped_rows
    assert session.events("recording.dropped")[-1].payload["rows_dropped_total"] == dropped_rows
    assert session.events("fault")[0].payload["reason"] == "recorder_lost"


def test_a_tick_both_segments_hold_at_their_seam_is_read_once(tmp_path):
    """A recorder killed in the middle of writing a chunk (its file torn), after others it had not
    given back: the next one writes those rows again. Every reader (`read_signals`, and the live
    follower `Session.tail`) sees each tick once, in order."""
    folder = files.make_private_dir(tmp_path / "s")
    document = files.build_metadata(SPECS, channels(SPECS), {}, "2026-01-01T00:00:00+00:00", 1000.0)
    files.write_private_json(folder / files.METADATA, document)
    t, rows = _rows(0, 300)
    block = np.column_stack([t, rows])
    torn = McapSink(folder / files.segment_name(0), SPECS, document, 0.01, "zstd")
    torn.add(block[:120])
    torn.end_chunk()
    torn._stop_sync.set()
    torn.file.truncate(torn.file.tell() - 50)  # the last chunk cut short, no footer
    torn.file.close()
    follower = open_session(folder).tail()
    first = follower.read()
    assert len(first["robot.position"][0]) == 110 and not follower.finished  # up to the torn chunk
    again = McapSink(folder / files.segment_name(1), SPECS, document, 0.01, "zstd", first_row=100, segment=1)
    again.add(block[100:])
    again.finish()
    times, values = read_signals(folder)
    np.testing.assert_allclose(times["robot.position"], t, atol=1e-9)
    np.testing.assert_array_equal(values["sensor.wrench"], rows[:, 3:])
    rest = follower.read()
    followed = np.concatenate([first["robot.position"][0], rest["robot.position"][0]])
    np.testing.assert_allclose(followed, t, atol=1e-9)
    np.testing.assert_array_equal(rest["sensor.wrench"][1], rows[110:, 3:])
    assert follower.finished and follower.segment == 1
    follower.close()
    assert [p.name for p in files.signal_segments(folder)] == ["signals.mcap", "signals.1.mcap"]
