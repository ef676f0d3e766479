"""`rehab-studio view SESSION [--port P] [--open]`: a session in Rerun's web viewer, on 127.0.0.1."""

from __future__ import annotations

import socket


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "view", help="look at a recorded session in Rerun's web viewer (bound to 127.0.0.1)",
        description="Export the session to a Rerun recording (unless SESSION/exports/session.rrd exists) and "
                    "serve it with Rerun's web viewer on this machine only (127.0.0.1). Runs until Ctrl-C.")
    parser.add_argument("session", metavar="SESSION", help="session folder")
    parser.add_argument("--port", type=int, default=9090, help="web viewer port (default 9090; 0 = a free one)")
    parser.add_argument("--grpc-port", type=int, default=0, help="port of the data server (default: a free one)")
    parser.add_argument("--open", action="store_true", help="also open the page in the default browser")
    parser.set_defaults(run=run)


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(args) -> int:
    from studio.recording.viewer import serve_session

    for option, port in (("--port", args.port), ("--grpc-port", args.grpc_port)):
        if not 0 <= port <= 65535:
            raise ValueError(f"{option}: must be between 0 and 65535, got {port}")
    web, grpc = args.port or free_port(), args.grpc_port or free_port()
    return serve_session(args.session, web, grpc, open_browser=args.open)
