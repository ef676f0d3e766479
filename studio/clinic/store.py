"""The clinic store: a database handle whose every unit of work is one audited transaction.

Service functions (here and in `records`, `exports`, `library`, `fhir`) take the store and an
authenticated `Principal`; the CLI and the therapist dashboard stand on them.
"""

from __future__ import annotations

from contextlib import contextmanager
from datetime import datetime, timezone
from typing import Iterator

from sqlalchemy import func, select
from sqlalchemy.exc import DBAPIError, IntegrityError, OperationalError
from sqlalchemy.orm import Session

from studio.clinic import audit, db
from studio.clinic.access import (ROLES_NEEDING_PATIENT, Principal, check_password, hash_password, new_token,
                                  require, token_digest, token_expiry)
from studio.clinic.errors import AuthenticationFailed, ClinicError
from studio.clinic.models import ROLES, AuthToken, Clinic, Patient, User


def utcnow() -> datetime:
    return datetime.now(timezone.utc)


class ClinicStore:
    """Open a clinic database by URL (see `studio.clinic.db`); `check_schema=False` only for `init`."""

    def __init__(self, url: str | None = None, *, check_schema: bool = True):
        self.url = db.resolve_url(url)
        self.engine = db.create_clinic_engine(self.url)
        if check_schema:
            db.require_schema(self.engine)
        self._sessions = db.session_factory(self.engine)

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @contextmanager
    def unit(self, what: str) -> Iterator[Session]:
        """One transaction: commits at the end, rolls back everything (audit events too) on any error."""
        try:
            with self._sessions.begin() as session:
                yield session
        except IntegrityError as exc:
            raise ClinicError(f"{what}: refused by the database ({_first_line(exc.orig)}); nothing was written") from None
        except DBAPIError as exc:
            reason = _first_line(exc.orig)
            lost = exc.connection_invalidated or any(w in reason.lower() for w in ("closed", "terminat", "lost"))
            if not (lost or isinstance(exc, OperationalError)):
                raise
            problem = "connection lost during" if lost else "failed:"
            raise ClinicError(f"database: {problem} {what} ({reason}); the transaction was rolled back, "
                              f"nothing was written") from None


def _first_line(exc) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def initialise(url: str | None, clinic_name: str, admin: str, password: str) -> Principal:
    """Create or upgrade the schema (Alembic) and, on a new database, the clinic and its first admin."""
    store = ClinicStore(url, check_schema=False)
    try:
        db.upgrade(store.engine)
        with store.unit("init") as session:
            if session.scalar(select(func.count()).select_from(User)):
                raise ClinicError("init --admin: the database already has users (its schema is now up to date); "
                                  "add more with `clinic user add`")
            clinic = Clinic(name=clinic_name, created_at=utcnow())
            session.add(clinic)
            session.flush()
            user = User(clinic_id=clinic.id, username=_username(admin), role="admin",
                        password_hash=hash_password(password), created_at=utcnow())
            session.add(user)
            session.flush()
            audit.append(session, user.username, "clinic.init", f"clinic/{clinic.id}", {"clinic": clinic_name})
            return _principal(user)
    finally:
        store.close()


def _username(name: str) -> str:
    name = (name or "").strip()
    if not name or len(name) > 100 or any(c.isspace() for c in name):
        raise ClinicError(f"user: {name!r} must be 1-100 characters without spaces")
    return name


def _principal(user: User) -> Principal:
    return Principal(user.id, user.username, user.role, user.clinic_id, user.patient_id)


def add_user(store: ClinicStore, principal: Principal, username: str, role: str, password: str,
             patient_id: int | None = None) -> Principal:
    require(principal, "user.manage")
    if role not in ROLES:
        raise ClinicError(f"--role: must be one of {', '.join(ROLES)}, got {role!r}")
    if (role in ROLES_NEEDING_PATIENT) != (patient_id is not None):
        raise ClinicError("--patient: a patient user needs the id of their patient record (and only they have one)")
    with store.unit("user add") as session:
        username = _username(username)
        if session.scalar(select(User.id).where(User.username == username)) is not None:
            raise ClinicError(f"user: {username!r} already exists")
        if patient_id is not None:
            patient = session.get(Patient, patient_id)
            if patient is None or patient.clinic_id != principal.clinic_id:
                raise ClinicError(f"--patient: no patient {patient_id} in this clinic")
        user = User(clinic_id=principal.clinic_id, username=username, role=role,
                    password_hash=hash_password(password), patient_id=patient_id, created_at=utcnow())
        session.add(user)
        session.flush()
        audit.append(session, principal.username, "user.add", f"user/{user.id}", {"username": username, "role": role})
        return _principal(user)


def list_users(store: ClinicStore, principal: Principal) -> list[dict]:
    require(principal, "user.manage")
    with store.unit("user list") as session:
        users = session.scalars(select(User).where(User.clinic_id == principal.clinic_id).order_by(User.id))
        return [{"id": u.id, "username": u.username, "role": u.role, "patient_id": u.patient_id} for u in users]


def authenticate(store: ClinicStore, username: str, password: str) -> Principal:
    """The principal for a user name and password; failures are audited and do not say which part was wrong."""
    with store.unit("login") as session:
        user = session.scalar(select(User).where(User.username == username))
        ok = user is not None and check_password(user.password_hash, password)
        audit.append(session, username, "login" if ok else "login.failed", f"user/{user.id if user else '?'}")
    if not ok:
        raise AuthenticationFailed(f"--user: wrong user name or password for {username!r}")
    return _principal(user)


def login(store: ClinicStore, username: str, password: str) -> tuple[Principal, str]:
    """Authenticate and open a token session; returns (principal, token). Only its hash is stored."""
    principal = authenticate(store, username, password)
    token, digest = new_token()
    with store.unit("login") as session:
        session.add(AuthToken(user_id=principal.user_id, token_sha256=digest, created_at=utcnow(),
                              expires_at=token_expiry()))
    return principal, token


def from_token(store: ClinicStore, token: str) -> Principal:
    with store.unit("token") as session:
        row = session.scalar(select(AuthToken).where(AuthToken.token_sha256 == token_digest(token.strip())))
        if row is None:
            raise AuthenticationFailed("token: unknown or revoked; log in again")
        expires = row.expires_at if row.expires_at.tzinfo else row.expires_at.replace(tzinfo=timezone.utc)
        if expires <= utcnow():
            raise AuthenticationFailed("token: expired; log in again")
        return _principal(session.get(User, row.user_id))


def logout(store: ClinicStore, token: str) -> None:
    with store.unit("logout") as session:
        row = session.scalar(select(AuthToken).where(AuthToken.token_sha256 == token_digest(token.strip())))
        if row is not None:
            session.delete(row)


def verify_audit(store: ClinicStore, principal: Principal) -> tuple[int, list[audit.AuditProblem]]:
    require(principal, "audit.verify")
    with store.unit("verify-audit") as session:
        return audit.verify(session)
