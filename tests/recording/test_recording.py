"""The ring, the recorder process and reading a session back (clean and killed)."""

import json
import multiprocessing
import os
import pickle
import signal
import sqlite3
import stat
import time

import numpy as np
import pytest

from studio.recording import SignalSpec, open_session, start_recording
from studio.recording.ring import RingLayout, create_segment
from studio.recording.signals import channels

SPECS = [SignalSpec("robot.position", 3, "m"), SignalSpec("robot.tool_velocity", 6, "m/s"),
         SignalSpec("sensor.wrench", 6, "N"), SignalSpec("patient.position", 3, "m"),
         SignalSpec("loop.lateness", 1, "s")]
WIDTH = sum(s.size for s in SPECS)


def _rows(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.arange(n) * 1e-3, rng.standard_normal((n, WIDTH)) * 10 ** rng.uniform(-6, 3, WIDTH)


def _write(writer, t, rows):
    for ti, row in zip(t, rows):
        assert writer.write(ti, row)


def test_values_come_back_exactly_with_units_events_and_metadata(tmp_path):
    t, rows = _rows(2500)
    rec = start_recording(tmp_path / "s", SPECS, {"task": {"name": "drawer"}, "parameters": {"k": 3.0}})
    writer = rec.writer()
    _write(writer, t, rows)
    writer.event(0.5, "mode", {"mode": "assist"})
    writer.event(1.0, "goal_progress", {"goal": "open", "progress": 0.25})
    rec.event(1.5, "fault", {"reason": "test"})
    lateness = {"p50_s": 1e-5, "p99_s": 4e-5, "max_s": 2e-4, "late_ticks": 0}
    summary = rec.close("faulted", details={"lateness": lateness})
    assert (summary.ticks, summary.dropped, summary.events, summary.status) == (2500, 0, 4, "faulted")

    session = open_session(tmp_path / "s")
    assert session.status == "faulted" and session.closed_cleanly
    assert session.details == {"lateness": lateness} and summary.details == {"lateness": lateness}
    cols = rec.columns
    for spec in SPECS:
        st, values = session.signal(spec.name)
        np.testing.assert_allclose(st, t, atol=1e-12, rtol=0)
        np.testing.assert_array_equal(values, rows[:, cols[spec.name]])  # float64 is lossless
    assert session.units["sensor.wrench"] == "N"
    assert [(e.t, e.kind) for e in session.events()] == [(0.5, "mode"), (1.0, "goal_progress"), (1.5, "fault"),
                                                         (2.499, "session.details")]
    meta = json.loads((tmp_path / "s" / "metadata.json").read_text())
    assert meta["task"] == {"name": "drawer"} and meta["parameters"] == {"k": 3.0}
    assert meta["task_hash"].startswith("sha256:") and meta["software"]["name"] == "rehab-studio"
    assert [s["name"] for s in meta["signals"]] == [s.name for s in SPECS]
    db = sqlite3.connect(tmp_path / "s" / "events.sqlite")  # the views are plain SQL for other tools
    assert db.execute("SELECT goal, progress FROM goal_progress").fetchall() == [("open", 0.25)]
    assert db.execute("SELECT mode FROM mode_changes").fetchall() == [("assist",)]


def test_mcap_is_standard_one_channel_per_group_cdr_float64(tmp_path):
    """Read with mcap's own seeking reader and decode the documented CDR layout by hand."""
    from mcap.reader import make_reader

    t, rows = _rows(50)
    rec = start_recording(tmp_path / "s", SPECS, {})
    _write(rec.writer(), t, rows)
    rec.close()
    with open(tmp_path / "s" / "signals.mcap", "rb") as f:
        reader = make_reader(f)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        assert topics == {"/robot", "/sensor", "/patient", "/loop"}
        robot = [(m.log_time, m.data) for _, c, m in reader.iter_messages(topics=["/robot"])]
    assert len(robot) == 50 and robot[7][0] == 7_000_000
    data = robot[7][1]
    assert data[:4] == b"\x00\x01\x00\x00" and len(data) == 4 + 8 * 9
    np.testing.assert_array_equal(np.frombuffer(data[4:], "<f8"), rows[7, :9])


def test_rerun_decodes_the_mcap_by_its_ros2msg_schemas(tmp_path):
    """An independent decoder (Rerun's MCAP reader) finds every field where the schema says."""
    from rerun.chunk import McapReader

    t, rows = _rows(30)
    rec = start_recording(tmp_path / "s", SPECS, {})
    _write(rec.writer(), t, rows)
    rec.close()
    decoded = []
    for chunk in McapReader(tmp_path / "s" / "signals.mcap").stream():
        batch = chunk.to_record_batch()
        if chunk.entity_path == "/sensor" and "rehab_studio.msg.Sensor:message" in batch.schema.names:
            decoded += batch.column("rehab_studio.msg.Sensor:message").to_pylist()
    wrench = np.array([d[0]["wrench"] if isinstance(d, list) else d["wrench"] for d in decoded])
    np.testing.assert_array_equal(wrench, rows[:, 9:15])


def test_float32_storage_halves_the_bytes_and_keeps_float32_precision(tmp_path):
    specs = [SignalSpec("sensor.wrench", 6, "N", dtype="float32"), SignalSpec("robot.position", 3, "m")]
    rng = np.random.default_rng(1)
    rows = rng.standard_normal((200, 9)) * 50
    rec = start_recording(tmp_path / "s", specs, {})
    _write(rec.writer(), np.arange(200) * 1e-3, rows)
    rec.close()
    session = open_session(tmp_path / "s")
    np.testing.assert_array_equal(session.signal("sensor.wrench")[1], rows[:, :6].astype(np.float32))
    np.testing.assert_array_equal(session.signal("robot.position")[1], rows[:, 6:])
    schema = channels(specs)[0].schema_text()
    assert "float32[6] wrench" in schema


def _produce(writer, n, done):
    t, rows = _rows(n, seed=3)
    for ti, row in zip(t, rows):
        writer.write(ti, row)
    writer.event(t[-1], "command", {"stop": True})
    done.set()


def test_writer_is_picklable_and_records_from_another_process(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {})
    writer = rec.writer()
    assert pickle.loads(pickle.dumps(writer)).columns == rec.columns
    ctx = multiprocessing.get_context("spawn")
    done = ctx.Event()
    child = ctx.Process(target=_produce, args=(writer, 3000, done))
    child.start()
    child.join(60)
    assert child.exitcode == 0 and done.is_set()
    summary = rec.close()
    assert summary.ticks == 3000 and summary.dropped == 0
    session = open_session(tmp_path / "s")
    np.testing.assert_array_equal(session.signal("loop.lateness")[1][:, 0], _rows(3000, seed=3)[1][:, -1])
    assert session.events("command")[0].payload == {"stop": True}


def test_a_full_ring_drops_and_counts_without_blocking(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {}, capacity=64)
    writer = rec.writer()
    os.kill(rec.recorder_pid, signal.SIGSTOP)  # the recorder stalls: nothing drains the ring
    try:
        t, rows = _rows(200)
        accepted = [writer.write(ti, row) for ti, row in zip(t, rows)]
    finally:
        os.kill(rec.recorder_pid, signal.SIGCONT)
    assert sum(accepted) == 64 and accepted[:64] == [True] * 64 and writer.dropped == 136
    summary = rec.close()
    assert summary.ticks == 64 and summary.dropped == 136
    session = open_session(tmp_path / "s")
    np.testing.assert_array_equal(session.signal("robot.position")[1], rows[:64, :3])
    assert session.events("recording.dropped")[-1].payload == {"rows_dropped_total": 136}


def test_a_killed_recorder_leaves_a_readable_file_without_footer(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {})
    writer = rec.writer()
    t, rows = _rows(400)
    _write(writer, t, rows)
    writer.event(0.2, "mode", {"mode": "practice"})
    deadline = time.monotonic() + 10
    while rec._views.counters[1] < 400 and time.monotonic() < deadline:  # tail: the recorder took them
        time.sleep(0.005)
    time.sleep(0.1)  # > one chunk's wall-clock age: the open chunk is flushed
    os.kill(rec.recorder_pid, signal.SIGKILL)
    summary = rec.close("interrupted")
    assert not summary.closed_cleanly
    raw = (tmp_path / "s" / "signals.mcap").read_bytes()
    assert raw[-8:] != b"\x89MCAP0\r\n"  # no footer magic: the seeking reader would refuse it
    session = open_session(tmp_path / "s")
    st, values = session.signal("sensor.wrench")
    assert len(st) == 400
    np.testing.assert_array_equal(values, rows[:, 9:15])
    assert session.events("mode")[0].payload == {"mode": "practice"}
    assert session.status == "interrupted"


def test_session_files_are_private(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {})
    rec.writer().event(0, "mode", {"mode": "x"})
    rec.close()
    folder = tmp_path / "s"
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    for path in folder.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path.name


@pytest.mark.parametrize("signals, message", [
    ([SignalSpec("robot.position", 0, "m")], "signals[0].size: must be an integer >= 1"),
    ([SignalSpec("robot.position", 3, "mm")], "signals[0].unit: must be an SI unit"),
    ([SignalSpec("bad name", 1, "")], "signals[0].name"),
    ([SignalSpec("a.b", 1, ""), SignalSpec("a.b", 2, "")], "a.b given twice"),
    ([SignalSpec("a.b", 1, "", dtype="int8")], "signals[0].dtype"),
])
def test_bad_signals_are_refused_naming_the_field(tmp_path, signals, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        start_recording(tmp_path / "s", signals, {})
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("metadata, message", [(["task"], "metadata: must be a JSON object"),
                                               ({"parameters": {"k": float("nan")}}, "metadata: must be JSON")])
def test_bad_metadata_is_refused_before_anything_is_written(tmp_path, metadata, message):
    with pytest.raises(ValueError, match=message):
        start_recording(tmp_path / "s", SPECS, metadata)
    assert not (tmp_path / "s").exists()


def test_a_session_folder_is_never_reused(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {})
    rec.close()
    with pytest.raises(ValueError, match="not empty"):
        start_recording(tmp_path / "s", SPECS, {})


def test_events_that_are_not_json_or_too_big_are_refused(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {})
    writer = rec.writer()
    with pytest.raises(ValueError, match="payload must be JSON"):
        writer.event(0, "fault", {"x": object()})
    with pytest.raises(ValueError, match="the ring's slots hold"):
        writer.event(0, "fault", {"x": "a" * 5000})
    rec.close()


def test_ring_layout_keeps_counters_on_their_own_cache_lines():
    shm, layout = create_segment(10, 8)
    try:
        assert isinstance(layout, RingLayout) and shm.size >= layout.size
        assert layout.signal_offset % 64 == 0 and layout.loop_events_offset == layout.signal_offset + 8 * 8 * 11
    finally:
        shm.close()
        shm.unlink()


def test_a_file_cut_anywhere_reads_as_a_prefix_of_the_whole(tmp_path):
    """A kill can stop the file at any byte: reading never fails and yields whole ticks from the start."""
    from studio.recording.reading import read_mcap

    t, rows = _rows(300)
    rec = start_recording(tmp_path / "s", SPECS, {})
    _write(rec.writer(), t, rows)
    rec.close()
    raw = (tmp_path / "s" / "signals.mcap").read_bytes()
    cut_file = tmp_path / "cut.mcap"
    previous = 0
    for cut in sorted(np.random.default_rng(5).integers(8, len(raw), 60)):
        cut_file.write_bytes(raw[:cut])
        times, values = read_mcap(cut_file)  # cut before the channels: no signals yet
        n = len(times.get("robot.position", ()))
        assert all(len(v) == n for v in values.values()) and n >= previous
        if values:
            np.testing.assert_array_equal(values["sensor.wrench"], rows[:n, 9:15])
        previous = n
    assert previous <= 300


def test_other_writers_chunk_layouts_read_message_by_message(tmp_path):
    """A file whose chunks hold one channel's messages after another's (not the recorder's tick-major
    packing) is read record by record, to the same values."""
    from mcap.writer import Writer

    from studio.recording.reading import read_mcap

    t, rows = _rows(40)
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        ids = []
        for c in channels(SPECS):
            schema = writer.register_schema(c.schema_name, "ros2msg", c.schema_text().encode())
            ids.append((writer.register_channel(c.topic, "cdr", schema, c.metadata()), c))
        for cid, c in reversed(ids):  # channel-major
            for i, message in enumerate(c.encode(rows)):
                writer.add_message(cid, int(i * 1e6), message.tobytes(), int(i * 1e6))
        writer.finish()
    times, values = read_mcap(path)
    np.testing.assert_array_equal(values["patient.position"], rows[:, 15:18])
    np.testing.assert_allclose(times["loop.lateness"], t, atol=1e-12)


def test_deferred_events_are_written_in_order_at_flush_before_an_event_or_at_close(tmp_path):
    """`RingWriter.defer` queues an event; `flush`, the next `event`, or the writer's `close` writes
    the queue first, in order, with the times they were given; ids follow the order of `defer`s and
    `event`s as the producer made them."""
    rec = start_recording(tmp_path / "s", SPECS, {})
    writer = rec.writer()
    writer.defer(0.1, "goal_progress", {"goal": "a", "progress": 0.5})
    writer.defer(0.1, "goal_progress", {"goal": "b", "progress": 0.25})
    assert writer._events._head == 0  # nothing in the ring yet
    writer.event(0.1, "fault", {"reason": "test"})  # after both, at the same time
    assert writer._events._head == 3
    writer.defer(0.2, "goal_progress", {"goal": "a", "progress": 0.75})
    writer.flush()
    assert writer._events._head == 4
    writer.defer(0.3, "goal_progress", {"goal": "a", "progress": 1.0})
    writer.close()
    rec.close("completed")
    events = [(e.t, e.kind, e.payload.get("goal", e.payload.get("reason"))) for e in open_session(tmp_path / "s").events()]
    assert events[:5] == [(0.1, "goal_progress", "a"), (0.1, "goal_progress", "b"), (0.1, "fault", "test"),
                          (0.2, "goal_progress", "a"), (0.3, "goal_progress", "a")]


def test_a_full_event_ring_drops_and_counts_then_takes_events_once_the_reader_commits():
    """The loop's event ring (4 slots here): a fifth event before the reader has committed any is
    dropped and counted; once the reader commits, the writer sees the room and writes again, and the
    reader gets every written event in order (the writer keeps the reader's tail as last read)."""
    from studio.recording.ring import RingReader, RingWriter

    shm, layout = create_segment(3, 4, event_slots=4)
    try:
        writer, reader = RingWriter(layout), RingReader(layout)
        assert all(writer.event(0.1 * k, "mode", {"k": k}) for k in range(4))
        assert not writer.event(0.5, "mode", {"k": 4}) and reader.events_dropped == 1
        got = reader.take_events()
        assert not writer.event(0.6, "mode", {"k": 5})  # taken, not committed: the slots are still the reader's
        reader.commit_events()
        assert writer.event(0.7, "mode", {"k": 6}) and writer.event(0.8, "mode", {"k": 7})
        got += reader.take_events()
        assert [p["k"] for _, _, p in got] == [0, 1, 2, 3, 6, 7] and reader.events_dropped == 2
        writer.close()
        reader.close()
    finally:
        shm.close()
        shm.unlink()


def test_a_packed_chunk_is_each_tick_s_message_records_one_after_another_byte_for_byte():
    """`TickPacker` against MCAP's Message record spelled out with struct (opcode, length, channel
    id, sequence, log and publish time), each message's data from `Channel.encode`: float64 and
    float32 signals in one channel, NaN kept, sequence numbers from a start near 2**32."""
    import struct

    from studio.recording.mcap_file import TickPacker
    from studio.recording.signals import CDR_LE_HEADER

    specs = [SignalSpec("a.x", 3, "m"), SignalSpec("a.f", 2, "N", "float32"), SignalSpec("b", 1, ""),
             SignalSpec("c.q", 4, "rad", "float32"), SignalSpec("a.z", 2, "m")]
    chans = channels(specs)
    ids = [5 + k for k in range(len(chans))]
    packer = TickPacker(ids, [(c.message_dtype, CDR_LE_HEADER, c.value_places()) for c in chans], 12)
    rng = np.random.default_rng(3)
    values = rng.normal(size=(9, 12)) * 100
    values[2, 4] = np.nan
    times = np.sort(rng.integers(0, 10**12, size=9)).astype(np.uint64)
    first = 2**32 - 4
    packed = packer.pack(values, times, first)
    expected = b""
    for i in range(9):
        for cid, c in zip(ids, chans):
            data = c.encode(values[i:i + 1])[0].tobytes()
            expected += struct.pack("<BQHIQQ", 0x05, 2 + 4 + 8 + 8 + len(data), cid, (first + i) % 2**32,
                                    int(times[i]), int(times[i])) + data
    assert packed.data == expected
    assert (packed.count, packed.per_channel, packed.start_ns, packed.end_ns) == (27, 9, times[0], times[-1])
    assert packer.matches(packed.data)  # the reader's quick test of the layout
