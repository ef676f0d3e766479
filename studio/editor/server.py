"""Serving the editor: viser on 127.0.0.1, or, for any other interface, viser on a private loopback
port behind the token gate (`studio.editor.auth`), whose URL with the token is printed at start.

    server = EditorServer(session, host="127.0.0.1", port=8080).start()
    print(server.url)
    ...
    server.stop()
"""

from __future__ import annotations

import contextlib
import io
import socket
import sys

from studio.editor.auth import TokenGate, is_loopback, new_token
from studio.editor.session import EditorSession


class PortInUse(ValueError):
    """The port asked for is taken (viser itself would quietly move to the next free one)."""

    def __init__(self, host: str, port: int):
        super().__init__(f"--port: {port} is already in use on {host} (another program listens there); "
                         "stop it or choose another port with --port")
        self.host, self.port = host, port


class EditorServer:
    def __init__(self, session: EditorSession, host: str = "127.0.0.1", port: int = 8080,
                 token: str | None = None, verbose: bool = False):
        self.session, self.host, self.requested_port, self.verbose = session, host, port, verbose
        self.gated = not is_loopback(host)
        self.token = (token or new_token()) if self.gated else None
        self.viser = None
        self.app = None
        self.gate: TokenGate | None = None

    def start(self) -> "EditorServer":
        import viser

        from studio.editor.app import EditorApp

        if self.gated:
            # viser gets a private loopback port; only the gate listens where the user asked.
            self.viser = self._viser(viser, "127.0.0.1", 0)
            self.gate = TokenGate(self.host, self.requested_port, self.viser.get_port(), self.token)
            try:
                self.gate.start()
            except OSError as exc:
                self.viser.stop()
                if self.requested_port and _port_taken(exc):
                    raise PortInUse(self.host, self.requested_port) from None
                raise
        else:
            self.viser = self._viser(viser, self.host, self.requested_port)
            if self.requested_port and self.viser.get_port() != self.requested_port:
                self.viser.stop()
                raise PortInUse(self.host, self.requested_port)
        self.app = EditorApp(self.viser, self.session)
        return self

    def _viser(self, viser, host: str, port: int):
        # viser always prints its own URL box; behind the gate that URL is the private one, so the
        # editor prints the URL to use itself (`url`).
        quiet = io.StringIO()
        with contextlib.redirect_stdout(quiet):
            server = viser.ViserServer(host=host, port=port, verbose=self.verbose, label="Rehab Studio editor")
        if self.verbose:
            sys.stdout.write(quiet.getvalue())
        return server

    @property
    def port(self) -> int:
        return self.gate.port if self.gate is not None else self.viser.get_port()

    @property
    def url(self) -> str:
        host = self.host
        if host in ("0.0.0.0", "::", ""):
            host = socket.gethostname()  # all interfaces: name this machine, which others can reach
        host = f"[{host}]" if ":" in host else host
        base = f"http://{host}:{self.port}/"
        return base + f"?token={self.token}" if self.gated else base

    def stop(self) -> None:
        if self.app is not None:
            self.app.close()
        if self.gate is not None:
            self.gate.stop()
        if self.viser is not None:
            self.viser.stop()
        self.session.close()


def _port_taken(exc: OSError) -> bool:
    import errno

    return exc.errno in (errno.EADDRINUSE, errno.EACCES)
