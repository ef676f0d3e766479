"""Fixtures: the same clinic tests on SQLite and on a real PostgreSQL 15 server.

One PostgreSQL server per test session (per xdist worker), started with initdb + pg_ctl in a
temporary folder on 127.0.0.1 (as `nobody` when running as root). A seeded clinic (two clinics,
one user per role) is built once per engine and copied for every test: a file copy on SQLite,
CREATE DATABASE ... TEMPLATE on PostgreSQL.
"""

from __future__ import annotations

import itertools
import shutil
from dataclasses import dataclass

import pytest
from argon2 import PasswordHasher
from sqlalchemy import select

from studio.clinic import access, db, records, store as clinic_store
from studio.clinic.access import Principal
from studio.clinic.models import Clinic, User
from studio.clinic.testing import TemporaryPostgres, postgres_bin

PASSWORD = "correct horse battery"
_counter = itertools.count()


@pytest.fixture(autouse=True)
def cheap_kdf(monkeypatch):
    """Argon2id with tiny cost for speed; test_access checks the production parameters."""
    monkeypatch.setattr(access, "_hasher", PasswordHasher(time_cost=1, memory_cost=64, parallelism=1))


@pytest.fixture(scope="session")
def postgres():
    if postgres_bin() is None:
        pytest.skip("PostgreSQL is not installed (scripts/setup --dev installs it)")
    server = TemporaryPostgres().start()
    yield server
    server.stop()


@dataclass
class Seed:
    admin: Principal
    therapist: Principal
    researcher: Principal
    patient_user: Principal
    other_therapist: Principal  # of a second clinic
    patient_id: int  # the patient_user's own record
    other_patient_id: int  # another patient of the same clinic


def _seed(url: str) -> Seed:
    access._hasher = PasswordHasher(time_cost=1, memory_cost=64, parallelism=1)
    admin = clinic_store.initialise(url, "Clinic A", "admin", PASSWORD)
    s = clinic_store.ClinicStore(url)
    try:
        therapist = clinic_store.add_user(s, admin, "therapist", "therapist", PASSWORD)
        researcher = clinic_store.add_user(s, admin, "researcher", "researcher", PASSWORD)
        own = records.add_patient(s, therapist, name="Pat Self", birth_date="1960-05-06", mrn="MRN-SELF",
                                  affected_side="right", diagnosis="I63.9", consents=("library",))
        other = records.add_patient(s, therapist, name="Olga Other", birth_date="1971-07-08", mrn="MRN-OTHER",
                                    affected_side="left", diagnosis="S42.2")
        patient_user = clinic_store.add_user(s, admin, "patient", "patient", PASSWORD, patient_id=own["id"])
        with s.unit("seed second clinic") as session:  # a second clinic on the same server
            clinic_b = Clinic(name="Clinic B", created_at=clinic_store.utcnow())
            session.add(clinic_b)
            session.flush()
            user = User(clinic_id=clinic_b.id, username="therapist-b", role="therapist",
                        password_hash=access.hash_password(PASSWORD), created_at=clinic_store.utcnow())
            session.add(user)
            session.flush()
            other_therapist = Principal(user.id, user.username, user.role, user.clinic_id)
        return Seed(admin, therapist, researcher, patient_user, other_therapist, own["id"], other["id"])
    finally:
        s.close()


@pytest.fixture(scope="session")
def sqlite_template(tmp_path_factory):
    path = tmp_path_factory.mktemp("clinic-template") / "template.db"
    seed = _seed(f"sqlite:///{path}")
    return path, seed


@pytest.fixture(scope="session")
def postgres_template(postgres):
    postgres.create_database("clinic_template")
    seed = _seed(postgres.url("clinic_template"))
    return seed


@pytest.fixture(params=["sqlite", "postgresql"])
def engine_name(request):
    return request.param


@pytest.fixture
def clinic(request, engine_name, tmp_path):
    """(store, seed) on a fresh copy of the seeded clinic, for each engine."""
    if engine_name == "sqlite":
        path, seed = request.getfixturevalue("sqlite_template")
        target = tmp_path / "clinic.db"
        shutil.copy(path, target)
        url = f"sqlite:///{target}"
    else:
        seed = request.getfixturevalue("postgres_template")
        url = request.getfixturevalue("postgres").create_database(f"clinic_{next(_counter)}", "clinic_template")
    store = clinic_store.ClinicStore(url)
    yield store, seed
    store.close()
    if engine_name == "postgresql":
        request.getfixturevalue("postgres").drop_database(store.engine.url.database)


@pytest.fixture
def empty_url(request, engine_name, tmp_path):
    """A URL of an empty database (no schema) on each engine."""
    if engine_name == "sqlite":
        return f"sqlite:///{tmp_path / 'empty.db'}"
    return request.getfixturevalue("postgres").create_database(f"empty_{next(_counter)}")


def user_count(store) -> int:
    with store.unit("count") as session:
        return len(session.scalars(select(User.id)).all())


__all__ = ["db", "user_count", "PASSWORD"]


@pytest.fixture
def gmr_model_file(tmp_path):
    """A real lfd GMR model file (position -> force) whose training names a patient's file path."""
    import numpy as np

    import lfd

    rng = np.random.default_rng(3)
    x = rng.uniform(0, 0.3, (300, 1))
    data = np.column_stack([x, -40.0 * x + 0.2 * rng.standard_normal((300, 1))])
    mixture = lfd.fit_gmm(data, 3, seed=0)
    model = lfd.LearntModel(mixture, lfd.SignalMapping(("patient.position",), ("robot.force",), ("m", "N")),
                            {"demonstrations": ["/data/Margaret Hollister/2026-03-14.csv"], "n_components": 3,
                             "task_hash": "sha256:" + "0a1b2c3d" * 8})
    path = tmp_path / "model.json"
    lfd.save_model(path, model)
    return path
