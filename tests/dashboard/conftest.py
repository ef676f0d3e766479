"""A clinic with two therapists, two patients and a patient login, and the dashboard serving it
(uvicorn in a thread of the test process, on a free port; the live sessions are real worker
processes with the sim robot and virtual patients)."""
import socket
import threading
import time

import pytest
from argon2 import PasswordHasher

from studio.clinic import access, records, store as clinic_store

PASSWORD = "correct horse battery"


@pytest.fixture
def clinic(tmp_path, monkeypatch):
    monkeypatch.setattr(access, "_hasher", PasswordHasher(time_cost=1, memory_cost=64, parallelism=1))
    url = f"sqlite:///{tmp_path / 'clinic.db'}"
    admin = clinic_store.initialise(url, "Clinic", "admin", PASSWORD)
    store = clinic_store.ClinicStore(url)
    ann = clinic_store.add_user(store, admin, "ann", "therapist", PASSWORD)
    clinic_store.add_user(store, admin, "bob", "therapist", PASSWORD)
    p1 = records.add_patient(store, ann, name="Ada One", birth_date="1950-02-03", mrn="M1", affected_side="left",
                             diagnosis="I63.9")
    p2 = records.add_patient(store, ann, name="Ben Two", birth_date="1961-05-06", mrn="M2", affected_side="right",
                             diagnosis="I63.4")
    clinic_store.add_user(store, admin, "pat", "patient", PASSWORD, patient_id=p1["id"])
    yield {"url": url, "store": store, "patients": (p1["id"], p2["id"]), "admin": admin, "ann": ann}
    store.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Served:
    def __init__(self, url, app):
        self.url, self.app = url, app

    @property
    def dash(self):
        return self.app.state.dash


@pytest.fixture
def dashboard(clinic, tmp_path):
    import uvicorn

    from studio.dashboard.app import DashboardConfig, create_app

    app = create_app(DashboardConfig(db_url=clinic["url"], sessions_dir=tmp_path / "sessions"))
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="on"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline, "the dashboard did not start"
        time.sleep(0.05)
    yield Served(f"http://127.0.0.1:{port}", app)
    server.should_exit = True
    thread.join(timeout=60)


def wait_for(condition, timeout=60.0, message="condition", every=0.1):
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {message}")
        time.sleep(every)


@pytest.fixture
def login():
    import httpx

    clients = []

    def make(served, user, password=PASSWORD):
        client = httpx.Client(base_url=served.url, timeout=30)
        reply = client.post("/api/login", json={"username": user, "password": password})
        assert reply.status_code == 200, reply.text
        clients.append(client)
        return client
    yield make
    for client in clients:
        client.close()


BROWSER_TIMEOUT_MS = 90_000


@pytest.fixture
def logged_in_page(chromium, dashboard):
    """logged_in_page(user) -> a page of the dashboard logged in as `user`, in a browser context of its own.
    Every context is closed after the test, before the dashboard stops: a page left open goes on
    streaming (it would hold the server's shutdown for a minute) and animating for the rest of the
    browser's life, which is the test worker's."""
    contexts = []

    def open_as(user):
        context = chromium.new_context(viewport={"width": 1400, "height": 900})
        contexts.append(context)
        return _log_in(context, dashboard, user)

    yield open_as
    for context in contexts:
        context.close()


def _log_in(context, served, user):
    context.set_default_timeout(BROWSER_TIMEOUT_MS)
    page = context.new_page()
    page.goto(served.url + "/")  # no login yet: sent to the login page
    page.wait_for_url("**/login")
    page.fill("#username", user)
    page.fill("#password", PASSWORD)
    page.click("#login-button")
    page.wait_for_url(served.url + "/")
    page.wait_for_selector("#patients li")
    return page
