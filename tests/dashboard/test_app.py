"""The dashboard's server side: login and tokens, roles, and the bad input of issue 13 (an unknown
task, a robot unreachable at start, a session that dies mid-run, two therapists changing one
session), each refused or marked with a clear message while nothing recorded is lost."""
import os
import signal
import time
from datetime import timedelta

import json

import httpx
import pytest
from sqlalchemy import update

from studio.clinic import audit
from studio.clinic.models import AuditEvent, AuthToken
from studio.clinic.store import utcnow
from studio.recording import open_session

from .conftest import wait_for


def _live(client, sid):
    return next(s for s in client.get("/api/live").json() if s["id"] == sid)


# Long: each test stops its own session, and a quick machine runs a fast one at 30x real time or more
# (a 30 s session ended in 1 s, before the test's next look at it).
SECONDS = 600.0


def _start(client, patient, task="drawer", seconds=SECONDS, **extra):
    reply = client.post("/api/live", json={"patient_id": patient, "task": task, "seconds": seconds, **extra})
    assert reply.status_code == 200, reply.text
    return reply.json()["id"]


def test_no_token_a_wrong_password_and_an_expired_token_are_refused(dashboard, clinic, login):
    anonymous = httpx.Client(base_url=dashboard.url)
    reply = anonymous.get("/api/patients")
    assert reply.status_code == 401 and "needs a login" in reply.json()["error"]
    assert anonymous.get("/", follow_redirects=False).headers["location"] == "/login"
    reply = anonymous.post("/api/login", json={"username": "ann", "password": "not the password"})
    assert reply.status_code == 401 and "wrong user name or password" in reply.json()["error"]
    ann = login(dashboard, "ann")
    assert ann.get("/api/patients").status_code == 200
    with clinic["store"].unit("expire") as db:  # the token's 12 hours are over
        db.execute(update(AuthToken).values(expires_at=utcnow() - timedelta(seconds=1)))
    reply = ann.get("/api/patients")
    assert reply.status_code == 401 and "expired" in reply.json()["error"]
    anonymous.close()


def test_a_patient_sees_only_their_own_record_and_cannot_control(dashboard, clinic, login):
    p1, p2 = clinic["patients"]
    pat = login(dashboard, "pat")
    assert [p["id"] for p in pat.get("/api/patients").json()] == [p1]
    reply = pat.get(f"/api/sessions?patient={p2}")
    assert reply.status_code == 403 and "only their own" in reply.json()["error"]
    reply = pat.post("/api/live", json={"patient_id": p1, "task": "drawer", "seconds": 1})
    assert reply.status_code == 403


def test_an_unknown_task_and_bad_fields_are_refused_naming_the_field(dashboard, clinic, login, tmp_path):
    p1, _ = clinic["patients"]
    ann = login(dashboard, "ann")
    reply = ann.post("/api/live", json={"patient_id": p1, "task": "juggling"})
    assert reply.status_code == 400
    assert reply.json()["error"].startswith("task: no task 'juggling'") and "drawer" in reply.json()["error"]
    assert "seconds:" in ann.post("/api/live", json={"patient_id": p1, "task": "drawer", "seconds": -1}).json()["error"]
    assert "patient_id: no patient 999" in ann.post("/api/live", json={"patient_id": 999, "task": "drawer"}).json()["error"]
    reply = ann.post("/api/live", json={"patient_id": p1, "task": "drawer", "mode": "assist"})
    assert "model_id: the assist mode needs a learnt model" in reply.json()["error"]
    key = tmp_path / "link.key"
    key.write_text(os.urandom(32).hex())
    reply = ann.post("/api/live", json={"patient_id": p1, "task": "drawer", "robot": "udp", "controller": "127.0.0.1:9",
                                        "key_file": str(key), "approach": "yes"})
    assert reply.status_code == 400 and reply.json()["error"] == "approach: must be true or false"
    assert dashboard.dash.live.sessions == {}  # nothing was started


@pytest.mark.slow  # the udp driver waits 10 s for the controller's first state
def test_a_robot_unreachable_at_start_is_reported_and_nothing_runs(dashboard, clinic, login, tmp_path):
    p1, _ = clinic["patients"]
    key = tmp_path / "link.key"
    key.write_text(os.urandom(32).hex())
    key.chmod(0o600)
    ann = login(dashboard, "ann")
    with __import__("socket").socket() as s:  # a port nothing answers on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sid = _start(ann, p1, robot="udp", controller=f"127.0.0.1:{port}", key_file=str(key))
    live = wait_for(lambda: (s := _live(ann, sid))["status"] in ("failed",) and s, message="the start to fail")
    assert live["error"].startswith(f"robot: the udp controller at 127.0.0.1:{port} is unreachable")
    assert not (dashboard.dash.live.get(sid).folder / "signals.mcap").exists()  # nothing recorded, nothing lost


