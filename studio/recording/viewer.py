"""Serving a session in Rerun's web viewer, bound to 127.0.0.1 only.

rerun-sdk's Python `serve_grpc`/`serve_web_viewer` take no bind address, so this runs the `rerun`
command shipped in the same wheel (`python -m rerun`), whose `--bind` says where both its servers
(the web page and the gRPC data proxy) listen.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import tempfile
import urllib.parse
from pathlib import Path

from studio.recording.exports import default_target, export
from studio.recording.reading import open_session

HOST = "127.0.0.1"


def viewer_url(web_port: int, grpc_port: int) -> str:
    data = urllib.parse.quote(f"rerun+http://{HOST}:{grpc_port}/proxy", safe="")
    return f"http://{HOST}:{web_port}/?url={data}"


def command(rrd: Path, web_port: int, grpc_port: int) -> list[str]:
    return [sys.executable, "-m", "rerun", str(rrd), "--serve-web", "--bind", HOST,
            "--web-viewer-port", str(web_port), "--port", str(grpc_port)]


def serve_session(session_folder, web_port: int, grpc_port: int, open_browser: bool = False) -> int:
    """Serve until Ctrl-C (or the viewer exits); returns the exit code for the CLI."""
    session = open_session(session_folder)
    with tempfile.TemporaryDirectory(prefix="rehab-view-") as tmp:
        rrd = default_target(session.folder, "rrd")
        if not rrd.exists():  # look without leaving anything behind in the session folder
            rrd = export(session.folder, "rrd", Path(tmp) / "session.rrd").path
        # its own process group: `python -m rerun` is a wrapper around the viewer binary, and stopping
        # the group stops both
        process = subprocess.Popen(command(rrd, web_port, grpc_port), stdin=subprocess.DEVNULL,
                                   start_new_session=True)
        url = viewer_url(web_port, grpc_port)
        print(f"Rerun web viewer for {session.folder} at {url} (this machine only; Ctrl-C to stop)", flush=True)
        if open_browser:
            import webbrowser

            webbrowser.open(url)
        try:
            return 0 if process.wait() in (0, -2) else 1
        except KeyboardInterrupt:
            return 0
        finally:
            _stop_group(process)


def _stop_group(process: subprocess.Popen) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(5)
            time.sleep(0.2)  # the binary may outlive the wrapper by a moment
        except subprocess.TimeoutExpired:
            continue
