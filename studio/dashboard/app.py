"""The therapist's dashboard: a small ASGI app (Starlette, served by uvicorn) over the clinic store
and the live session manager.

    app = create_app(DashboardConfig(db_url="sqlite:///clinic.db", sessions_dir=Path("sessions")))
    serve(config, host="127.0.0.1", port=8800)          # `rehab-studio clinic serve`

Why not viser (the editor's stack): a viser server has one scene shared by every client, while the
dashboard is multi-user: each login sees what its role allows (a patient only their own sessions),
and every request carries who makes it, for the audit log. Plain HTTP + JSON + Server-Sent Events
give that with a login cookie; the page is plain JS with canvas plots, every asset served from
`studio/dashboard/static` (works offline, no CDN).

Auth: POST /api/login sets an HttpOnly, SameSite=Strict cookie with the clinic's login token
(`studio.clinic.store.login`); `Authorization: Bearer TOKEN` works too. No token, an unknown one or
an expired one gets 401 and a message. Errors are JSON {"error": "field: rule"}.
"""
from __future__ import annotations

import asyncio
import contextlib
import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, RedirectResponse, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from studio.clinic import records, store as clinic_store
from studio.clinic.access import Principal, require
from studio.clinic.errors import AccessDenied, AuthenticationFailed, ClinicError
from studio.dashboard import app_records as data
from studio.dashboard.live import CONTROLS, LiveManager, SessionSpec
from studio.dashboard.web import COOKIE, _error, _error_page, _esc, _int, _page, _principal, _token, api
from studio.session.difficulty import require_level

STATIC = Path(__file__).with_name("static")
STREAM_RATE_HZ = 30.0  # the live view's updates, at most (plots are decimated to this)
STREAM_REAUTH_S = 30.0  # the live stream checks its token this often
MAX_SECONDS = 3600.0


@dataclass
class DashboardConfig:
    db_url: str | None = None
    sessions_dir: Path = Path("sessions")
    tasks_dir: Path | None = None
    models_dir: Path | None = None  # default: SESSIONS_DIR/models
    secure_cookie: bool = False  # set behind TLS


class Dashboard:
    """The app's state: the clinic store, the task catalog, the live sessions and who started each."""

    def __init__(self, config: DashboardConfig):
        self.config = config
        self.store = clinic_store.ClinicStore(config.db_url)
        self.catalog = data.task_catalog(config.tasks_dir)
        self.models_dir = Path(config.models_dir or Path(config.sessions_dir) / "models")
        self.starters: dict[str, Principal] = {}
        self.live = LiveManager(config.sessions_dir, on_ended=self._index)

    def _index(self, live) -> None:
        """A finished session goes into the clinic's records (its patient's sessions)."""
        principal = self.starters.get(live.id)
        if principal is None or not (live.folder / "metadata.json").is_file():
            return
        row = records.add_session(self.store, principal, str(live.folder), live.spec.patient_id)
        live.clinic_session_id = row["id"]

    def close(self) -> None:
        self.live.close()
        self.store.close()


# ----------------------------------------------------------------------------------- helpers

async def _body(request: Request) -> dict:
    try:
        body = await request.json()
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ClinicError("request: the body must be JSON") from None
    if not isinstance(body, dict):
        raise ClinicError("request: the body must be a JSON object")
    return body


# ------------------------------------------------------------------------------------- pages

async def page_login(request: Request):
    return FileResponse(STATIC / "login.html")


async def page_dashboard(request: Request):
    try:
        await asyncio.to_thread(_principal, request)
    except AuthenticationFailed:
        return RedirectResponse("/login", status_code=303)
    return FileResponse(STATIC / "dashboard.html")


