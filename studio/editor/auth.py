"""Access token for an editor bound beyond this machine.

viser serves its page and websocket without any authentication, so when the editor listens on an
interface other than loopback, viser itself is bound to 127.0.0.1 on a private port and this gate
listens on the public address in front of it. The gate reads each connection's HTTP request head
and forwards the connection only if it carries the token:

- `GET /?token=T` (the URL printed at start) answers `303` to the same URL without the token and
  sets an HttpOnly, SameSite=Lax cookie (sent on top-level navigation and same-site
  requests only, so another site cannot ride on it) holding it;
- any request (page, assets, the websocket upgrade) with that cookie is piped to viser unchanged;
- anything else gets `401` and is closed, before a single byte reaches viser.

Browsers send same-origin cookies with websocket handshakes, which is what lets viser's own client
(which drops the page's query string when it opens its socket) pass the gate.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import secrets
import socket
import threading
from http.cookies import CookieError, SimpleCookie
from urllib.parse import parse_qsl, urlencode, urlsplit

MAX_HEAD_BYTES = 16 * 1024
HEAD_TIMEOUT_S = 10.0


def new_token() -> str:
    return secrets.token_urlsafe(24)


def is_loopback(host: str) -> bool:
    """True for addresses that only this machine can reach (127.0.0.0/8, ::1, 'localhost')."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def cookie_name(port: int) -> str:
    # Cookies are scoped by host, not port: name them per port so two editors don't clash.
    return f"rehab_studio_token_{port}"


class TokenGate:
    """A TCP front door on (`host`, `port`) that forwards authenticated connections to
    127.0.0.1:`upstream_port`. `start()` returns once listening; `port` is then the bound port."""

    def __init__(self, host: str, port: int, upstream_port: int, token: str):
        if len(token) < 16:
            raise ValueError("token: must be at least 16 characters")
        self.host, self.port, self.upstream_port, self.token = host, port, upstream_port, token
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: asyncio.base_events.Server | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        ready = threading.Event()
        errors: list[BaseException] = []

        def run() -> None:
            self._loop = asyncio.new_event_loop()
            try:
                self._server = self._loop.run_until_complete(
                    asyncio.start_server(self._handle, self.host, self.port, reuse_address=True))
                self.port = self._server.sockets[0].getsockname()[1]
            except OSError as exc:
                errors.append(exc)
                ready.set()
                return
            ready.set()
            self._loop.run_forever()

        self._thread = threading.Thread(target=run, name="editor-token-gate", daemon=True)
        self._thread.start()
        ready.wait()
        if errors:
            raise errors[0]

    def stop(self) -> None:
        if self._loop is None or self._server is None:
            return
        loop, server = self._loop, self._server

        async def close() -> None:
            server.close()
            loop.stop()

        asyncio.run_coroutine_threadsafe(close(), loop)
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    # -- per connection -------------------------------------------------------------------------

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), HEAD_TIMEOUT_S)
        except (asyncio.TimeoutError, asyncio.IncompleteReadError, asyncio.LimitOverrunError,
                ConnectionError):
            writer.close()
            return
        if len(head) > MAX_HEAD_BYTES:
            await _respond(writer, 431, "Request Header Fields Too Large", b"request head too large\n")
            return
        target, headers = _parse_head(head)
        if target is None:
            await _respond(writer, 400, "Bad Request", b"malformed request\n")
            return
        decision = self._decide(target, headers)
        if decision == "forward":
            await self._forward(head, reader, writer)
        elif decision == "set-cookie":
            await _respond(writer, 303, "See Other", b"", extra=[
                ("Location", _without_token(target)),
                ("Set-Cookie", f"{cookie_name(self.port)}={self.token}; HttpOnly; SameSite=Lax; Path=/"),
            ])
        else:
            await _respond(writer, 401, "Unauthorized",
                           b"Rehab Studio editor: open the URL with ?token=... printed when it started.\n")

    def _decide(self, target: str, headers: dict[str, str]) -> str:
        if self._matches(_cookie_value(headers.get("cookie", ""), cookie_name(self.port))):
            return "forward"
        query = dict(parse_qsl(urlsplit(target).query, keep_blank_values=True))
        if self._matches(query.get("token")):
            return "set-cookie"
        return "refuse"

    def _matches(self, candidate: str | None) -> bool:
        return candidate is not None and hmac.compare_digest(candidate.encode(), self.token.encode())

    async def _forward(self, head: bytes, reader: asyncio.StreamReader,
                       writer: asyncio.StreamWriter) -> None:
        try:
            up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.upstream_port)
        except OSError:
            await _respond(writer, 502, "Bad Gateway", b"editor not running\n")
            return
        up_writer.write(head)
        await asyncio.gather(_pipe(reader, up_writer), _pipe(up_reader, writer))


async def _pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
    try:
        while chunk := await reader.read(65536):
            writer.write(chunk)
            await writer.drain()
    except (ConnectionError, asyncio.CancelledError):
        pass
    finally:
        try:
            writer.close()
        except (ConnectionError, RuntimeError):
            pass


async def _respond(writer: asyncio.StreamWriter, code: int, reason: str, body: bytes,
                   extra: list[tuple[str, str]] = ()) -> None:
    lines = [f"HTTP/1.1 {code} {reason}", "Content-Type: text/plain; charset=utf-8",
             f"Content-Length: {len(body)}", "Connection: close", *(f"{k}: {v}" for k, v in extra)]
    try:
        writer.write(("\r\n".join(lines) + "\r\n\r\n").encode() + body)
        await writer.drain()
    except ConnectionError:
        pass
    finally:
        writer.close()


def _parse_head(head: bytes) -> tuple[str | None, dict[str, str]]:
    try:
        text = head.decode("latin-1")
    except UnicodeDecodeError:  # pragma: no cover - latin-1 decodes any byte
        return None, {}
    lines = text.split("\r\n")
    parts = lines[0].split(" ")
    if len(parts) != 3 or not parts[2].startswith("HTTP/"):
        return None, {}
    headers: dict[str, str] = {}
    for line in lines[1:]:
        if ":" in line:
            key, _, value = line.partition(":")
            headers[key.strip().lower()] = value.strip()
    return parts[1], headers


def _cookie_value(header: str, name: str) -> str | None:
    cookies = SimpleCookie()
    try:
        cookies.load(header)
    except CookieError:
        return None
    morsel = cookies.get(name)
    return morsel.value if morsel is not None else None


def _without_token(target: str) -> str:
    parts = urlsplit(target)
    query = [(k, v) for k, v in parse_qsl(parts.query, keep_blank_values=True) if k != "token"]
    path = parts.path or "/"
    return path + ("?" + urlencode(query) if query else "")


def free_loopback_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]
