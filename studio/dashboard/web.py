"""What every dashboard page and endpoint shares: who is calling (the login token, from the
`Authorization` header or the cookie), the JSON endpoint wrapper, id parsing, and the plain HTML
pages for messages."""
from __future__ import annotations

import asyncio

from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse

from studio.clinic import store as clinic_store
from studio.clinic.access import Principal
from studio.clinic.errors import AccessDenied, AuthenticationFailed, ClinicError

COOKIE = "rs_token"


def _token(request: Request) -> str | None:
    header = request.headers.get("authorization", "")
    if header.lower().startswith("bearer "):
        return header[7:].strip() or None
    return request.cookies.get(COOKIE) or None


def _principal(request: Request) -> Principal:
    token = _token(request)
    if token is None:
        raise AuthenticationFailed("login: this page needs a login (no token was sent)")
    return clinic_store.from_token(request.app.state.dash.store, token)


def _int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, str) and value.isdigit():
            return int(value)
        raise ClinicError(f"{name}: must be an integer id")
    return value


def _error_page(status: int, title: str, message) -> HTMLResponse:
    return HTMLResponse(_page(title, f"<h1>{_esc(title)}</h1><p class=error>{_esc(message)}</p>"
                                     f"<p><a href=\"/\">back</a></p>"), status_code=status)


def _esc(value) -> str:
    import html

    return html.escape(str(value))


def _page(title: str, body: str) -> str:
    return (f"<!doctype html><html><head><meta charset=utf-8><title>{_esc(title)}</title>"
            f"<link rel=stylesheet href=/static/dashboard.css></head><body class=page>{body}</body></html>")


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def api(handler):
    """A JSON endpoint: the caller authenticated, clinic errors turned into clear JSON messages."""
    async def endpoint(request: Request):
        try:
            principal = await asyncio.to_thread(_principal, request)
            return await handler(request, principal, request.app.state.dash)
        except AuthenticationFailed as exc:
            return _error(401, str(exc))
        except AccessDenied as exc:
            return _error(403, str(exc))
        except KeyError as exc:
            return _error(404, str(exc.args[0]) if exc.args else "not found")
        except (ClinicError, ValueError) as exc:
            return _error(400, str(exc))
    return endpoint