@pytest.mark.slow
def test_a_session_that_dies_is_marked_the_other_goes_on_and_its_recording_is_kept(dashboard, clinic, login):
    p1, p2 = clinic["patients"]
    ann = login(dashboard, "ann")
    doomed, other = _start(ann, p1), _start(ann, p2)
    wait_for(lambda: all(_live(ann, s)["state"].get("t", 0) > 0.3 for s in (doomed, other)), 90,
             "both sessions to run")
    os.kill(dashboard.dash.live.get(doomed).process.pid, signal.SIGKILL)
    dead = wait_for(lambda: (s := _live(ann, doomed))["status"] == "died" and s, message="the death to be marked")
    assert "ended unexpectedly" in dead["error"] and "recorded until then is kept" in dead["error"]
    t_other = _live(ann, other)["state"]["t"]
    wait_for(lambda: _live(ann, other)["state"]["t"] > t_other + 0.2, message="the other session to go on")
    assert _live(ann, other)["status"] == "running"
    # the dead session's recording is closed as faulted, with the rows it had and the fault
    live = dashboard.dash.live.get(doomed)
    wait_for(lambda: (live.folder / "summary.json").exists(), message="the recording to close")
    recording = open_session(live.folder)
    t, _ = recording.signal("robot.tool_position")
    assert recording.status == "faulted" and t[-1] > 0.25
    assert any(e.payload.get("reason") == "loop process lost" for e in recording.events("fault"))
    ann.post(f"/api/live/{other}/stop", json={})


@pytest.mark.slow
def test_two_therapists_changing_one_session_last_wins_both_audited_both_see_it(dashboard, clinic, login):
    p1, _ = clinic["patients"]
    ann, bob = login(dashboard, "ann"), login(dashboard, "bob")
    sid = _start(ann, p1)
    wait_for(lambda: _live(ann, sid)["status"] == "running", 90, "the session to run")
    ann.post(f"/api/live/{sid}/pause", json={})  # paused: the clock stands still until started again
    paused_at = wait_for(lambda: (s := _live(bob, sid))["status"] == "paused" and s["state"]["t"], message="the pause")
    time.sleep(0.5)
    assert _live(bob, sid)["state"]["t"] == paused_at
    bob.post(f"/api/live/{sid}/start", json={})
    wait_for(lambda: _live(ann, sid)["state"]["t"] > paused_at, message="the session to go on")
    first = ann.post(f"/api/live/{sid}/mode", json={"value": "demonstrate"}).json()
    second = bob.post(f"/api/live/{sid}/mode", json={"value": "unassisted"}).json()
    for client in (ann, bob):  # both screens show the last change, and who made it
        live = wait_for(lambda: (s := _live(client, sid))["state"].get("mode") == "unassisted" and s,
                        message="the last change to win")
        assert live["changes"][-1]["by"] == "bob" and live["changes"][-2]["by"] == "ann"
    with clinic["store"].unit("read audit") as db:
        controls = [(e.actor, e.detail["value"], e.detail["change_id"]) for e in
                    db.query(AuditEvent).filter(AuditEvent.action == "session.control").order_by(AuditEvent.seq)]
        assert audit.verify(db)[1] == []
    assert ("ann", "demonstrate", first["change_id"]) in controls and ("bob", "unassisted", second["change_id"]) in controls
    # a change the session cannot take is refused by it, and the refusal shown
    ann.post(f"/api/live/{sid}/mode", json={"value": "assist"})
    refused = wait_for(lambda: (c := _live(bob, sid)["changes"][-1]).get("error") and c, message="the refusal")
    assert refused["error"] == "mode: assist needs a learnt model; this session was started without one"
    ann.post(f"/api/live/{sid}/stop", json={})
    live = dashboard.dash.live.get(sid)
    wait_for(lambda: (live.folder / "summary.json").exists(), message="the recording to close")
    recorded = [e.payload for e in open_session(live.folder).events("command")]
    assert [c["by"] for c in recorded if c["kind"] == "mode"] == ["ann", "bob", "ann"]  # in the session too
    wait_for(lambda: _live(ann, sid)["clinic_session_id"], message="the session to be indexed")
    assert any(s["id"] == _live(ann, sid)["clinic_session_id"] for s in ann.get(f"/api/sessions?patient={p1}").json())


def test_commands_to_an_unknown_session_or_of_an_unknown_kind_are_refused(dashboard, clinic, login):
    p1, _ = clinic["patients"]
    ann = login(dashboard, "ann")
    reply = ann.post("/api/live/nope/estop", json={})
    assert reply.status_code == 404 and "no live session 'nope'" in reply.json()["error"]
    reply = ann.post("/api/live/nope/jump", json={})
    assert reply.status_code == 400 and reply.json()["error"].startswith("command: must be one of")


