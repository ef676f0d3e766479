"""`rehab-studio project`: frames to a folder, stereo layouts, replayed eyes, bad input, the browser
stream, and the projection loop that never raises."""

import os
import signal
import subprocess
import sys
import time
import urllib.request

import cv2
import numpy as np
import pytest

import tasks
from tasks.compile import compile_task
from tasks.templates import make

from studio.ar.output import ArFrame, Projection, fixed_source, replay_source
from studio.ar.setup import ArSetup
from studio.cli import main

from .conftest import SMALL


@pytest.fixture(scope="module")
def projection(small_task):
    task = tasks.load(small_task)
    scene = compile_task(task)
    setup = ArSetup.from_task(task, small_task)
    p = Projection(scene.model, setup, "sbs", scene.make_data())
    yield p, setup
    p.close()


def test_side_by_side_shows_each_eye_in_its_half_with_parallax(projection):
    p, setup = projection
    image = p.render(ArFrame(0.0, setup.default_eye, progress={"paint": ("paint_coverage", 0.5)}))
    assert image.shape == (SMALL[1], SMALL[0], 3) and p.failed == 0
    left, right = image[:, :SMALL[0] // 2], image[:, SMALL[0] // 2:]
    assert left.max() > 0 and right.max() > 0 and not np.array_equal(left, right)


def test_an_eye_behind_the_screen_holds_the_last_view_and_is_counted(projection):
    p, setup = projection
    good = p.render(ArFrame(0.0, setup.default_eye))
    held_before = p.held
    behind = setup.screen.world_from_screen[:3, 3] - 1.0 * setup.screen.world_from_screen[:3, 0]
    again = p.render(ArFrame(0.1, behind))
    assert p.held == held_before + 1 and "behind the screen" in p.last_error
    assert np.array_equal(good, again)
    nan = p.render(ArFrame(0.2, np.array([np.nan, 0, 1])))  # never raises
    assert nan.shape == good.shape and p.held == held_before + 2


def test_a_warm_up_render_counts_nothing_and_changes_no_frame(small_task):
    task = tasks.load(small_task)
    scene = compile_task(task)
    setup = ArSetup.from_task(task, small_task)
    warmed, cold = (Projection(scene.model, setup, "sequential", scene.make_data()) for _ in range(2))
    try:
        warmed.warm_up(ArFrame(0.0, np.array([np.nan, 0, 1])))  # a failing one too: nothing is kept of it
        assert (warmed.frames, warmed.failed, warmed.held, warmed.last_error) == (0, 0, 0, "")
        for t in (0.0, 0.1):  # the sequential stereo's eyes still start with the left
            frame = ArFrame(t, setup.default_eye)
            assert np.array_equal(warmed.render(frame), cold.render(frame))
    finally:
        warmed.close()
        cold.close()


def test_replayed_eyes_go_through_the_head_estimator(tmp_path, projection):
    _, setup = projection
    t = np.arange(0, 1, 1 / 30)
    eye = setup.default_eye + np.c_[np.zeros_like(t), 0.1 * t, np.zeros_like(t)]
    path = tmp_path / "head.csv"
    path.write_text("time_s,x,y,z\n" + "".join(f"{a},{b},{c},{d}\n" for a, (b, c, d) in zip(t, eye)))
    source = replay_source(path)
    frames = [source(s) for s in np.arange(0, 0.9, 1 / 120)]
    assert np.linalg.norm(frames[-1].head - eye[-4]) < 0.01  # follows the file
    assert fixed_source(setup)(0.0).head.tolist() == setup.default_eye.tolist()


def test_project_writes_frame_sequential_frames_alternating_eyes(small_task, tmp_path, capsys):
    out = tmp_path / "frames"
    assert main(["project", str(small_task), "--stereo", "sequential", "--output", str(out), "--frames", "4",
                 "--json"]) == 0
    files = sorted(out.glob("*.png"))
    assert len(files) == 4
    f = [cv2.imread(str(x)) for x in files]
    assert f[0].shape == (SMALL[1], SMALL[0], 3)
    assert np.array_equal(f[0], f[2]) and np.array_equal(f[1], f[3]) and not np.array_equal(f[0], f[1])


def test_a_simulated_scene_steps_and_reports_live_goal_progress(small_task, tmp_path):
    from studio.ar.output import simulated_source

    task = tasks.load(small_task)
    scene = compile_task(task)
    setup = ArSetup.from_task(task, small_task)
    source = simulated_source(scene, fixed_source(setup))
    first, later = source(0.0), source(0.05)
    assert later.progress == {"paint": ("paint_coverage", 0.0)}  # the idle robot paints nothing
    assert later.qpos.shape == (scene.model.nq,) and np.all(np.isfinite(later.qpos))
    assert not np.array_equal(first.qpos, later.qpos)  # the scene moved on (it settles under gravity)
    out = tmp_path / "sim"
    assert main(["project", str(small_task), "--simulate", "--output", str(out), "--frames", "2"]) == 0
    assert len(list(out.glob("*.png"))) == 2


@pytest.mark.parametrize("argv, message", [
    (["--eye-from", "sideways"], "--eye-from: must be 'tracker', 'replay FILE' or 'fixed'"),
    (["--eye-from", "replay"], "--eye-from: must be"),
    (["--eye-from", "replay", "missing.csv"], "missing.csv"),
    (["--eye-from", "tracker"], "--camera-intrinsics"),
    (["--frames", "0", "--output", "x"], "--frames: must be"),
])
def test_bad_project_arguments_exit_2_naming_the_problem(small_task, argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["project", str(small_task), *argv]) == 2
    assert message in capsys.readouterr().err


def test_a_task_without_an_ar_section_is_refused(tmp_path, capsys):
    path = tmp_path / "drawer.json"
    tasks.save(make("drawer"), path)
    assert main(["project", str(path), "--output", str(tmp_path / "f")]) == 2
    assert "ar: the task has no AR set-up" in capsys.readouterr().err


@pytest.mark.slow
def test_serve_streams_the_projected_view_to_a_page_on_localhost(small_task):
    proc = subprocess.Popen([sys.executable, "-m", "studio", "project", str(small_task), "--serve", "0",
                             "--rate", "20"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"})
    try:
        line = proc.stdout.readline()
        assert "projector view at http://127.0.0.1:" in line
        url = line.split(" at ")[1].strip()
        assert b"<img" in urllib.request.urlopen(url, timeout=10).read()
        deadline, jpeg = time.monotonic() + 60, b""
        while time.monotonic() < deadline and not jpeg:
            jpeg = urllib.request.urlopen(url + "frame.jpg", timeout=10).read()
            time.sleep(0.2)
        frame = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert frame.shape == (SMALL[1], SMALL[0], 3)
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            assert proc.wait(timeout=20) == 0
        except subprocess.TimeoutExpired:  # not left rendering for the tests after
            proc.kill()
            proc.wait()
            raise


def test_the_tracker_source_follows_the_glasses_marker_in_a_camera_stream(small_task, tmp_path):
    from studio.ar.output import tracker_source
    from studio.ar.tracking import render_marker_view

    setup = ArSetup.from_task(tasks.load(small_task), small_task)
    K = np.array([[900.0, 0, 319.5], [0, 900.0, 239.5], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # facing the camera
    T[:3, 3] = [0.02, -0.01, 1.0]
    video = tmp_path / "camera.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 480))
    frame = cv2.cvtColor(render_marker_view(K, (640, 480), 0, 0.06, T), cv2.COLOR_GRAY2BGR)
    for _ in range(10):
        writer.write(frame)
    writer.release()
    source = tracker_source(setup, str(video), K, None, 0.06)
    deadline, head = time.monotonic() + 20, None
    while time.monotonic() < deadline:
        head = source(0.0)
        if head.lost_for_s > 0.1:  # the file has ended: the last pose is held and flagged
            break
        time.sleep(0.05)
    expected = setup.world_from_tracker[:3, :3] @ T[:3, 3] + setup.world_from_tracker[:3, 3]
    assert np.linalg.norm(head.head - expected) <= 0.005
    assert head.lost_for_s > 0.1


def test_the_real_robot_arm_is_not_projected_but_its_tool_is(projection):
    import mujoco

    p, setup = projection
    model = p.renderer.model
    hidden = {model.geom(i).name for i in range(model.ngeom) if model.geom_group[i] == 5}
    assert "robot/base_geom" in hidden and "floor" in hidden
    assert not any(name.startswith(("tool/", "wall/", "table/")) for name in hidden)
    view = p.views(ArFrame(0.0, setup.default_eye))[0][0]
    seg = p.renderer.render(p.data, view, mode="segmentation")
    geoms = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
    seen = {model.geom(int(i)).name for i in np.unique(seg[..., 0][geoms])}
    assert not (seen & hidden) and "wall/paint_face" in seen
    assert p.model.geom_group[mujoco.mj_name2id(p.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")] == 0  # the task's model is untouched
