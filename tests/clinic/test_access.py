"""Passwords, tokens and roles: every forbidden access is refused, on both engines."""

from datetime import timedelta

import pytest
from argon2 import extract_parameters
from sqlalchemy import select, update

from studio.clinic import access, exports, fhir, library, records, store as clinic_store
from studio.clinic.errors import AccessDenied, AuthenticationFailed, ClinicError
from studio.clinic.models import AuthToken, User
from studio.clinic.testing import write_session_folder

from .conftest import PASSWORD, user_count


def test_passwords_use_argon2id_with_at_least_64_mib(monkeypatch):
    monkeypatch.setattr(access, "_hasher", access.PRODUCTION_HASHER)
    stored = access.hash_password("a long passphrase")
    params = extract_parameters(stored)
    assert stored.startswith("$argon2id$")
    assert params.memory_cost >= 64 * 1024 and params.time_cost >= 2  # KiB: memory-hard, RFC 9106
    assert access.check_password(stored, "a long passphrase")
    assert not access.check_password(stored, "a long passphrasE")
    assert access.hash_password("a long passphrase") != stored  # salted


def test_short_passwords_are_refused():
    with pytest.raises(ValueError, match="at least 8"):
        access.hash_password("short")


def test_login_gives_a_token_stored_only_as_its_hash(clinic):
    store, seed = clinic
    principal, token = clinic_store.login(store, "therapist", PASSWORD)
    assert clinic_store.from_token(store, token) == principal == seed.therapist
    with store.unit("look") as session:
        stored = session.scalars(select(AuthToken.token_sha256)).all()
    assert token not in stored and access.token_digest(token) in stored
    clinic_store.logout(store, token)
    with pytest.raises(AuthenticationFailed, match="unknown or revoked"):
        clinic_store.from_token(store, token)


def test_expired_tokens_and_wrong_passwords_are_refused(clinic):
    store, _ = clinic
    _, token = clinic_store.login(store, "therapist", PASSWORD)
    with store.unit("expire") as session:
        session.execute(update(AuthToken).values(expires_at=clinic_store.utcnow() - timedelta(seconds=1)))
    with pytest.raises(AuthenticationFailed, match="expired"):
        clinic_store.from_token(store, token)
    with pytest.raises(AuthenticationFailed, match="wrong user name or password"):
        clinic_store.authenticate(store, "therapist", PASSWORD + "x")
    with pytest.raises(AuthenticationFailed, match="wrong user name or password"):
        clinic_store.authenticate(store, "nobody-here", PASSWORD)


def test_only_an_admin_manages_users(clinic):
    store, seed = clinic
    before = user_count(store)
    for who in (seed.therapist, seed.researcher, seed.patient_user, seed.other_therapist):
        with pytest.raises(AccessDenied, match="user.manage"):
            clinic_store.add_user(store, who, "intruder", "admin", PASSWORD)
        with pytest.raises(AccessDenied):
            clinic_store.list_users(store, who)
    assert user_count(store) == before
    clinic_store.add_user(store, seed.admin, "new-therapist", "therapist", PASSWORD)
    assert user_count(store) == before + 1
    with pytest.raises(ClinicError, match="already exists"):
        clinic_store.add_user(store, seed.admin, "new-therapist", "therapist", PASSWORD)


def test_a_patient_sees_only_their_own_record_and_sessions(clinic, tmp_path):
    store, seed = clinic
    own = records.list_patients(store, seed.patient_user)
    assert [p["id"] for p in own] == [seed.patient_id]
    with pytest.raises(AccessDenied, match="only their own"):
        records.get_patient(store, seed.patient_user, seed.other_patient_id)
    folder = write_session_folder(tmp_path / "other")
    other_session = records.add_session(store, seed.therapist, str(folder), seed.other_patient_id)
    with pytest.raises(AccessDenied, match="only their own"):
        records.list_sessions(store, seed.patient_user, seed.other_patient_id)
    assert records.list_sessions(store, seed.patient_user) == []
    with pytest.raises(AccessDenied):
        fhir.session_bundle(store, seed.patient_user, other_session["id"])
    with pytest.raises(AccessDenied):
        records.add_patient(store, seed.patient_user, name="X Y", birth_date="1990-01-01", mrn="M9",
                            affected_side="left", diagnosis="I63.9")
    with pytest.raises(AccessDenied):
        records.add_session(store, seed.patient_user, str(folder), seed.patient_id)
    for forbidden in (lambda: exports.export(store, seed.patient_user, tmp_path / "x.zip", deidentified=False),
                      lambda: exports.export(store, seed.patient_user, tmp_path / "y.zip", deidentified=True),
                      lambda: library.search(store, seed.patient_user, task="t", patient_id=seed.patient_id),
                      lambda: clinic_store.verify_audit(store, seed.patient_user),
                      lambda: records.record_consent(store, seed.patient_user, seed.patient_id, "library", True)):
        with pytest.raises(AccessDenied, match="role patient"):
            forbidden()


def test_a_therapist_sees_only_their_own_clinics_patients(clinic, tmp_path):
    store, seed = clinic
    assert {p["id"] for p in records.list_patients(store, seed.therapist)} == {seed.patient_id, seed.other_patient_id}
    assert records.list_patients(store, seed.other_therapist) == []
    with pytest.raises(ClinicError, match="no patient"):
        records.get_patient(store, seed.other_therapist, seed.patient_id)
    session = records.add_session(store, seed.therapist, str(write_session_folder(tmp_path / "s")), seed.patient_id)
    with pytest.raises(ClinicError, match="no session"):
        fhir.session_bundle(store, seed.other_therapist, session["id"])
    assert records.list_sessions(store, seed.other_therapist) == []
    with pytest.raises(ClinicError, match="no patient"):
        records.add_session(store, seed.other_therapist, str(write_session_folder(tmp_path / "t")), seed.patient_id)
    with pytest.raises(AccessDenied, match="audit.verify"):
        clinic_store.verify_audit(store, seed.therapist)


def test_a_researcher_gets_only_deidentified_exports(clinic, tmp_path):
    store, seed = clinic
    session = records.add_session(store, seed.therapist, str(write_session_folder(tmp_path / "s")), seed.patient_id)
    r = seed.researcher
    for forbidden in (lambda: records.list_patients(store, r), lambda: records.get_patient(store, r, seed.patient_id),
                      lambda: records.list_sessions(store, r),
                      lambda: exports.export(store, r, tmp_path / "x.zip", deidentified=False),
                      lambda: fhir.session_bundle(store, r, session["id"]),
                      lambda: library.publish(store, r, {}, [session["id"]], bundle_path=tmp_path / "b.zip"),
                      lambda: library.import_model(store, r, "abc", tmp_path / "m.json")):
        with pytest.raises(AccessDenied, match="role researcher"):
            forbidden()
    assert not (tmp_path / "x.zip").exists()
    result = exports.export(store, r, tmp_path / "d.zip", deidentified=True)
    assert result["patients"] == 2 and result["sessions"] == 1


def test_forbidden_attempts_leave_the_audit_chain_valid(clinic):
    store, seed = clinic
    with pytest.raises(AccessDenied):
        records.list_patients(store, seed.researcher)
    count, problems = clinic_store.verify_audit(store, seed.admin)
    assert problems == [] and count > 0
    with store.unit("users") as session:
        assert session.scalar(select(User.role).where(User.username == "patient")) == "patient"
