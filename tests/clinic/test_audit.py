"""The audit hash chain: every identifiable read/write appends; tampering is found and named."""

import psycopg
import pytest
from sqlalchemy import func, select, text

from studio.clinic import audit, records, store as clinic_store
from studio.clinic.errors import ClinicError
from studio.clinic.models import AuditEvent, Patient, PatientIdentity


def _events(store):
    with store.unit("events") as session:
        return session.scalars(select(AuditEvent).order_by(AuditEvent.seq)).all()


def _problems(store, seed):
    return clinic_store.verify_audit(store, seed.admin)[1]


def test_reads_and_writes_of_identifiable_data_append_events(clinic):
    store, seed = clinic
    before = len(_events(store))
    records.list_patients(store, seed.therapist)
    records.get_patient(store, seed.patient_user, seed.patient_id)
    added = records.add_patient(store, seed.therapist, name="New Person", birth_date="1980-01-01", mrn="M-NEW",
                                affected_side="none", diagnosis="G81.9")
    new = _events(store)[before:]
    assert [(e.actor, e.action, e.target) for e in new] == [
        ("therapist", "patient.read", "patients"), ("patient", "patient.read", f"patient/{seed.patient_id}"),
        ("therapist", "patient.add", f"patient/{added['id']}")]
    assert all(e.prev_hash == p.hash for p, e in zip(_events(store)[before - 1:], new))
    assert _problems(store, seed) == []


def _tamper(store, sql: str, **params):
    with store.engine.begin() as connection:
        connection.execute(text(sql), params)


def test_a_changed_row_is_named(clinic):
    store, seed = clinic
    records.list_patients(store, seed.therapist)
    target = _events(store)[-2]
    _tamper(store, "UPDATE audit_events SET actor = 'someone-else' WHERE seq = :s", s=target.seq)
    problems = _problems(store, seed)
    assert [(p.kind, p.seq) for p in problems] == [("changed", target.seq)]
    assert f"event {target.seq} changed" in problems[0].message


def test_a_deleted_row_is_named(clinic):
    store, seed = clinic
    records.list_patients(store, seed.therapist)
    target = _events(store)[3]
    _tamper(store, "DELETE FROM audit_events WHERE seq = :s", s=target.seq)
    problems = _problems(store, seed)
    assert [(p.kind, p.seq) for p in problems] == [("deleted", target.seq)]
    assert f"event {target.seq} deleted" in problems[0].message


def test_reordered_rows_are_named(clinic):
    store, seed = clinic
    a, b = _events(store)[2:4]
    _tamper(store, "UPDATE audit_events SET seq = -1 WHERE seq = :a", a=a.seq)
    _tamper(store, "UPDATE audit_events SET seq = :a WHERE seq = :b", a=a.seq, b=b.seq)
    _tamper(store, "UPDATE audit_events SET seq = :b WHERE seq = -1", b=b.seq)
    problems = _problems(store, seed)
    assert [(p.kind, p.seq) for p in problems] == [("reordered", a.seq), ("reordered", b.seq)]


def test_a_cut_off_tail_is_found(clinic):
    store, seed = clinic
    last = _events(store)[-1]
    _tamper(store, "DELETE FROM audit_events WHERE seq = :s", s=last.seq)
    problems = _problems(store, seed)
    assert [p.kind for p in problems] == ["truncated"]
    assert f"events after {last.seq - 1} deleted" in problems[0].message


def test_a_recomputed_hash_still_breaks_the_link_to_the_next_event(clinic):
    store, seed = clinic
    rows = _events(store)
    victim = rows[1]
    forged = audit._event_hash(victim.prev_hash, victim.at, "forger", victim.action, victim.target, victim.detail)
    _tamper(store, "UPDATE audit_events SET actor = 'forger', hash = :h WHERE seq = :s", h=forged, s=victim.seq)
    problems = _problems(store, seed)
    assert [(p.kind, p.seq) for p in problems] == [("deleted", victim.seq + 1)]


def _kill_connection(store, session):
    """Lose the database connection inside a transaction, as a network cut or server restart would."""
    if store.engine.dialect.name == "postgresql":
        pid = session.execute(text("SELECT pg_backend_pid()")).scalar()
        url = store.engine.url
        with psycopg.connect(host=url.host, port=url.port, user=url.username, dbname=url.database,
                             autocommit=True) as other:
            other.execute("SELECT pg_terminate_backend(%s)", (pid,))
    else:
        session.connection().connection.dbapi_connection.close()


def test_a_connection_lost_mid_write_writes_nothing(clinic, monkeypatch):
    store, seed = clinic
    events_before = len(_events(store))
    real_append = audit.append

    def append_after_losing_the_connection(session, *args, **kwargs):
        _kill_connection(store, session)
        return real_append(session, *args, **kwargs)

    monkeypatch.setattr(audit, "append", append_after_losing_the_connection)
    with pytest.raises(ClinicError, match="connection lost during patient add.*nothing was written"):
        records.add_patient(store, seed.therapist, name="Half Written", birth_date="1980-01-01", mrn="M-HALF",
                            affected_side="left", diagnosis="I63.9")
    monkeypatch.setattr(audit, "append", real_append)
    with store.unit("count") as session:
        assert session.scalar(select(func.count()).select_from(PatientIdentity).where(
            PatientIdentity.mrn == "M-HALF")) == 0
        assert session.scalar(select(func.count()).select_from(Patient)) == 2
    assert len(_events(store)) == events_before
    assert _problems(store, seed) == []
    records.add_patient(store, seed.therapist, name="Half Written", birth_date="1980-01-01", mrn="M-HALF",
                        affected_side="left", diagnosis="I63.9")  # the store recovers


def test_verification_does_not_change_the_chain(clinic):
    store, seed = clinic
    before = len(_events(store))
    assert _problems(store, seed) == []
    assert len(_events(store)) == before


def test_concurrent_writers_keep_one_valid_chain(clinic):
    """Two threads write at once (own connections): the head lock / BEGIN IMMEDIATE serialise the appends."""
    import threading

    store, seed = clinic
    errors = []

    def add(prefix):
        try:
            for i in range(4):
                records.add_patient(store, seed.therapist, name=f"{prefix} Person{i}", birth_date="1970-01-01",
                                    mrn=f"{prefix}-{i}", affected_side="left", diagnosis="I63.9")
                records.list_patients(store, seed.therapist)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=add, args=(p,)) for p in ("A", "B")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    count, problems = clinic_store.verify_audit(store, seed.admin)
    assert problems == []
    assert sum(e.action == "patient.add" for e in _events(store)) == 2 + 8
