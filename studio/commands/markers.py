"""`rehab-studio markers listen|replay|stream`: the arm-marker stream of thesis Appendix D (UDP,
num_markers × [x, y, z, visible] float64, mm on the wire, 20 Hz)."""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("markers", help="receive, replay or stream hand/elbow/shoulder markers (UDP)",
                                   description=__doc__)
    sub = parser.add_subparsers(dest="markers_command", metavar="ACTION")
    sub.required = True
    listen = sub.add_parser("listen", help="receive a stream into a CSV file (compare arm reads it)")
    listen.add_argument("--host", default="127.0.0.1")
    listen.add_argument("--port", type=int, default=30001, help="UDP port (0: any free one) [30001]")
    listen.add_argument("-o", "--output", required=True, help="CSV file (time_s, NAME_x/y/z in m, NAME_visible)")
    listen.add_argument("--samples", type=int, help="stop after N good samples")
    listen.add_argument("--seconds", type=float, help="stop after S seconds")
    add_json_flag(listen)
    listen.set_defaults(run=run_listen)
    replay = sub.add_parser("replay", help="send a recorded marker CSV at its own timing")
    replay.add_argument("file", help="CSV written by `markers listen`")
    replay.add_argument("--to", default="127.0.0.1:30001", metavar="HOST:PORT")
    replay.add_argument("--fast", action="store_true", help="as fast as possible, not at the file's timing")
    add_json_flag(replay)
    replay.set_defaults(run=run_replay)
    stream = sub.add_parser("stream", help="track the markers with a camera (ArUco) and stream them at 20 Hz")
    stream.add_argument("--camera", type=int, default=0, help="camera index [0]")
    stream.add_argument("--camera-intrinsics", required=True, metavar="FILE", help="camera.json (K, world_from_camera)")
    stream.add_argument("--marker-size-m", type=float, default=0.05)
    stream.add_argument("--to", default="127.0.0.1:30001", metavar="HOST:PORT")
    stream.add_argument("--seconds", type=float, help="stop after S seconds [until Ctrl+C]")
    stream.set_defaults(run=run_stream)


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--to: must be HOST:PORT, got {text!r}")
    return host, int(port)


def run_listen(args) -> int:
    import time

    import numpy as np

    from studio.ar.markers import MarkerReceiver, write_marker_csv

    for name in ("samples", "seconds"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            raise ValueError(f"--{name}: must be > 0, got {value}")
    receiver = MarkerReceiver(host=args.host, port=args.port)
    print(f"listening on {args.host}:{receiver.port}", flush=True)
    start = time.monotonic()
    try:
        while (args.samples is None or len(receiver.samples) < args.samples) and \
                (args.seconds is None or time.monotonic() - start < args.seconds):
            receiver.poll(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        receiver.close()
    got = receiver.samples[:args.samples] if args.samples else receiver.samples
    if got:
        t = np.array([s.t for s in got])
        write_marker_csv(args.output, t - t[0], np.array([s.positions_m for s in got]),
                         np.array([s.visible for s in got]))
    emit(args, {"samples": len(got), "rejected": receiver.rejected, "last_error": receiver.last_error,
                "output": args.output if got else None},
         lambda d: f"{d['samples']} samples" + (f" -> {d['output']}" if d["output"] else "")
                   + (f"; {d['rejected']} malformed packets rejected ({d['last_error']})" if d["rejected"] else ""))
    return 0


def run_replay(args) -> int:
    from studio.ar.markers import MarkerSender, replay

    host, port = _address(args.to)
    sender = MarkerSender(host, port)
    try:
        count = replay(args.file, sender, realtime=not args.fast)
    finally:
        sender.close()
    emit(args, {"sent": count, "to": args.to}, lambda d: f"sent {d['sent']} samples to {d['to']}")
    return 0


def run_stream(args) -> int:
    import time
    from pathlib import Path

    import cv2

    from studio.ar.markers import RATE_HZ, MarkerSender
    from studio.ar.tracking import ArmMarkers, MarkerTracker
    from studio.commands.calibrate import read_camera

    camera = read_camera(Path(args.camera_intrinsics))
    host, port = _address(args.to)
    capture = cv2.VideoCapture(args.camera)
    if not capture.isOpened():
        raise ValueError(f"--camera {args.camera}: no camera with that index")
    arm = ArmMarkers(MarkerTracker(camera["K"], None, args.marker_size_m, camera["world_from_camera"]))
    sender = MarkerSender(host, port)
    start, sent = time.monotonic(), 0
    try:
        while args.seconds is None or time.monotonic() - start < args.seconds:
            ok, frame = capture.read()
            if ok:
                sender.send(*arm.sample(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)))
                sent += 1
            time.sleep(max(0.0, start + sent / RATE_HZ - time.monotonic()))
    except KeyboardInterrupt:
        pass
    finally:
        sender.close()
        capture.release()
    print(f"sent {sent} samples to {args.to}")
    return 0
