"""`rehab-studio project TASK`: the head-tracked AR view of a task, as the projector shows it."""

from __future__ import annotations

import os
import sys

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "project", help="show a task's projected AR view (projector window, frames, or the browser)",
        description="Render the task's scene for the viewer's eyes (off-axis, per eye), warp it onto the "
                    "task's screen as its projector sees it, and show it: fullscreen on the projector (GLFW, "
                    "needs a display and a GPU), as PNG frames in a folder (--output), or streamed to a "
                    "browser page on 127.0.0.1 (--serve).")
    parser.add_argument("task", help="task file (.json) with an ar section")
    parser.add_argument("--stereo", choices=("sbs", "sequential", "off"), default="off",
                        help="side-by-side, frame-sequential (for DLP-Link glasses) or mono [off]")
    parser.add_argument("--eye-from", nargs="+", default=["fixed"], metavar="SOURCE",
                        help="tracker | replay FILE (CSV time_s,x,y,z in metres) | fixed [fixed: the patient's "
                             "stance at ar.viewer.eye_height_m]")
    parser.add_argument("--session", metavar="SESSION_DIR",
                        help="replay a recorded patient session of this task (`rehab-studio run`): the arm "
                             "and the goals' progress as they were recorded")
    parser.add_argument("--follow", "--live", action="store_true", dest="follow",
                        help="with --session: follow a session while it runs (`run` or the dashboard), showing its "
                             "latest state, until it ends; a session that stops writing for "
                             "5 s without closing is reported as stalled (exit 1)")
    parser.add_argument("--simulate", action="store_true",
                        help="step the scene in MuJoCo (robot idle) and show live goal progress [a still scene]")
    out = parser.add_mutually_exclusive_group()
    out.add_argument("--output", metavar="FOLDER", help="write the frames as PNG files")
    out.add_argument("--serve", metavar="PORT", type=int, nargs="?", const=0,
                     help="stream the frames to a browser page on 127.0.0.1 (port 0: any free one)")
    parser.add_argument("--frames", type=int, help="stop after N frames [--output: 60; else until Ctrl+C]")
    parser.add_argument("--rate", type=float, help="frames per second [the projector's refresh_hz]")
    parser.add_argument("--tracker-camera", type=int, default=0, help="camera index for --eye-from tracker [0]")
    parser.add_argument("--camera-intrinsics", metavar="FILE", help="camera.json (K, dist) of the tracker camera")
    parser.add_argument("--marker-size-m", type=float, default=0.05, help="the glasses' marker side [0.05 m]")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def eye_source(args, setup, progress):
    from studio.ar import output

    kind, rest = args.eye_from[0], args.eye_from[1:]
    if kind == "fixed" and not rest:
        return output.fixed_source(setup, progress)
    if kind == "replay" and len(rest) == 1:
        return output.replay_source(rest[0], progress)
    if kind == "tracker" and not rest:
        if not args.camera_intrinsics:
            raise ValueError("--camera-intrinsics: --eye-from tracker needs the tracker camera's camera.json")
        from studio.commands.calibrate import read_camera

        camera = read_camera(__import__("pathlib").Path(args.camera_intrinsics))
        return output.tracker_source(setup, args.tracker_camera, camera["K"], None, args.marker_size_m, progress)
    raise ValueError(f"--eye-from: must be 'tracker', 'replay FILE' or 'fixed', got {' '.join(args.eye_from)!r}")


def run(args) -> int:
    from tasks.compile import compile_task

    from studio.ar import output
    from studio.ar.setup import ArSetup
    from studio.commands.validate import load_task

    task = load_task(args.task)
    setup = ArSetup.from_task(task, args.task)
    if args.frames is not None and args.frames < 1:
        raise ValueError(f"--frames: must be ≥ 1, got {args.frames}")
    rate = args.rate or setup.projector.refresh_hz
    if not rate > 0:
        raise ValueError(f"--rate: must be > 0, got {rate}")
    source = eye_source(args, setup, output.static_progress(task))
    scene = compile_task(task)
    if args.simulate and args.session:
        raise ValueError("--session: cannot be combined with --simulate")
    if args.simulate:
        source = output.simulated_source(scene, source)
    if args.follow and not args.session:
        raise ValueError("--follow: needs --session SESSION_DIR (the session to follow)")
    if args.session and not args.follow:
        source = output.recording_source(scene, args.session, source)
    projection = output.Projection(scene.model, setup, args.stereo, scene.make_data())
    if args.follow:  # after the set-up's seconds: following starts with the latest state
        projection.warm_up(source(0.0))
        source = output.LiveSessionSource(scene, args.session, source)
    frames = args.frames
    if args.output:
        sink, frames, realtime = output.FolderSink(args.output), frames or (None if args.follow else 60), args.follow
    elif args.serve is not None:
        sink, realtime = output.BrowserSink(args.serve), True
        print(f"projector view at {sink.url}", flush=True)
    else:
        if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
            raise ValueError("no display for the projector window: use --output FOLDER or --serve")
        sink, realtime = output.WindowSink(setup.projector.width, setup.projector.height), True
    try:
        count = output.run(projection, source, sink, frames, rate, realtime)
    finally:
        sink.close()
        projection.close()
    followed = source.report() if args.follow else None
    emit(args, {"frames": count, "failed": projection.failed, "held_eye": projection.held,
                "last_error": projection.last_error, "stereo": args.stereo,
                "output": args.output, "followed": followed},
         lambda d: f"{d['frames']} frames ({d['stereo']})" + (f" in {d['output']}" if d["output"] else "")
                   + (_followed_text(d["followed"]) if d["followed"] else "")
                   + (f"; {d['failed']} failed, last: {d['last_error']}" if d["failed"] else "")
                   + (f"; eye held {d['held_eye']} times: {d['last_error']}" if d["held_eye"] else ""))
    if followed is not None and followed["status"] == "stalled":
        print(f"rehab-studio project: the session in {args.session} stopped writing without closing "
              f"(its processes died?); followed to t = {followed['last_t']} s", file=sys.stderr)
        return 1
    return 0


def _followed_text(f: dict) -> str:
    lag = f["lag"]
    text = f"; followed the session to t = {f['last_t']} s ({f['status']})"
    return text + (f", tick-to-frame lag p50 {1000 * lag['p50_s']:.0f} ms, p95 {1000 * lag['p95_s']:.0f} ms"
                   if lag else "")