@pytest.mark.slow
def test_reports_open_for_the_patients_own_sessions_only_and_bad_fce_input_is_named(dashboard, clinic, login, tmp_path):
    from tasks import templates

    import studio.session as session_api
    from studio.clinic import records
    from studio.session.runtime import run_recorded

    p1, p2 = clinic["patients"]
    ids = {}
    for patient in (p1, p2):
        folder = tmp_path / f"recorded-{patient}"
        session = session_api.build(templates.make("drawer"), seed=patient)
        run_recorded(session, folder, 1.0, {"mode": "practice"})
        session.close()
        ids[patient] = records.add_session(clinic["store"], clinic["ann"], str(folder), patient)["id"]
    pat, ann = login(dashboard, "pat"), login(dashboard, "ann")
    own = pat.get(f"/sessions/{ids[p1]}/report")
    assert own.status_code == 200 and "Session report" in own.text and "<img" in own.text
    refused = pat.get(f"/sessions/{ids[p2]}/report")
    assert refused.status_code == 403 and "a patient sees only their own data" in refused.text
    csv_text = ann.get(f"/sessions/{ids[p2]}/metrics.csv").text
    assert csv_text.splitlines()[0].startswith("patient,task,") and len(csv_text.splitlines()) == 2
    bad = ann.get(f"/patients/{p1}/fce?sex=female&body_mass_kg=heavy&age_years=40")
    assert bad.status_code == 400 and "body_mass_kg: must be a number" in bad.text
    none = ann.get(f"/patients/{p1}/fce?sex=female&body_mass_kg=70&age_years=40")
    assert none.status_code == 400 and "no recorded crate-lift session" in none.text
    assert pat.get(f"/patients/{p2}/progress").status_code == 403


@pytest.mark.xdist_group("realtime")  # one real-time session at a time: each pins a CPU at SCHED_FIFO
@pytest.mark.slow
def test_a_udp_session_runs_against_the_loopback_controller_and_its_estop_holds(dashboard, clinic, login, tmp_path,
                                                                                 start_loopback):
    p1, _ = clinic["patients"]
    key = tmp_path / "link.key"
    key.write_text(os.urandom(32).hex())
    key.chmod(0o600)
    _, (_, port) = start_loopback(key, tool_of="painting_wall")
    ann = login(dashboard, "ann")
    # (painting: a drawer is refused while the arm is away from its handle, and this one is)
    sid = _start(ann, p1, task="painting_wall", robot="udp", controller=f"127.0.0.1:{port}", key_file=str(key))
    live = wait_for(lambda: (s := _live(ann, sid))["state"].get("t", 0) > 0.5 and s, 90, "the udp session to run")
    assert live["realtime"] and live["status"] == "running"  # a real robot is paced by the wall clock
    ann.post(f"/api/live/{sid}/pause", json={})  # a pause: no tick reads the link meanwhile
    paused_at = wait_for(lambda: (s := _live(ann, sid))["status"] == "paused" and s["state"]["t"], message="the pause")
    time.sleep(1.0)  # (the link's loss limit is 0.25 s)
    ann.post(f"/api/live/{sid}/start", json={})  # the link is asked afresh (`UdpDriver.resume`), not judged lost
    going = wait_for(lambda: (s := _live(ann, sid))["state"]["t"] > paused_at + 0.2 and s, 60, "the session to go on")
    # (a loopback starved of CPU by the machine's other work may trip the stale-sensor watchdog:
    # a hold, and safe; on its own hardware a controller is not starved)
    assert going["status"] == "running" and going["state"]["safety"] != "driver_lost", going
    ann.post(f"/api/live/{sid}/estop", json={})
    held = wait_for(lambda: _live(ann, sid)["held"], message="the hold")
    assert held["hold"] and _live(ann, sid)["status"] == "e-stopped"
    ann.post(f"/api/live/{sid}/stop", json={})
    wait_for(lambda: _live(ann, sid)["ended"], message="the end")


def test_the_live_stream_needs_a_token_and_ends_when_it_is_revoked(dashboard, clinic, login, monkeypatch):
    from studio.dashboard import app as app_module

    monkeypatch.setattr(app_module, "STREAM_REAUTH_S", 0.0)
    assert httpx.get(dashboard.url + "/api/live/events").status_code == 401
    ann = login(dashboard, "ann")
    token = ann.cookies.get("rs_token")
    with httpx.Client(base_url=dashboard.url, timeout=30, cookies={"rs_token": token}) as viewer:
        with viewer.stream("GET", "/api/live/events") as stream:
            lines = stream.iter_lines()
            first = next(lines)
            assert first.startswith("data: ") and json.loads(first[6:])["sessions"] == []
            ann.post("/api/logout")  # the token is gone from the clinic store
            assert "event: denied" in [next(lines) for _ in range(3)]