async def page_session(request: Request):
    """A recorded session's page: its record, demonstration mark, and links to its report."""
    try:
        principal = await asyncio.to_thread(_principal, request)
        sid = _int(request.path_params["session_id"], "session")
        detail = await asyncio.to_thread(data.session_detail, request.app.state.dash.store, principal, sid)
    except AuthenticationFailed:
        return RedirectResponse("/login", status_code=303)
    except AccessDenied as exc:
        return _error_page(403, "Refused", exc)
    except ClinicError as exc:
        return _error_page(404, "Not found", exc)
    rows = "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in sorted(detail["metrics"].items()))
    body = (f"<h1>Session {detail['id']}: {_esc(detail['task'])}</h1>"
            f"<p>patient {detail['patient_id']} · mode {_esc(detail['mode'])} · started {_esc(detail['started_at'])} · "
            f"{detail['duration_s']:.1f} s · demonstration: {_esc(detail['quality'] or 'not marked')}</p>"
            f"<table id=metrics>{rows}</table><p><a id=report href=\"/sessions/{detail['id']}/report\">report</a> · "
            f"<a href=\"/sessions/{detail['id']}/metrics.csv\">metrics CSV</a> · <a href=\"/\">back</a></p>")
    return HTMLResponse(_page(f"Session {detail['id']}", body))


# --------------------------------------------------------------------------------------- API

async def login(request: Request):
    dash = request.app.state.dash
    try:
        body = await _body(request)
        user, password = body.get("username"), body.get("password")
        if not isinstance(user, str) or not isinstance(password, str):
            raise ClinicError("login: username and password are both needed")
        principal, token = await asyncio.to_thread(clinic_store.login, dash.store, user, password)
    except AuthenticationFailed as exc:
        return _error(401, str(exc))
    except ClinicError as exc:
        return _error(400, str(exc))
    response = JSONResponse({"username": principal.username, "role": principal.role,
                             "patient_id": principal.patient_id})
    response.set_cookie(COOKIE, token, httponly=True, samesite="strict", secure=dash.config.secure_cookie,
                        max_age=12 * 3600)
    return response


async def logout(request: Request):
    token = _token(request)
    if token:
        await asyncio.to_thread(clinic_store.logout, request.app.state.dash.store, token)
    response = JSONResponse({"ok": True})
    response.delete_cookie(COOKIE)
    return response


@api
async def me(request, principal, dash):
    return JSONResponse({"username": principal.username, "role": principal.role,
                         "patient_id": principal.patient_id, "controls": principal.role in ("admin", "therapist")})


@api
async def patients(request, principal, dash):
    rows = await asyncio.to_thread(records.list_patients, dash.store, principal)
    return JSONResponse([{"id": p["id"], "code": p["code"], "name": p["name"], "affected_side": p["affected_side"],
                          "diagnosis_code": p["diagnosis_code"]} for p in rows])


@api
async def sessions(request, principal, dash):
    patient = request.query_params.get("patient")
    patient_id = _int(patient, "patient") if patient else None

    def read():
        rows = records.list_sessions(dash.store, principal, patient_id)
        marks = data.session_qualities(dash.store, principal, [r["id"] for r in rows]) if rows else {}
        return [{**r, "quality": marks.get(r["id"])} for r in rows]
    return JSONResponse(await asyncio.to_thread(read))


@api
async def tasks(request, principal, dash):
    require(principal, "session.read", patient_id=principal.patient_id if principal.role == "patient" else None)
    return JSONResponse([data.task_summary(n, d) for n, d in sorted(dash.catalog.items())])


@api
async def models(request, principal, dash):
    patient = request.query_params.get("patient")
    rows = await asyncio.to_thread(data.list_models, dash.store, principal, _int(patient, "patient") if patient else None)
    return JSONResponse(rows)


@api
async def learn(request, principal, dash):
    body = await _body(request)
    ids = body.get("session_ids")
    if not isinstance(ids, list):
        raise ClinicError("session_ids: must be a list of recorded session ids")
    result = await asyncio.to_thread(data.learn_model, dash.store, principal, [_int(i, "session_ids[]") for i in ids],
                                     dash.models_dir)
    return JSONResponse(result)


@api
async def mark(request, principal, dash):
    body = await _body(request)
    sid = _int(request.path_params["session_id"], "session")
    return JSONResponse(await asyncio.to_thread(data.mark_demonstration, dash.store, principal, sid, body.get("quality")))


