"""The schema comes from the Alembic migrations and matches the models, on both engines."""

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import text

from studio.clinic import db
from studio.clinic.errors import ClinicError
from studio.clinic.models import Base
from studio.clinic.store import ClinicStore


def test_migrations_build_exactly_the_models(empty_url):
    engine = db.create_clinic_engine(empty_url)
    db.upgrade(engine)
    with engine.connect() as connection:
        diff = compare_metadata(MigrationContext.configure(connection), Base.metadata)
    engine.dispose()
    assert diff == []


def test_upgrade_is_idempotent_and_downgrade_removes_everything(empty_url):
    engine = db.create_clinic_engine(empty_url)
    db.upgrade(engine)
    db.upgrade(engine)
    assert "patient_identities" in db.table_names(engine)
    from alembic import command
    command.downgrade(db.alembic_config(engine), "base")
    assert set(db.table_names(engine)) <= {"alembic_version"}
    engine.dispose()


def test_store_refuses_a_database_without_schema(empty_url):
    with pytest.raises(ClinicError, match="run `rehab-studio clinic init` first"):
        ClinicStore(empty_url)


def test_store_refuses_a_newer_schema(clinic):
    store, _ = clinic
    with store.engine.begin() as connection:
        connection.execute(text("UPDATE alembic_version SET version_num = '9999'"))
    with pytest.raises(ClinicError, match="newer than this software"):
        ClinicStore(store.url)


def test_sqlite_runs_in_wal_mode(tmp_path):
    url = f"sqlite:///{tmp_path / 'c.db'}"
    engine = db.create_clinic_engine(url)
    with engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    engine.dispose()


@pytest.mark.parametrize("url, rule", [("mysql://x@y/z", "unsupported database"), ("not a url", "not a database URL"),
                                        ("sqlite://", "needs a file path")])
def test_bad_urls_are_named(url, rule):
    with pytest.raises(ClinicError, match=rule):
        db.create_clinic_engine(url)
