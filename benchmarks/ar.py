"""Projected AR, per eye at 1280×800 on this CPU: tracking (ArUco detection + corner refinement +
solvePnP on a 1280×720 camera image; one detection serves every eye frame until the next camera frame,
so at 30 Hz tracking and 120 Hz frame-sequential output it is shared by 4 eye frames), prediction,
frustum, the curved-screen warp (moving eye: map + CV_16SC2 conversion + remap; fixed eye: remap
only), the goal feedback, and the MuJoCo render on its own. Goal: everything but the render ≤ 6 ms
per eye. Median and p90 of repeated runs.

Then a live session (`rehab-studio run --realtime` in a subprocess) followed as `project --session
--follow` does (tailing its recording): the lag from a tick to the projected frame showing it
(mono at the projector's 1280x800: tail read + render + warp), and the dashboard's thumbnail
(`studio.dashboard.thumbnails`, 320x200: follow + render + JPEG) per frame.

    MUJOCO_GL=egl python benchmarks/ar.py [--no-live]
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

W, H = 1280, 800
EYE_FRAMES_PER_TRACKER_FRAME = 4  # 120 Hz frame-sequential eyes, 30 Hz tracker


def timed(func, repeats: int) -> tuple[float, float, float]:
    """min, median, p90 [ms]; on a shared machine the minimum is the closest to an idle CPU."""
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        out.append(time.perf_counter() - start)
    out.sort()
    return out[0] * 1e3, statistics.median(out) * 1e3, out[int(0.9 * (len(out) - 1))] * 1e3


def main() -> None:
    from tasks.compile import compile_task
    from tasks.templates import make

    from studio.ar.feedback import draw_feedback
    from studio.ar.output import view_corners
    from studio.ar.projection import off_axis
    from studio.ar.render import ViewRenderer
    from studio.ar.setup import ArSetup
    from studio.ar.synthetic import look_at
    from studio.ar.tracking import HeadEstimator, HeadTracker, MarkerTracker, render_marker_view
    from studio.ar.warp import CurvedScreenWarp

    task = make("painting_wall")
    setup = ArSetup.from_task(task)
    # a projector above the screen that covers all of it (the template's sees part of it)
    setup.projector.world_from_projector = look_at([0.25, 0.0, 2.8], [0.55, 0.0, 0.9], up=(1, 0, 0))
    setup.projector.K[0, 0] = setup.projector.K[1, 1] = 1.2 * W
    corners = view_corners(setup)
    eye = setup.default_eye
    rows = []

    K = np.array([[900.0, 0, 639.5], [0, 900.0, 359.5], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.0, 0.0, 1.2]
    camera_image = render_marker_view(K, (1280, 720), 0, 0.08, T, noise=2.0)
    tracker = MarkerTracker(K, None, 0.08)
    rows.append(("tracking: full-frame detection (1280x720 camera)", timed(lambda: tracker.detect(camera_image), 30), False))
    head = HeadTracker(tracker)
    head.update(0.0, camera_image)
    detect = timed(lambda: head.update(0.0, camera_image), 30)
    rows.append(("tracking: windowed detection (marker seen last frame)", detect, False))
    rows.append((f"tracking: per eye (1/{EYE_FRAMES_PER_TRACKER_FRAME} of a windowed detection)",
                 tuple(v / EYE_FRAMES_PER_TRACKER_FRAME for v in detect), True))

    est = HeadEstimator()
    clock = iter(range(10 ** 9))

    def predict():
        t = next(clock) / 30
        est.measure(t, eye + 0.001 * np.sin(t))
        est.predict(t + 0.05)

    rows.append(("prediction (one-euro + constant velocity)", timed(predict, 500), True))
    rows.append(("frustum (off-axis)", timed(lambda: off_axis(corners, eye, 0.05, 20.0), 500), True))

    start = time.perf_counter()
    warp = CurvedScreenWarp(setup.screen.mesh(), setup.projector, (W, H))
    setup_ms = (time.perf_counter() - start) * 1e3
    view_image = np.random.default_rng(0).integers(0, 255, (H, W, 3), dtype=np.uint8)
    views = [off_axis(corners, eye + [0.0, 0.001 * i, 0.0], 0.05, 20.0) for i in range(40)]
    moving = iter(views * 10)  # a new eye every frame: maps rebuilt each time
    out = np.zeros((H, W, 3), np.uint8)
    rows.append(("warp, moving eye (fixed-point maps + remap)", timed(lambda: warp.warp(view_image, next(moving), out), 100), True))
    warp.warp(view_image, views[0], out)
    rows.append(("  warp, fixed eye (remap only)", timed(lambda: warp.warp(view_image, views[0], out), 40), False))
    progress = {"paint": ("paint_coverage", 0.4)}
    rows.append(("goal feedback", timed(lambda: draw_feedback(view_image, progress, 0.0), 100), True))

    scene = compile_task(task)
    data = scene.make_data()
    renderer = ViewRenderer(scene.model, W, H)
    renderer.render(data, views[0])
    render = timed(lambda: renderer.render(data, views[0]), 20)
    renderer.close()

    print(f"projected AR per eye at {W}x{H} (this CPU; other work may share it)")
    print(f"{'stage':56s} {'min ms':>8s} {'median ms':>10s} {'p90 ms':>8s}")
    for name, (lo, med, p90), _ in rows:
        print(f"{name:56s} {lo:8.2f} {med:10.2f} {p90:8.2f}")
    total = [sum(r[1][k] for r in rows if r[2]) for k in range(3)]
    print(f"{'everything but the render (moving eye)':56s} {total[0]:8.2f} {total[1]:10.2f} {total[2]:8.2f}   goal <= 6 ms")
    print(f"{'MuJoCo render on its own (painting wall scene)':56s} {render[0]:8.2f} {render[1]:10.2f} {render[2]:8.2f}")
    print(f"warp set-up (projector rays cast once): {setup_ms:.0f} ms; projector pixels mapped: "
          f"{(warp.box[1] - warp.box[0]) * (warp.box[3] - warp.box[2])} of {W * H}")


def _live_session(folder, seconds: float):
    import subprocess
    import sys

    return subprocess.Popen([sys.executable, "-m", "studio", "run", "painting_wall", "--realtime", "--seconds",
                             str(seconds), "--markers", "none", "-o", str(folder), "--json"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def live() -> None:
    import tempfile
    from pathlib import Path

    from tasks.compile import compile_task
    from tasks.templates import make

    from studio.ar.output import LiveSessionSource, Projection, fixed_source
    from studio.ar.setup import ArSetup
    from studio.dashboard.thumbnails import Thumbnails

    task = make("painting_wall")
    setup = ArSetup.from_task(task)
    scene = compile_task(task)
    projection = Projection(scene.model, setup, "off", scene.make_data())
    with tempfile.TemporaryDirectory() as tmp:
        run = _live_session(Path(tmp) / "follow", 8.0)
        source = LiveSessionSource(scene, Path(tmp) / "follow", fixed_source(setup))
        reads, renders, read_lags, frames = [], [], [], 0
        while not source.ended:  # as fast as frames go (the projector would pace them at 60-120 Hz)
            start = time.perf_counter()
            frame = source(0.0)
            if source.latest_wall() is not None:
                reads.append(time.perf_counter() - start)
                read_lags.append(time.time() - source.latest_wall())
                projection.render(frame)
                renders.append(time.perf_counter() - start)
                source.shown()
                frames += 1
        run.wait()
        projection.close()
        source.close()
        lag = np.asarray(source.lags[len(source.lags) // 4:]) * 1e3  # past the session's first seconds
        read_lag = np.asarray(read_lags[len(read_lags) // 4:]) * 1e3
        print(f"\nlive follow of a real-time session ({source.ticks} ticks, {frames} frames at {W}x{H} mono):")
        print(f"  tick -> projected frame lag: p50 {np.percentile(lag, 50):.1f} ms, p95 {np.percentile(lag, 95):.1f} "
              f"ms, max {lag.max():.1f} ms")
        print(f"  of which tick -> state read (recorder chunk ~10 ms + its 2 ms poll + disk): p50 "
              f"{np.percentile(read_lag, 50):.1f} ms, p95 {np.percentile(read_lag, 95):.1f} ms")
        print(f"  per frame: tail read + events {1e3 * np.median(reads):.2f} ms median, with render + warp "
              f"{1e3 * np.median(renders):.1f} ms median")

        run = _live_session(Path(tmp) / "thumbs", 8.0)
        thumbs = Thumbnails()
        folder = Path(tmp) / "thumbs"
        while run.poll() is None:
            thumbs.get("s1", folder, task.to_json())
            time.sleep(0.2)
        cost = thumbs.cost()
        print(f"dashboard thumbnail {thumbs.size[0]}x{thumbs.size[1]} at <= 2 Hz (follow + render + warp + JPEG, "
              f"its own thread): {cost['frames']} frames, mean {1e3 * cost['mean_s']:.1f} ms, max "
              f"{1e3 * cost['max_s']:.1f} ms per frame (= {100 * 2 * cost['mean_s']:.1f} % of one core at 2 Hz); set-up "
              f"once per session {cost['setup_s']:.2f} s")


if __name__ == "__main__":
    import sys

    main()
    if "--no-live" not in sys.argv:
        live()
