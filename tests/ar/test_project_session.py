"""`rehab-studio project --session`: a recorded patient session replayed into the projected view."""
import numpy as np
import pytest

import tasks
from tasks.compile import compile_task

from studio.ar.output import fixed_source, recording_source
from studio.ar.setup import ArSetup
from studio.cli import main
from studio.recording import open_session



@pytest.fixture(scope="module")
def recorded(small_task, tmp_path_factory):
    folder = tmp_path_factory.mktemp("sessions") / "paint"
    assert main(["run", str(small_task), "--seconds", "1.5", "-o", str(folder)]) == 0
    return folder


def test_the_replayed_arm_and_progress_are_the_recorded_ones(small_task, recorded):
    task = tasks.load(small_task)
    scene = compile_task(task)
    session = open_session(recorded)
    times, q = session.signal("robot.q")
    source = recording_source(scene, recorded, fixed_source(ArSetup.from_task(task, small_task)))
    for t in (0.0, 0.37, 1.2, 99.0):  # after the end the last pose holds
        frame = source(t)
        i = max(0, int(np.searchsorted(times, t, side="right")) - 1)
        np.testing.assert_array_equal(frame.qpos[scene.ids.arm_qpos], q[i])
        for gid, (_, value) in frame.progress.items():
            seen = [e.payload["progress"] for e in session.events("goal_progress")
                    if e.payload["goal"] == gid and e.t <= t]
            assert value == (seen[-1] if seen else 0.0)
    assert source(0.0).qpos[scene.ids.arm_qpos].tolist() != source(1.2).qpos[scene.ids.arm_qpos].tolist()


def test_project_writes_frames_from_a_session_and_refuses_another_tasks(small_task, recorded, tmp_path,
                                                                       capsys):
    out = tmp_path / "frames"
    assert main(["project", str(small_task), "--session", str(recorded), "--output", str(out), "--frames", "3",
                 "--stereo", "off"]) == 0
    assert len(list(out.glob("*.png"))) == 3
    other = tasks.load(small_task).to_json()
    other["metadata"]["name"] = "another wall"
    path = tmp_path / "other.json"
    tasks.save(tasks.Task.from_json(other), path)
    capsys.readouterr()
    assert main(["project", str(path), "--session", str(recorded), "--output", str(tmp_path / "x")]) == 2
    assert "recorded on another task" in capsys.readouterr().err
    assert main(["project", str(small_task), "--session", str(tmp_path / "nowhere"), "--output",
                 str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "nowhere" in err and "Traceback" not in err
