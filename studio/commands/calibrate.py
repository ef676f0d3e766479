"""`rehab-studio calibrate TASK --images FOLDER | --camera INDEX`: projector–camera calibration by
Gray-code structured light; writes the calibration file the task's `ar.calibration_file` names."""

from __future__ import annotations

from pathlib import Path

from studio.commands._output import add_json_flag, emit

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "calibrate", help="calibrate the projector against a depth camera (Gray codes)",
        description="Project the Gray-code sequence, decode what the camera saw, and fit the projector's "
                    "intrinsics and pose (cv2.calibrateCamera) on a non-flat scene. The camera's depth image "
                    "(depth.npy, metres along its optical axis) and intrinsics (camera.json: K, optional dist "
                    "and world_from_camera) give each decoded pixel its 3-D point. With --images, the folder "
                    "holds the captures in pattern order (sorted by name) and, by default, depth.npy and "
                    "camera.json.")
    parser.add_argument("task", help="task file (.json) with an ar section")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--images", metavar="FOLDER", help="captured images, one per pattern, in order")
    source.add_argument("--camera", metavar="INDEX", type=int,
                        help="capture live: show the patterns fullscreen and grab camera INDEX")
    parser.add_argument("--depth", metavar="FILE", help="depth image (.npy, metres) [FOLDER/depth.npy]")
    parser.add_argument("--camera-intrinsics", metavar="FILE", help="camera.json [FOLDER/camera.json]")
    parser.add_argument("-o", "--output", help="calibration file [the task's ar.calibration_file]")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def read_images(folder: Path) -> list:
    import cv2

    if not folder.is_dir():
        raise ValueError(f"--images {folder}: not a folder")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    images = []
    for path in files:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise ValueError(f"{path}: unreadable image")
        images.append(image)
    return images


def read_camera(path: Path) -> dict:
    import json

    import numpy as np

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        K = np.asarray(data["K"], float)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: needs a JSON object with K (3x3) ({exc})") from None
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f"{path}: K: must be a finite 3x3 matrix")
    pose = np.asarray(data["world_from_camera"], float) if data.get("world_from_camera") is not None else None
    if pose is not None and pose.shape != (4, 4):
        raise ValueError(f"{path}: world_from_camera: must be 4x4")
    return {"K": K, "world_from_camera": pose}


def read_depth(path: Path):
    import numpy as np

    try:
        depth = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read the depth image ({exc})") from None
    if depth.ndim != 2:
        raise ValueError(f"{path}: depth must be a 2-D array (metres), got shape {depth.shape}")
    return depth.astype(float)


def capture_live(index: int, patterns: list, width: int, height: int) -> list:
    import time

    import cv2

    from studio.ar.output import WindowSink

    capture = cv2.VideoCapture(index)
    if not capture.isOpened():
        raise ValueError(f"--camera {index}: no camera with that index")
    window = WindowSink(width, height)
    images = []
    try:
        for pattern in patterns:
            window.show(cv2.cvtColor(pattern, cv2.COLOR_GRAY2RGB))
            time.sleep(0.25)  # the projector and the camera's exposure settle
            for _ in range(3):
                capture.read()  # drop buffered frames
            ok, frame = capture.read()
            if not ok:
                raise ValueError(f"--camera {index}: the camera gave no image")
            images.append(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY))
    finally:
        window.close()
        capture.release()
    return images


def run(args) -> int:
    from studio.ar.calibration import calibrate_projector, correspondences, depth_to_points
    from studio.ar.graycode import decode_gray_code, gray_code_patterns
    from studio.ar.setup import ArSetup, save_calibration
    from studio.commands.validate import load_task

    task = load_task(args.task)
    setup = ArSetup.from_task(task, args.task)
    size = (setup.projector.width, setup.projector.height)
    output = Path(args.output) if args.output else setup.calibration_file
    if output is None:
        raise ValueError("-o: give the calibration file, or name one in the task's ar.calibration_file")
    folder = Path(args.images) if args.images else None
    patterns = gray_code_patterns(*size)
    images = read_images(folder) if folder else capture_live(args.camera, patterns, *size)
    depth_path = Path(args.depth) if args.depth else (folder / "depth.npy" if folder else None)
    camera_path = Path(args.camera_intrinsics) if args.camera_intrinsics else (folder / "camera.json" if folder else None)
    if depth_path is None or camera_path is None:
        raise ValueError("--depth and --camera-intrinsics: a live capture needs both (the depth camera's data)")
    depth, camera = read_depth(depth_path), read_camera(camera_path)
    x, y, valid = decode_gray_code(images, size)
    if depth.shape != x.shape:
        raise ValueError(f"{depth_path}: depth is {depth.shape[1]}x{depth.shape[0]}, the images are {x.shape[1]}x{x.shape[0]}")
    obj, img = correspondences(x, y, valid, depth_to_points(depth, camera["K"]), size)
    result = calibrate_projector(obj, img, size, camera["world_from_camera"])
    save_calibration(output, result)
    emit(args, {"output": str(output), "valid_pixels": int(valid.sum()), "points": result.points,
                "rms_px": result.rms_px, "K": result.K.tolist(), "dist": result.dist.tolist()},
         lambda d: f"wrote {d['output']}: {d['points']} points, reprojection RMS {d['rms_px']:.3f} px, "
                   f"f = {d['K'][0][0]:.1f}/{d['K'][1][1]:.1f} px, c = ({d['K'][0][2]:.1f}, {d['K'][1][2]:.1f})")
    return 0
