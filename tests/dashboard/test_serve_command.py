"""`rehab-studio clinic serve`: listens on 127.0.0.1 and asks for a login; bad options exit 2."""
import os
import socket
import subprocess
import sys

import httpx

from studio.cli import main


def test_serve_listens_on_localhost_and_wants_a_login(clinic, tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    process = subprocess.Popen([sys.executable, "-m", "studio", "clinic", "--db", clinic["url"], "serve", "--port",
                                str(port), "--sessions", str(tmp_path / "sessions")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=os.getcwd())
    try:
        line = process.stdout.readline()
        assert line.strip() == f"dashboard: http://127.0.0.1:{port}/", process.stderr.read() if not line else line
        with httpx.Client(base_url=f"http://127.0.0.1:{port}") as client:
            assert client.get("/login").status_code == 200
            assert client.get("/api/me").status_code == 401
            assert client.get("/static/dashboard.js").status_code == 200  # served by us, no CDN
    finally:
        process.terminate()
        process.wait(timeout=60)


def test_serve_refuses_bad_options_in_one_line(clinic, tmp_path, capsys):
    assert main(["clinic", "--db", clinic["url"], "serve", "--tasks", str(tmp_path / "none")]) == 2
    assert "--tasks:" in capsys.readouterr().err
    assert main(["clinic", "--db", clinic["url"], "serve", "--port", "70000"]) == 2
    assert "--port: must be 1..65535" in capsys.readouterr().err