@api
async def live_list(request, principal, dash):
    return JSONResponse(_visible(dash, principal))


def _visible(dash: Dashboard, principal: Principal) -> list[dict]:
    return dash.live.snapshot(principal.patient_id if principal.role == "patient" else None)


def _spec(body: dict, dash: Dashboard, principal: Principal) -> SessionSpec:
    """A session spec from the start form, every field checked (names the field and the rule)."""
    document = data.resolve_task(dash.catalog, body.get("task"))
    patient_id = data.check_patient(dash.store, principal, body.get("patient_id"))
    robot = body.get("robot", "sim")
    if robot not in ("sim", "udp"):
        raise ClinicError("robot: must be sim or udp")
    mode = body.get("mode", "practice")
    if mode not in ("practice", "demonstrate", "assist", "unassisted"):
        raise ClinicError("mode: must be practice, demonstrate, assist or unassisted")
    seconds = body.get("seconds", 60)
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0 < seconds <= MAX_SECONDS:
        raise ClinicError(f"seconds: must be a number of seconds in (0, {MAX_SECONDS:g}]")
    difficulty = body.get("difficulty") or None
    if difficulty is not None:
        require_level(document, difficulty)
    controller, key_file, approach = None, None, False
    if robot == "udp":
        text = str(body.get("controller") or "")
        host, _, port = text.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ClinicError("controller: give the robot controller's address as HOST:PORT")
        controller, key_file = (host, int(port)), body.get("key_file")
        approach = body.get("approach", False)
        if not isinstance(approach, bool):
            raise ClinicError("approach: must be true or false")
        if not key_file or not Path(key_file).is_file():
            raise ClinicError(f"key_file: the udp link's HMAC key file {key_file!r} does not exist")
    model_id, model_path = body.get("model_id"), None
    if model_id is not None:
        model_path = str(data.model_for_session(dash.store, principal, model_id, patient_id, document, dash.models_dir))
    elif mode == "assist":
        raise ClinicError("model_id: the assist mode needs a learnt model of this patient and task")
    realtime = robot == "udp" or bool(body.get("realtime", False))  # a real robot runs on the wall clock
    limits = _patient_limits(body.get("patient_limits"))
    return SessionSpec(task=document, task_name=body["task"], patient_id=patient_id, robot=robot, mode=mode,
                       seconds=float(seconds), realtime=realtime,
                       seed=_int(body.get("seed", 0), "seed"), model_id=model_id, model_path=model_path,
                       controller=controller, key_file=key_file, approach=approach, difficulty=difficulty,
                       patient_limits=limits)


def _patient_limits(value) -> dict | None:
    """The therapist's limits for this patient: {max_force_n, max_torque_nm, max_tool_speed_m_s}."""
    from haptics.safety import LIMIT_UNITS, SCALAR_LIMITS

    if value is None:
        return None
    if not isinstance(value, dict):
        raise ClinicError("patient_limits: must be an object of limits, e.g. {\"max_force_n\": 80}")
    for name, limit in value.items():
        if name not in SCALAR_LIMITS:
            raise ClinicError(f"patient_limits.{name}: not a limit (limits: {', '.join(SCALAR_LIMITS)})")
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0:
            raise ClinicError(f"patient_limits.{name}: must be a number > 0 ({LIMIT_UNITS[name]})")
    return {name: float(limit) for name, limit in value.items()} or None



@api
async def live_start(request, principal, dash):
    body = await _body(request)
    spec = await asyncio.to_thread(_spec, body, dash, principal)
    live = dash.live.start(spec, principal.username)
    dash.starters[live.id] = principal
    await asyncio.to_thread(data.audit_start, dash.store, principal, live.id, spec)
    return JSONResponse(live.public())


