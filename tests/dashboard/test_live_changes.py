"""Live difficulty changes from the dashboard (two therapists: the last wins, both audited, both
see it; a level the task lacks or the patient's limits don't allow is refused with a clear
message), and the task's learning recipe: a drawer model learnt in the dashboard from a good
demonstration (ch. 5 impedance) assists the patient, measured from the recordings."""
import numpy as np
import pytest

from studio.clinic import audit
from studio.clinic.models import AuditEvent
from studio.recording import open_session

from .conftest import wait_for
from .test_app import _live, _start

pytestmark = pytest.mark.slow


def test_two_therapists_change_the_difficulty_last_wins_refusals_are_named(dashboard, clinic, login):
    p1, _ = clinic["patients"]
    ann, bob = login(dashboard, "ann"), login(dashboard, "bob")
    sid = _start(ann, p1, patient_limits={"max_force_n": 50})
    wait_for(lambda: _live(ann, sid)["status"] == "running", 90, "the session to run")
    assert _live(bob, sid)["levels"] == ["heavy", "light", "loaded"]
    reply = ann.post(f"/api/live/{sid}/difficulty", json={"value": "brutal"})
    assert reply.status_code == 400
    assert reply.json()["error"] == "difficulty: the task has no level 'brutal' (levels: heavy, light, loaded)"
    ann.post(f"/api/live/{sid}/difficulty", json={"value": "heavy"})  # 5 kg and a stiffer spring: 68 N
    refused = wait_for(lambda: (c := _live(bob, sid)["changes"])[-1:] and c[-1].get("error") and c[-1],
                       message="the refusal")
    assert "task needs 68 N, the patient's limit is 50 N" in refused["error"]
    first = ann.post(f"/api/live/{sid}/difficulty", json={"value": "loaded"}).json()
    second = bob.post(f"/api/live/{sid}/difficulty", json={"value": "light"}).json()
    for client in (ann, bob):  # both screens show the last change, and who made it
        live = wait_for(lambda: (s := _live(client, sid))["changes"][-1]["change_id"] == second["change_id"] and s,
                        message="the last change to win")
        assert [c["by"] for c in live["changes"][-2:]] == ["ann", "bob"] and "error" not in live["changes"][-1]
        wait_for(lambda: _live(client, sid)["state"]["difficulty"] == "light", message="the level shown")
    with clinic["store"].unit("read audit") as db:
        controls = [(e.actor, e.detail["kind"], e.detail["value"], e.detail["change_id"]) for e in
                    db.query(AuditEvent).filter(AuditEvent.action == "session.control").order_by(AuditEvent.seq)]
        assert audit.verify(db)[1] == []
    assert ("ann", "difficulty", "loaded", first["change_id"]) in controls
    assert ("bob", "difficulty", "light", second["change_id"]) in controls
    ann.post(f"/api/live/{sid}/stop", json={})
    live = dashboard.dash.live.get(sid)
    wait_for(lambda: (live.folder / "summary.json").exists(), message="the recording to close")
    session = open_session(live.folder)
    # the worker's arm markers (the virtual patient's arm in sim) are described as a CLI run's are
    assert session.metadata["markers"]["source"] == "virtual" and session.metadata["markers"]["unit"] == "m"
    assert np.isfinite(session.signals["markers.time"][1]).any()  # samples taken, not only the NaN before the first
    applied = [e.payload for e in session.events("difficulty")]
    assert [(c["from"], c["to"]) for c in applied] == [("light", "loaded"), ("loaded", "light")]
    commands = [c.payload for c in session.events("command") if c.payload["kind"] == "difficulty"]
    assert [(c["by"], c["value"], "error" in c) for c in commands] == [("ann", "heavy", True), ("ann", "loaded", False),
                                                                       ("bob", "light", False)]


def _recorded(client, patient, modes, seconds, **fields):
    """Sessions in each of `modes` run side by side to their end; their live records once indexed."""
    ids = [_start(client, patient, mode=mode, seconds=seconds, **fields) for mode in modes]
    wait_for(lambda: all(_live(client, sid)["clinic_session_id"] for sid in ids), 300, f"{modes} to end, indexed")
    return [_live(client, sid) for sid in ids]


def _effort_and_progress(folder):
    """From the recording: the patient's effort (the integral of |force| over time, N s) and the
    goal's final progress."""
    session = open_session(folder)
    t, force = session.signals["patient.force"]
    _, progress = session.signals["goal.progress"]
    return float(np.sum(np.linalg.norm(force, axis=1)[1:] * np.diff(t))), float(progress[-1, 0])


def test_a_drawer_model_learnt_in_the_dashboard_helps_the_patient(dashboard, clinic, login):
    p1, _ = clinic["patients"]
    ann = login(dashboard, "ann")
    seconds = 30.0  # the ch. 5 drawer is heavily damped (5 N s/mm): help shows over tens of seconds
    demo, alone = _recorded(ann, p1, ("demonstrate", "unassisted"), seconds)
    reply = ann.post(f"/api/sessions/{demo['clinic_session_id']}/mark", json={"quality": "good"})
    assert reply.status_code == 200, reply.text
    reply = ann.post("/api/models/learn", json={"session_ids": [demo["clinic_session_id"]]})
    assert reply.status_code == 200, reply.text
    model = reply.json()
    assert model["kind"] == "impedance"  # the drawer's recipe: ch. 5, not the bar's GMR
    listed = next(m for m in ann.get(f"/api/models?patient={p1}").json() if m["id"] == model["id"])
    assert listed["sessions"] == [demo["clinic_session_id"]]
    helped, = _recorded(ann, p1, ("assist",), seconds, model_id=model["id"])
    effort_alone, progress_alone = _effort_and_progress(alone["folder"])
    effort_helped, progress_helped = _effort_and_progress(helped["folder"])
    assert progress_helped > 1.05 * progress_alone or effort_helped < 0.97 * effort_alone, \
        f"assisted: progress {progress_helped:.3f}, effort {effort_helped:.1f} N s; " \
        f"alone: {progress_alone:.3f}, {effort_alone:.1f} N s"
