"""`rehab-studio run TASK`: a patient session on the robot (simulated by default), recorded.

TASK is a task file or a built-in template's name. The closing line says where the session was
recorded; `rehab-studio learn` reads that folder by signal name, `export` and `view` open it.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from studio.commands._output import add_json_flag, emit

MODES = ("practice", "demonstrate", "assist", "unassisted")
VIAS = {"kinesthetic": "kinesthetic", "telerobot": "telerobotic"}  # --via -> build's demonstration


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "run", help="run a patient session of a task (simulated robot and virtual patient by default)",
        description="Run a session: the task's haptics on the robot (sim: MuJoCo with a virtual patient; udp: a "
                    "real controller), goals tracked live, every signal recorded into a session folder. Modes: "
                    "practice (the patient alone), demonstrate (a therapist with the patient), assist (a learnt "
                    "model in the loop, --model), unassisted (a baseline without help).")
    parser.add_argument("task", metavar="TASK", help="task file (.json) or a template name (see `templates`)")
    parser.add_argument("--robot", choices=("sim", "udp"), default="sim", help="sim (default) or udp")
    parser.add_argument("--controller", help="udp: the controller's HOST:PORT")
    parser.add_argument("--key", help="udp: the HMAC key file (readable by you only)")
    parser.add_argument("--approach", action="store_true",
                        help="udp: first move the arm by itself, slowly (tool <= 0.1 m/s, stopped by a 20 N touch), "
                             "to a start held from the first tick (the drawer's handle, the harness); hands off it "
                             "meanwhile. Without it such a task is refused while the tool is away")
    parser.add_argument("--mode", choices=MODES, default="practice", help="session mode (default practice)")
    parser.add_argument("--via", choices=VIAS, default="kinesthetic",
                        help="demonstrate: the therapist's hand on the robot (kinesthetic, default) or on a haptic "
                             "master over a telerobot (telerobot; the master is recorded as master.*)")
    parser.add_argument("--model", help="assist: a model file from `rehab-studio learn`")
    parser.add_argument("--seconds", type=float, default=60.0, help="session length in seconds (default 60)")
    parser.add_argument("--realtime", action="store_true",
                        help="pace the loop against the wall clock (default: simulated time, as fast as it goes; a udp "
                             "robot is always paced)")
    parser.add_argument("-o", "--output", help="session folder to write (default sessions/TASK-DATE-TIME)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the virtual humans (default 0)")
    parser.add_argument("--markers", default="auto", metavar="SOURCE",
                        help="arm markers (hand, elbow, shoulder) to record: udp://HOST:PORT (the tracker's "
                             "Appendix D stream, e.g. `rehab-studio markers stream`; use with --realtime), a "
                             "marker CSV to replay, virtual (the virtual patient's arm), none [auto: virtual "
                             "in sim, else none]")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from studio.session import build
    from studio.session import realtime as rt
    from studio.session.assist import load_checked_model
    from studio.session.runtime import run_recorded

    if not (math.isfinite(args.seconds) and 0 < args.seconds <= 24 * 3600):
        raise ValueError(f"--seconds: must be between 0 and 86400 (got {args.seconds:g})")
    task = _task(args.task)
    model = load_checked_model(args.model, task) if args.model else None
    if args.mode == "assist" and model is None:
        raise ValueError("--model: the assist mode needs a model file (rehab-studio learn ... -o model.json)")
    if args.via != "kinesthetic" and args.mode != "demonstrate":
        raise ValueError(f"--via: {args.via} is a way to demonstrate; use it with --mode demonstrate")
    controller = _address(args.controller) if args.robot == "udp" else None
    if args.approach and args.robot != "udp":
        raise ValueError("--approach: moves a real arm to its start; in sim the arm starts there (use --robot udp)")
    if args.approach:
        print("note: the arm moves by itself to the task's start: keep hands off it until the session starts",
              file=sys.stderr, flush=True)
    realtime = args.realtime or args.robot == "udp"  # a real robot keeps its own time: ticks are paced to it
    session = build(task, robot=args.robot, mode=args.mode, model=model,
                    human="virtual" if args.robot == "sim" else None, seed=args.seed, controller=controller,
                    key_file=args.key, markers=args.markers, demonstration=VIAS[args.via], approach=args.approach)
    if session.markers is not None and session.markers.feed.source.startswith("udp://"):
        print(f"note: arm markers from {session.markers.feed.source}", file=sys.stderr, flush=True)
        if not realtime:
            print("note: a live marker stream runs on the wall clock; without --realtime the session's time runs "
                  "faster and the markers' times are compressed", file=sys.stderr, flush=True)
    folder = Path(args.output or f"sessions/{_slug(task.name)}-{time.strftime('%Y%m%d-%H%M%S')}")
    parameters = {"mode": args.mode, "robot": args.robot, "seconds": args.seconds, "realtime": realtime,
                  "seed": args.seed, "model": str(args.model) if args.model else None,
                  "demonstration": VIAS[args.via] if args.mode == "demonstrate" else None}
    if realtime and not args.realtime:
        print("note: a udp robot runs on the wall clock: the session runs in real time", file=sys.stderr)
    notes = rt.prepare() if realtime else []
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    bar = _ProgressBar(args.seconds, enabled=not args.json)
    started = time.perf_counter()
    try:
        status, summary = run_recorded(session, folder, args.seconds, parameters, realtime=realtime,
                                       callback=bar.show)
    finally:
        if realtime:
            rt.restore()
        bar.done()
    wall = time.perf_counter() - started
    lateness = session.lateness_report()
    session.close()
    result = {"task": task.name, "mode": args.mode, "robot": args.robot, "status": status,
              "simulated_s": round(session.time, 6), "wall_s": round(wall, 3),
              "speed": round(session.time / wall, 2) if wall > 0 else None,
              "goals": {gid: {**score.to_json(), "type": session.scenarios[gid].goal["type"]}
                        for gid, score in session.progress().items()},
              "safety": session.loop.safety.tripped, "lateness": lateness, "notes": notes,
              "recorded": str(folder), "ticks": summary.ticks, "dropped": summary.dropped,
              "markers": session.markers.summary() if session.markers is not None else None}
    emit(args, result, as_text)
    # a stop asked for (Ctrl-C) is not an error; a lost driver is
    return 1 if session.loop.stop_reason is not None else 0


def _task(name: str):
    from tasks import templates

    from studio.commands.validate import load_task

    if Path(name).exists() or name.endswith(".json"):
        return load_task(name)
    if name in templates.names():
        return templates.make(name)
    raise ValueError(f"TASK: {name!r} is neither a task file nor a template (templates: {', '.join(templates.names())})")


def _address(text: str | None) -> tuple[str, int]:
    if not text or ":" not in text:
        raise ValueError("--controller: give the controller's address as HOST:PORT")
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--controller: port must be 1..65535, got {port!r}")
    return host, int(port)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in name.lower()).strip("-") or "session"


class _ProgressBar:
    """One line on stderr, redrawn: time, goal progress, safety state."""

    def __init__(self, seconds: float, enabled: bool):
        self.seconds, self.enabled = seconds, enabled and sys.stderr.isatty()

    def show(self, session) -> None:
        if not self.enabled:
            return
        share = session.mean_progress_cached
        filled = int(round(30 * share))
        hold = f"  HOLD ({session.loop.safety.tripped})" if session.loop.safety.tripped else ""
        sys.stderr.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] goals {100 * share:3.0f}%  "
                         f"{session.time:6.1f}/{self.seconds:g} s{hold}   ")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def as_text(d: dict) -> str:
    speed = f", {d['speed']:.1f}x real time" if d.get("speed") else ""
    lines = [f"{d['task']}: {d['mode']} on the {d['robot']} robot, {d['simulated_s']:g} s in {d['wall_s']:.1f} s"
             f"{speed}; {d['status']}"]
    for gid, g in d["goals"].items():
        lines.append(f"  {gid} ({g['type']}): {100 * g['progress']:.0f}% of the goal"
                     f"{' - reached' if g['done'] else ''}")
    if d["safety"]:
        lines.append(f"safety: held ({d['safety']})")
    if d["lateness"]:
        late = d["lateness"]
        lines.append(f"lateness p50 {late['p50_s'] * 1e6:.0f} us, p99 {late['p99_s'] * 1e6:.0f} us, "
                     f"max {late['max_s'] * 1e6:.0f} us, {late['late_ticks']} late ticks")
    lines.append(f"recorded in {d['recorded']} ({d['ticks']} ticks, {d['dropped']} dropped)")
    return "\n".join(lines)
