"""The dashboard's report pages: a recorded session's report (HTML, and its metrics as CSV), a
patient's progress across sessions (HTML, CSV), and the FCE report of a patient's crate lifts.
Each page is rendered by `studio.dashboard.reports` from the recordings; access goes through the
clinic's audited reads (`app_records.session_detail`, `progress.patient_progress`)."""
from __future__ import annotations

import asyncio

from starlette.requests import Request
from starlette.responses import HTMLResponse, RedirectResponse, Response

from studio.clinic.errors import AccessDenied, AuthenticationFailed, ClinicError
from studio.dashboard import app_records as data
from studio.dashboard.web import _error_page, _int, _principal

def _folder(store, principal, session_id: int) -> str:
    return data.session_detail(store, principal, session_id)["folder"]


def _session_report(store, principal, session_id: int) -> str:
    from studio.dashboard.reports import session_report_html

    return session_report_html(_folder(store, principal, session_id))


def _session_csv(store, principal, session_id: int) -> str:
    from studio.dashboard.progress import rows_csv, session_metrics

    return rows_csv([session_metrics(_folder(store, principal, session_id)).row()])


def _progress(store, principal, patient_id: int, as_csv: bool) -> str:
    from studio.dashboard.progress import patient_progress
    from studio.dashboard.reports import progress_report_html

    table = patient_progress(store, principal, patient_id)
    return table.csv_text() if as_csv else progress_report_html(table)


def _fce(store, principal, patient_id: int, query) -> str:
    from studio.clinic import records
    from studio.dashboard.reports import fce_assessment, fce_report_html

    sex = query.get("sex", "")
    numbers = {}
    for name in ("body_mass_kg", "age_years"):
        try:
            numbers[name] = float(query.get(name, ""))
        except ValueError:
            raise ClinicError(f"{name}: must be a number (e.g. ?sex=female&body_mass_kg=70&age_years=45)") from None
    rows = records.list_sessions(store, principal, patient_id)
    folders = [r["folder"] for r in rows
               if any(g.get("type") == "crate_transfer" for g in _task_goals(store, principal, r["id"]))]
    if not folders:
        raise ClinicError(f"fce: patient {patient_id} has no recorded crate-lift session")
    assessment = fce_assessment(folders, sex=sex, body_mass_kg=numbers["body_mass_kg"], age_years=numbers["age_years"])
    return fce_report_html(assessment)


def _task_goals(store, principal, session_id: int) -> list[dict]:
    from studio.recording import open_session

    return open_session(_folder(store, principal, session_id)).metadata.get("task", {}).get("goals", [])


def page(render, kind: str = "html"):
    """A report page: the caller logged in (else to the login page), refusals shown in the page."""
    async def endpoint(request: Request):
        try:
            principal = await asyncio.to_thread(_principal, request)
            key = "session_id" if "session_id" in request.path_params else "patient_id"
            ident = _int(request.path_params[key], key.replace("_id", ""))
            text = await asyncio.to_thread(render, request.app.state.dash.store, principal, ident, request.query_params)
        except AuthenticationFailed:
            return RedirectResponse("/login", status_code=303)
        except AccessDenied as exc:
            return _error_page(403, "Refused", exc)
        except ValueError as exc:  # ClinicError, the reports' own errors (ProgressError, FceError)
            return _error_page(400, "Cannot make this report", exc)
        if kind == "csv":
            return Response(text, media_type="text/csv; charset=utf-8",
                            headers={"Content-Disposition": f"attachment; filename={key.replace('_id', '')}-{ident}.csv"})
        return HTMLResponse(text)
    return endpoint


def routes() -> list:
    from starlette.routing import Route

    return [
        Route("/sessions/{session_id}/report", page(lambda s, p, i, q: _session_report(s, p, i))),
        Route("/sessions/{session_id}/metrics.csv", page(lambda s, p, i, q: _session_csv(s, p, i), "csv")),
        Route("/patients/{patient_id}/progress", page(lambda s, p, i, q: _progress(s, p, i, False))),
        Route("/patients/{patient_id}/progress.csv", page(lambda s, p, i, q: _progress(s, p, i, True), "csv")),
        Route("/patients/{patient_id}/fce", page(_fce)),
    ]
