"""Who may do what: passwords (Argon2id, memory-hard), login tokens, and the role policy.

Roles (thesis-independent, as any clinical system):
- admin: manages users; reads and writes everything of their own clinic;
- therapist: their own clinic's patients, sessions, models and the interaction library;
- patient: only their own record and sessions;
- researcher: only de-identified exports and the (de-identified) library.
"""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

from studio.clinic.errors import AccessDenied, AuthenticationFailed

TOKEN_LIFETIME = timedelta(hours=12)
PRODUCTION_HASHER = PasswordHasher()  # Argon2id, RFC 9106 low-memory profile: 64 MiB, t=3, p=4
_hasher = PRODUCTION_HASHER
MIN_PASSWORD_LENGTH = 8

# action -> roles allowed; "own clinic" / "own record" are checked by `require`
POLICY: dict[str, frozenset[str]] = {
    "user.manage": frozenset({"admin"}),
    "patient.write": frozenset({"admin", "therapist"}),
    "patient.read": frozenset({"admin", "therapist", "patient"}),
    "session.write": frozenset({"admin", "therapist"}),
    "session.read": frozenset({"admin", "therapist", "patient"}),
    "export.identified": frozenset({"admin", "therapist"}),
    "export.deidentified": frozenset({"admin", "therapist", "researcher"}),
    "library.publish": frozenset({"admin", "therapist"}),
    "library.search": frozenset({"admin", "therapist", "researcher"}),
    "library.import": frozenset({"admin", "therapist"}),
    "audit.verify": frozenset({"admin"}),
}


@dataclass(frozen=True)
class Principal:
    """An authenticated caller; every service function takes one."""

    user_id: int
    username: str
    role: str
    clinic_id: int
    patient_id: int | None = None


def hash_password(password: str) -> str:
    if len(password) < MIN_PASSWORD_LENGTH:
        raise ValueError(f"password: must be at least {MIN_PASSWORD_LENGTH} characters")
    return _hasher.hash(password)


def check_password(stored_hash: str, password: str) -> bool:
    try:
        return _hasher.verify(stored_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def new_token() -> tuple[str, str]:
    """(token for the user, its SHA-256 for the database)."""
    token = secrets.token_urlsafe(32)
    return token, token_digest(token)


def token_digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def token_expiry(now: datetime | None = None) -> datetime:
    return (now or datetime.now(timezone.utc)) + TOKEN_LIFETIME


def require(principal: Principal, action: str, *, clinic_id: int | None = None,
            patient_id: int | None = None) -> None:
    """Raise AccessDenied unless `principal` may do `action` on data of that clinic / patient."""
    if not isinstance(principal, Principal):
        raise AuthenticationFailed(f"{action}: needs a logged-in user")
    allowed = POLICY[action]
    if principal.role not in allowed:
        raise AccessDenied(f"{action}: refused for {principal.username} (role {principal.role}; "
                           f"allowed: {', '.join(sorted(allowed))})")
    if clinic_id is not None and clinic_id != principal.clinic_id:
        raise AccessDenied(f"{action}: refused for {principal.username}: the data belongs to another clinic")
    if principal.role == "patient" and (patient_id is None or patient_id != principal.patient_id):
        raise AccessDenied(f"{action}: refused for {principal.username}: a patient sees only their own data")


ROLES_NEEDING_PATIENT = frozenset({"patient"})