@api
async def live_command(request, principal, dash):
    sid, kind = request.path_params["live_id"], request.path_params["command"]
    if kind not in CONTROLS:
        raise ClinicError(f"command: must be one of {', '.join(CONTROLS)}")
    body = await _body(request) if (await request.body()) else {}
    live = dash.live.get(sid)
    require(principal, "session.write", patient_id=live.spec.patient_id)
    if kind == "difficulty":  # refused here at once; a level the patient's limits don't allow, by the worker
        require_level(live.spec.task, body.get("value"))
    change = dash.live.command(sid, kind, body.get("value"), by=principal.username,
                               client_wall=body.get("client_wall") if isinstance(body.get("client_wall"), (int, float)) else None)
    await asyncio.to_thread(data.audit_control, dash.store, principal, sid, live.spec.patient_id, change)
    return JSONResponse(change)


@api
async def live_stop_all(request, principal, dash):
    require(principal, "session.write")
    stopped = dash.live.stop_all(principal.username)
    for sid in stopped:
        live = dash.live.get(sid)
        await asyncio.to_thread(data.audit_control, dash.store, principal, sid, live.spec.patient_id,
                                {"kind": "stop", "value": "stop-all"})
    return JSONResponse({"stopped": stopped})


async def live_events(request: Request):
    """Server-Sent Events: the visible live sessions whenever they change, at most STREAM_RATE_HZ."""
    dash = request.app.state.dash
    try:
        principal = await asyncio.to_thread(_principal, request)
    except AuthenticationFailed as exc:
        return _error(401, str(exc))

    async def stream():
        version, last_beat = -1, time.monotonic()
        last_auth, period = time.monotonic(), 1.0 / STREAM_RATE_HZ
        while not await request.is_disconnected():
            if time.monotonic() - last_auth > STREAM_REAUTH_S:  # a logout or an expired token ends the stream
                last_auth = time.monotonic()
                try:
                    await asyncio.to_thread(_principal, request)
                except AuthenticationFailed as exc:
                    yield f"event: denied\ndata: {json.dumps({'error': str(exc)})}\n\n"
                    return
            if dash.live.version != version:
                version = dash.live.version
                payload = json.dumps({"sessions": _visible(dash, principal), "sent": time.time()})
                yield f"data: {payload}\n\n"
                last_beat = time.monotonic()
            elif time.monotonic() - last_beat > 10:
                yield ": keep-alive\n\n"
                last_beat = time.monotonic()
            await asyncio.sleep(period)
    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-store"})


# ------------------------------------------------------------------------------------ the app

def create_app(config: DashboardConfig) -> Starlette:
    from studio.dashboard import app_reports, thumbnails

    @contextlib.asynccontextmanager
    async def lifespan(app):
        app.state.dash = Dashboard(config)
        try:
            yield
        finally:
            await asyncio.to_thread(app.state.dash.close)

    routes = [
        Route("/", page_dashboard), Route("/login", page_login), Route("/sessions/{session_id}", page_session),
        Route("/api/login", login, methods=["POST"]), Route("/api/logout", logout, methods=["POST"]),
        Route("/api/me", me), Route("/api/patients", patients), Route("/api/sessions", sessions),
        Route("/api/sessions/{session_id}/mark", mark, methods=["POST"]), Route("/api/tasks", tasks),
        Route("/api/models", models), Route("/api/models/learn", learn, methods=["POST"]),
        Route("/api/live", live_list), Route("/api/live", live_start, methods=["POST"]),
        Route("/api/live/events", live_events), Route("/api/live/stop-all", live_stop_all, methods=["POST"]),
        *thumbnails.routes(), Route("/api/live/{live_id}/{command}", live_command, methods=["POST"]),
        *app_reports.routes(),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]
    return Starlette(routes=routes, lifespan=lifespan)


def serve(config: DashboardConfig, host: str = "127.0.0.1", port: int = 8800, ready=None) -> None:
    """Run the dashboard until interrupted (uvicorn). `ready(url)` is called once it listens."""
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(create_app(config), host=host, port=port, log_level="warning",
                                           lifespan="on"))
    if ready is not None:
        def announce():
            while not server.started:
                time.sleep(0.05)
            ready(f"http://{host}:{port}/")
        threading.Thread(target=announce, daemon=True).start()
    server.run()
