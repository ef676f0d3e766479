"""Exports of a session (CSV, Rerun, LeRobot v3), read back by independent readers, and `view`."""

import hashlib
import json
import os
import signal
import stat
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

import studio
from studio.cli import main as cli
from studio.recording import SignalSpec, open_session, start_recording
from studio.recording.exports import export

SPECS = [SignalSpec("robot.position", 3, "m"), SignalSpec("sensor.wrench", 6, "N"),
         SignalSpec("goal.progress", 1, ""), SignalSpec("patient.force", 3, "N", dtype="float32")]


def _record(folder, n=400, task=None, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    rows = np.hstack([np.sin(t[:, None] * (1 + np.arange(10))), rng.standard_normal((n, 3))])
    rec = start_recording(folder, SPECS, {"task": task} if task else {})
    writer = rec.writer()
    for ti, row in zip(t, rows):
        writer.write(ti, row)
    writer.event(0.1, "mode", {"mode": "practice"})
    writer.event(0.2, "fault", {"reason": "test"})
    rec.close()
    return open_session(folder)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return _record(tmp_path_factory.mktemp("sessions") / "s")


def _digest(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def test_csv_goes_round_trip_through_the_learn_and_compare_readers(session, tmp_path):
    import lfd
    from studio.biomech.io import read_csv_table

    path = export(session.folder, "csv", tmp_path / "s.csv").path
    demo = lfd.read_demonstration(path)
    assert sorted(demo.names) == sorted(session.names)
    for spec in SPECS:
        np.testing.assert_array_equal(demo[spec.name].values, session.signal(spec.name)[1])
        np.testing.assert_array_equal(demo[spec.name].time, session.time)
        assert demo[spec.name].unit == spec.unit
    table = read_csv_table(path)
    assert list(table)[:4] == ["time", "robot.position[0]", "robot.position[1]", "robot.position[2]"]  # units leave the names
    np.testing.assert_array_equal(table["goal.progress"], session.signal("goal.progress")[1][:, 0])
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_learn_reads_exported_sessions(tmp_path):
    for k in range(3):
        _record(tmp_path / f"s{k}", seed=k)
        assert cli(["export", str(tmp_path / f"s{k}"), "--to", "csv", "-o", str(tmp_path / f"d{k}.csv")]) == 0
    code = cli(["learn", *(str(tmp_path / f"d{k}.csv") for k in range(3)), "--inputs", "robot.position[0]",
                "--outputs", "sensor.wrench[1]", "-k", "2", "-o", str(tmp_path / "model.json")])
    assert code == 0 and json.loads((tmp_path / "model.json").read_text())


def test_rrd_holds_every_signal_on_the_session_timeline_and_the_events(session, tmp_path):
    from rerun.chunk import RrdReader

    result = export(session.folder, "rrd", tmp_path / "s.rrd")
    assert result.notes == ["scene: skipped (the session's metadata names no task)"]
    scalars, events = {}, set()
    for chunk in RrdReader(result.path).stream():
        batch = chunk.to_record_batch()
        if "Scalars:scalars" in batch.schema.names:
            scalars[chunk.entity_path] = (np.asarray(batch.column("session_time").to_pylist(), dtype="timedelta64[ns]"),
                                          np.array(batch.column("Scalars:scalars").to_pylist()))
        if chunk.entity_path.startswith("/events/"):
            events.add(chunk.entity_path)
    t, wrench = scalars["/signals/sensor/wrench"]
    np.testing.assert_array_equal(wrench, session.signal("sensor.wrench")[1])
    np.testing.assert_allclose(t.astype(np.int64) / 1e9, session.time, atol=1e-9)
    assert set(scalars) == {"/signals/robot/position", "/signals/sensor/wrench", "/signals/goal/progress",
                            "/signals/patient/force"}
    assert events == {"/events/mode", "/events/fault"}


@pytest.mark.slow
def test_rrd_shows_the_task_scene_as_static_meshes(tmp_path):
    import tasks
    from rerun.chunk import RrdReader

    task = tasks.templates.make("drawer")
    scene = tasks.compile_task(task)
    session = _record(tmp_path / "s", n=50, task=task.to_json())
    result = export(session.folder, "rrd", tmp_path / "s.rrd")
    assert result.notes == []
    meshes = {c.entity_path for c in RrdReader(result.path).stream()
              if c.is_static and c.entity_path.startswith("/world/scene/")}
    assert len(meshes) >= 0.5 * scene.model.ngeom and any("drawer" in m for m in meshes)


def test_lerobot_v3_layout_read_by_rerun_and_pyarrow(session, tmp_path):
    import pyarrow.parquet as pq
    from rerun.experimental import LeRobotReader

    out = export(session.folder, "lerobot", tmp_path / "ds").path
    for rel in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                "data/chunk-000/file-000.parquet"):
        assert (out / rel).is_file(), rel
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == 400 and info["fps"] == 1000.0
    assert info["features"]["robot.position"]["names"] == ["robot.position[0]", "robot.position[1]", "robot.position[2]"]
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    wrench = np.array(data.column("sensor.wrench").to_pylist())
    np.testing.assert_array_equal(wrench, session.signal("sensor.wrench")[1].astype(np.float32))
    assert data.column("frame_index").to_pylist() == list(range(400))
    stats = json.loads((out / "meta/stats.json").read_text())
    np.testing.assert_allclose(stats["sensor.wrench"]["mean"], wrench.mean(0), rtol=1e-6)
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert episodes[0]["length"] == 400 and episodes[0]["dataset_to_index"] == 400
    reader = LeRobotReader(out)  # an independent reader of the format
    assert reader.version == "v3" and reader.episodes() == [0]
    paths = {c.entity_path for c in reader.stream(0)}
    assert {"/robot.position", "/sensor.wrench"} <= paths
    assert stat.S_IMODE(out.stat().st_mode) == 0o700


def test_a_failed_export_leaves_the_session_and_no_target_behind(session, tmp_path, monkeypatch):
    from studio.recording.exports import to_csv

    before = _digest(session.folder)

    def half_then_fail(s, path):
        path.write_text("time (s)\n0\n")
        raise OSError("disk full")

    monkeypatch.setattr(to_csv, "write", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        export(session.folder, "csv", tmp_path / "x.csv")
    assert list(tmp_path.iterdir()) == [] and _digest(session.folder) == before


def test_a_killed_session_exports_what_it_recorded(tmp_path):
    rec = start_recording(tmp_path / "s", SPECS, {})
    writer = rec.writer()
    for k in range(100):
        writer.write(k * 1e-3, np.full(13, float(k)))
    while rec._views.counters[1] < 100:  # the recorder took them all
        time.sleep(0.005)
    time.sleep(0.1)  # older than a chunk: on disk
    os.kill(rec.recorder_pid, signal.SIGKILL)
    rec._process.wait()
    path = export(tmp_path / "s", "csv", tmp_path / "s.csv").path
    rec.close("interrupted")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(data[:, 1], np.arange(100.0))


def test_an_existing_target_is_never_overwritten(session, tmp_path, capsys):
    target = tmp_path / "s.csv"
    target.write_text("mine")
    assert cli(["export", str(session.folder), "--to", "csv", "-o", str(target)]) == 2
    assert "exists; an export never overwrites" in capsys.readouterr().err
    assert target.read_text() == "mine"


def test_export_of_a_folder_that_is_no_session_is_a_one_line_error(tmp_path, capsys):
    assert cli(["export", str(tmp_path), "--to", "csv"]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a session folder" in err and len(err.splitlines()) == 1


def _listening(pid: int) -> list:
    import psutil

    procs = [psutil.Process(pid), *psutil.Process(pid).children(recursive=True)]
    return [c.laddr for p in procs for c in p.net_connections("tcp") if c.status == psutil.CONN_LISTEN]


def test_view_serves_rerun_web_viewer_on_loopback_only(session):
    from studio.commands.view import free_port

    web = free_port()
    root = str(Path(studio.__file__).resolve().parents[1])
    proc = subprocess.Popen([sys.executable, "-m", "studio", "view", str(session.folder), "--port", str(web)],
                            env=dict(os.environ, PYTHONPATH=root), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    try:
        deadline, page = time.monotonic() + 60, None
        while page is None and time.monotonic() < deadline and proc.poll() is None:
            try:
                page = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=2).read().decode()
            except OSError:
                time.sleep(0.2)
        assert page is not None and "rerun" in page.lower()
        addresses = _listening(proc.pid)
        assert len(addresses) >= 2 and all(a.ip == "127.0.0.1" for a in addresses)
    finally:
        proc.send_signal(signal.SIGINT)  # the command stops the viewer it started
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:  # never leave a viewer burning a core for the tests after
            import psutil

            for child in psutil.Process(proc.pid).children(recursive=True):
                child.kill()
            proc.kill()
            raise
    assert "127.0.0.1" in proc.stdout.read()
    assert not (session.folder / "exports").exists()  # viewing leaves the session as it was
