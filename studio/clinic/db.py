"""Opening a clinic database: URL choice, engine set-up (SQLite WAL / PostgreSQL via psycopg 3), migrations.

URLs: `sqlite:///PATH` (the embedded default, a file in the workspace) or
`postgresql://USER@HOST:PORT/DB` (a clinic network's server; psycopg 3 is the driver).
`--db` wins over `REHAB_STUDIO_DB`, which wins over `sqlite:///rehab-studio.db` in the current folder.
"""

from __future__ import annotations

import os
from pathlib import Path

from sqlalchemy import create_engine, event, inspect
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import ArgumentError
from sqlalchemy.orm import sessionmaker

from studio.clinic.errors import ClinicError

DEFAULT_URL = "sqlite:///rehab-studio.db"
MIGRATIONS = Path(__file__).with_name("migrations")


def resolve_url(url: str | None) -> str:
    return url or os.environ.get("REHAB_STUDIO_DB") or DEFAULT_URL


def create_clinic_engine(url: str | None = None) -> Engine:
    """An engine for `url`; SQLite gets WAL, foreign keys and write transactions that lock up front."""
    text = resolve_url(url)
    try:
        parsed = make_url(text)
    except ArgumentError:
        raise ClinicError(f"--db: {text!r} is not a database URL (use sqlite:///PATH or "
                          f"postgresql://USER@HOST:PORT/DB)") from None
    backend = parsed.get_backend_name()
    if backend == "sqlite":
        if parsed.database in (None, "", ":memory:"):
            raise ClinicError("--db: an SQLite URL needs a file path (sqlite:///PATH)")
        engine = create_engine(parsed.set(drivername="sqlite+pysqlite"))
        _sqlite_pragmas(engine)
        return engine
    if backend == "postgresql":
        # no pool_pre_ping: a round trip per transaction; a connection found dead is dropped from the pool anyway
        return create_engine(parsed.set(drivername="postgresql+psycopg"))
    raise ClinicError(f"--db: unsupported database {backend!r} (use sqlite:///PATH or postgresql://...)")


def _sqlite_pragmas(engine: Engine) -> None:
    # pysqlite's own transaction handling begins late and never for reads; take it over so that every
    # unit of work is one BEGIN IMMEDIATE ... COMMIT (reads append audit events, so they write too).
    @event.listens_for(engine, "connect")
    def _connect(dbapi_connection, _record):
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA busy_timeout=10000")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _begin(connection):
        connection.exec_driver_sql("BEGIN IMMEDIATE")


def session_factory(engine: Engine) -> sessionmaker:
    return sessionmaker(engine, expire_on_commit=False)


def alembic_config(engine: Engine):
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    config.attributes["engine"] = engine
    return config


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the schema to `revision` (Alembic); safe to run on an up-to-date database."""
    from alembic import command

    command.upgrade(alembic_config(engine), revision)


def current_revision(engine: Engine) -> str | None:
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as connection:
        return MigrationContext.configure(connection).get_current_revision()


def require_schema(engine: Engine) -> None:
    """Refuse a database that `clinic init` has not set up, or one from a newer release."""
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config(engine)).get_current_head()
    try:
        revision = current_revision(engine)
    except Exception as exc:  # noqa: BLE001 - any driver error here means we cannot reach the database
        raise ClinicError(f"--db: cannot open the database ({type(exc).__name__}: {exc})") from None
    if revision is None:
        raise ClinicError("--db: the database has no clinic schema; run `rehab-studio clinic init` first")
    if revision != head:
        known = {s.revision for s in ScriptDirectory.from_config(alembic_config(engine)).walk_revisions()}
        if revision not in known:
            raise ClinicError(f"--db: the database schema {revision!r} is newer than this software knows")
        raise ClinicError(f"--db: the database schema {revision!r} is older than {head!r}; "
                          f"run `rehab-studio clinic init` to upgrade it")


def table_names(engine: Engine) -> list[str]:
    return inspect(engine).get_table_names()
