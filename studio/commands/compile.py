"""`rehab-studio compile FILE -o scene.xml`: compile a task into a MuJoCo scene (MJCF)."""

from __future__ import annotations

from pathlib import Path

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("compile", help="compile a task file to MuJoCo MJCF",
                                   description="Build the task's MuJoCo scene (robot, tool, objects, stance) "
                                               "with MjSpec and write its MJCF. The same task always gives "
                                               "the same MJCF.")
    parser.add_argument("file", help="task file (.json)")
    parser.add_argument("-o", "--output", required=True, help="MJCF file to write (.xml)")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from tasks.compile import compile_task

    from studio.commands.validate import load_task

    scene = compile_task(load_task(args.file))
    path = Path(args.output)
    write_output(path, scene.xml)
    model = scene.model
    emit(args, {"file": args.file, "output": str(path), "bodies": model.nbody, "geoms": model.ngeom,
                "joints": model.njnt, "actuators": model.nu, "objects": scene.bodies,
                "goals": {k: v.to_json() for k, v in scene.goals.items()},
                "home": scene.home.to_json() if scene.home is not None else None},
         lambda d: f"wrote {d['output']} ({d['bodies']} bodies, {d['geoms']} geoms, {d['actuators']} actuators)\n"
                   f"robot start: {scene.home.describe() if scene.home is not None else 'no robot'}")
    return 0


def write_output(path: Path, text: str) -> None:
    """Write `text` to `path`; a folder or an unwritable place is invalid input naming the path."""
    if path.is_dir():
        raise ValueError(f"-o {path}: is a folder, give a file name (e.g. {path / 'scene.xml'})")
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"-o {path}: cannot write ({exc.strerror or exc})") from None
