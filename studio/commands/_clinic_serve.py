"""`rehab-studio clinic serve`: the therapist's dashboard (studio.dashboard.app) on this machine.

Registered by `studio.commands.clinic` as its `serve` subcommand (the leading underscore keeps it out of the top-level commands).
"""
from __future__ import annotations

from pathlib import Path


def register(commands) -> None:
    p = commands.add_parser("serve", help="the therapist's dashboard in the browser: patients, live sessions, "
                                          "controls, demonstrations and models (login with clinic users)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8800, help="port (default 8800)")
    p.add_argument("--sessions", type=Path, default=Path("sessions"),
                   help="folder of the recorded session folders (default ./sessions)")
    p.add_argument("--tasks", type=Path, help="a folder of task files (*.json) to assign, besides the templates")
    p.add_argument("--models", type=Path, help="where learnt model files go (default SESSIONS/models)")
    p.set_defaults(run=_serve)


def _serve(args) -> int:
    from studio.clinic.store import ClinicStore
    from studio.dashboard.app import DashboardConfig, serve

    if not 0 < args.port < 65536:
        raise ValueError(f"--port: must be 1..65535, got {args.port}")
    if args.tasks is not None and not args.tasks.is_dir():
        raise ValueError(f"--tasks: {args.tasks} is not a folder")
    ClinicStore(args.db).close()  # a missing or old schema is refused here, with its message
    config = DashboardConfig(db_url=args.db, sessions_dir=args.sessions, tasks_dir=args.tasks, models_dir=args.models)
    serve(config, host=args.host, port=args.port, ready=lambda url: print(f"dashboard: {url}", flush=True))
    return 0
