"""Patients, consents, tasks and sessions: the clinic's records, each read and write audited."""

from __future__ import annotations

import re
import secrets
from datetime import date, datetime, timezone

from sqlalchemy import select
from sqlalchemy.orm import Session as DbSession

from studio.clinic import audit, features
from studio.clinic.access import Principal, require
from studio.clinic.errors import ClinicError
from studio.clinic.models import (AFFECTED_SIDES, CONSENT_SCOPES, Consent, Demonstration, Patient,
                                  PatientDescriptor, PatientIdentity, Session, Task)
from studio.clinic.session_folder import SessionFolder, exportable, open_session_folder, signals_npz, task_hash
from studio.clinic.store import ClinicStore, utcnow

ICD10 = re.compile(r"^[A-TV-Z][0-9][0-9A-Z](\.[0-9A-Z]{1,4})?$")
ZIP = re.compile(r"^\d{5}(-\d{4})?$")
EMAIL = re.compile(r"^[^@\s]+@[^@\s]+\.[^@\s]+$")


def age_band(birth: date, on: date) -> str:
    """Ten-year band of the age on `on` ("60-69"); 90 and over are one band, "90+" (Safe Harbor)."""
    age = on.year - birth.year - ((on.month, on.day) < (birth.month, birth.day))
    if age >= 90:
        return "90+"
    low = max(age, 0) // 10 * 10
    return f"{low}-{low + 9}"


def parse_date(text: str, field: str) -> date:
    try:
        return date.fromisoformat(text)
    except (TypeError, ValueError):
        raise ClinicError(f"{field}: must be a date YYYY-MM-DD, got {text!r}") from None


def add_patient(store: ClinicStore, principal: Principal, *, name: str, birth_date: str, mrn: str,
                affected_side: str, diagnosis: str, phone: str | None = None, email: str | None = None,
                address: str | None = None, zip: str | None = None, city: str | None = None,
                state: str | None = None, impairment: dict | None = None, consents: tuple = (),
                extra: dict | None = None, notes: str | None = None) -> dict:
    """Register a patient; identifiers and descriptors go to separate tables. Returns {id, code}."""
    require(principal, "patient.write")
    born = parse_date(birth_date, "--birth-date")
    if born > date.today():
        raise ClinicError(f"--birth-date: {birth_date} is in the future")
    for value, option in ((name, "--name"), (mrn, "--mrn")):
        if not (value or "").strip():
            raise ClinicError(f"{option}: must not be empty")
    if affected_side not in AFFECTED_SIDES:
        raise ClinicError(f"--affected-side: must be one of {', '.join(AFFECTED_SIDES)}, got {affected_side!r}")
    if not ICD10.match(diagnosis or ""):
        raise ClinicError(f"--diagnosis: must be an ICD-10 code such as I63.9, got {diagnosis!r}")
    if zip is not None and not ZIP.match(zip):
        raise ClinicError(f"--zip: must be a US ZIP code (12345 or 12345-6789), got {zip!r}")
    if email is not None and not EMAIL.match(email):
        raise ClinicError(f"--email: {email!r} is not an e-mail address")
    for scope in consents:
        if scope not in CONSENT_SCOPES:
            raise ClinicError(f"--consent: must be among {', '.join(CONSENT_SCOPES)}, got {scope!r}")
    for key, value in (impairment or {}).items():
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ClinicError(f"--impairment: {key}: must be a number")
    with store.unit("patient add") as db:
        clinic = principal.clinic_id
        same = db.scalar(select(PatientIdentity.patient_id).where(PatientIdentity.clinic_id == clinic,
                                                                 PatientIdentity.mrn == mrn))
        if same is not None:
            raise ClinicError(f"--mrn: patient {same} of this clinic already has MRN {mrn!r} (duplicate patient)")
        same = db.scalar(select(PatientIdentity.patient_id).where(PatientIdentity.clinic_id == clinic,
                                                                 PatientIdentity.name == name,
                                                                 PatientIdentity.birth_date == born))
        if same is not None:
            raise ClinicError(f"--name, --birth-date: patient {same} of this clinic has the same name and birth "
                              f"date (duplicate patient)")
        patient = Patient(clinic_id=clinic, code=f"P-{secrets.token_hex(6)}", created_at=utcnow())
        db.add(patient)
        db.flush()
        db.add(PatientIdentity(patient_id=patient.id, clinic_id=clinic, name=name, birth_date=born, mrn=mrn,
                               phone=phone, email=email, address=address, city=city, state=state, zip=zip,
                               extra=dict(extra or {}), notes=notes))
        db.add(PatientDescriptor(patient_id=patient.id, age_band=age_band(born, date.today()),
                                 affected_side=affected_side, diagnosis_code=diagnosis.upper(),
                                 impairment=dict(impairment or {})))
        for scope in consents:
            db.add(Consent(patient_id=patient.id, scope=scope, granted=True, recorded_by=principal.user_id,
                           recorded_at=utcnow()))
        audit.append(db, principal.username, "patient.add", f"patient/{patient.id}", {"consents": sorted(consents)})
        return {"id": patient.id, "code": patient.code}


def _visible_patients(principal: Principal):
    query = select(Patient).where(Patient.clinic_id == principal.clinic_id).order_by(Patient.id)
    if principal.role == "patient":
        query = query.where(Patient.id == principal.patient_id)
    return query


def patient_record(patient: Patient) -> dict:
    ident, desc = patient.identity, patient.descriptor
    return {"id": patient.id, "code": patient.code, "name": ident.name, "birth_date": ident.birth_date.isoformat(),
            "mrn": ident.mrn, "phone": ident.phone, "email": ident.email, "address": ident.address,
            "city": ident.city, "state": ident.state, "zip": ident.zip, "extra": ident.extra, "notes": ident.notes,
            "age_band": desc.age_band, "affected_side": desc.affected_side, "diagnosis_code": desc.diagnosis_code,
            "impairment": desc.impairment}


def list_patients(store: ClinicStore, principal: Principal) -> list[dict]:
    """The patients the caller may see, with identifiers (an audited read)."""
    require(principal, "patient.read", patient_id=principal.patient_id if principal.role == "patient" else None)
    with store.unit("patient list") as db:
        patients = db.scalars(_visible_patients(principal)).all()
        records = [patient_record(p) for p in patients]
        audit.append(db, principal.username, "patient.read", "patients", {"ids": [p.id for p in patients]})
        return records


def get_patient(store: ClinicStore, principal: Principal, patient_id: int) -> dict:
    with store.unit("patient show") as db:
        patient = _patient_for(db, principal, patient_id, "patient.read")
        audit.append(db, principal.username, "patient.read", f"patient/{patient_id}")
        return patient_record(patient)


def _patient_for(db: DbSession, principal: Principal, patient_id: int, action: str) -> Patient:
    """The patient row, after the role and clinic checks (an unknown id and a foreign one look alike)."""
    require(principal, action, patient_id=patient_id)
    patient = db.get(Patient, patient_id)
    if patient is None or patient.clinic_id != principal.clinic_id:
        raise ClinicError(f"--patient: no patient {patient_id} in this clinic")
    return patient


def record_consent(store: ClinicStore, principal: Principal, patient_id: int, scope: str, granted: bool) -> None:
    if scope not in CONSENT_SCOPES:
        raise ClinicError(f"consent: scope must be one of {', '.join(CONSENT_SCOPES)}, got {scope!r}")
    with store.unit("consent") as db:
        _patient_for(db, principal, patient_id, "patient.write")
        db.add(Consent(patient_id=patient_id, scope=scope, granted=granted, recorded_by=principal.user_id,
                       recorded_at=utcnow()))
        audit.append(db, principal.username, "consent", f"patient/{patient_id}", {"scope": scope, "granted": granted})


def has_consent(db: DbSession, patient_id: int, scope: str) -> bool:
    """The latest decision for the scope counts (a withdrawal overrides an earlier grant)."""
    latest = db.scalars(select(Consent).where(Consent.patient_id == patient_id, Consent.scope == scope)
                        .order_by(Consent.recorded_at.desc(), Consent.id.desc()).limit(1)).first()
    return bool(latest and latest.granted)


def task_row(db: DbSession, document: dict) -> Task:
    """The task row for this exact content, created (as the next version of its name) if new."""
    digest = task_hash(document)
    row = db.scalar(select(Task).where(Task.content_hash == digest))
    if row is None:
        name = str(document.get("metadata", {}).get("name") or "unnamed task")
        versions = db.scalars(select(Task.version).where(Task.name == name)).all()
        row = Task(content_hash=digest, name=name, version=max(versions, default=0) + 1, document=document,
                   created_at=utcnow())
        db.add(row)
        db.flush()
    return row


def add_session(store: ClinicStore, principal: Principal, folder: str, patient_id: int) -> dict:
    """Index a recorded session folder for a patient, with one demonstration of its hand trajectory."""
    session_folder = open_session_folder(folder)  # read and check everything before the transaction
    demo = _demonstration(session_folder)
    with store.unit("sessions add") as db:
        _patient_for(db, principal, patient_id, "session.write")
        if db.scalar(select(Session.id).where(Session.folder == str(session_folder.path))) is not None:
            raise ClinicError(f"session folder: {session_folder.path} is already indexed")
        task = task_row(db, session_folder.task)
        metadata = {k: v for k, v in session_folder.metadata.items() if k not in ("task", "_started_at")}
        row = Session(clinic_id=principal.clinic_id, patient_id=patient_id, task_id=task.id,
                      therapist_id=principal.user_id if principal.role == "therapist" else None,
                      folder=str(session_folder.path), mode=session_folder.mode, started_at=session_folder.started_at,
                      duration_s=demo["duration_s"], metrics=dict(session_folder.metrics), metadata_doc=metadata,
                      created_at=utcnow())
        db.add(row)
        db.flush()
        db.add(Demonstration(session_id=row.id, created_at=utcnow(), **demo))
        audit.append(db, principal.username, "session.add", f"session/{row.id}",
                     {"patient": patient_id, "task": task.content_hash})
        return {"id": row.id, "task": task.name, "task_version": task.version, "task_hash": task.content_hash}


def _demonstration(folder: SessionFolder) -> dict:
    signals = folder.signals()
    duration = max(float(s.time_s[-1]) for s in signals.values() if len(s.time_s))
    n = max(len(s.time_s) for s in signals.values())
    name = folder.position_signal()
    vector = b""
    if name is not None:
        signal = signals[name]
        try:
            vector = features.vector_bytes(features.trajectory_features(signal.time_s, signal.values))
        except ValueError as exc:
            raise ClinicError(f"session folder: {folder.path}: {name}: {exc}") from None
    kept = exportable(signals)
    return {"signals": sorted(kept), "position_signal": name, "n_samples": n, "duration_s": duration,
            "features": vector, "data": signals_npz(kept)}


def session_record(row: Session, task: Task) -> dict:
    return {"id": row.id, "patient_id": row.patient_id, "task": task.name, "task_version": task.version,
            "task_hash": task.content_hash, "mode": row.mode, "started_at": as_utc(row.started_at).isoformat(),
            "duration_s": row.duration_s, "metrics": row.metrics, "folder": row.folder}


def list_sessions(store: ClinicStore, principal: Principal, patient_id: int | None = None) -> list[dict]:
    if principal.role == "patient":
        patient_id = principal.patient_id if patient_id is None else patient_id
    require(principal, "session.read", patient_id=patient_id)
    with store.unit("sessions") as db:
        query = (select(Session, Task).join(Task, Task.id == Session.task_id)
                 .where(Session.clinic_id == principal.clinic_id).order_by(Session.id))
        if patient_id is not None:
            query = query.where(Session.patient_id == patient_id)
        rows = db.execute(query).all()
        audit.append(db, principal.username, "session.read", "sessions", {"ids": [s.id for s, _ in rows]})
        return [session_record(s, t) for s, t in rows]


def session_for(db: DbSession, principal: Principal, session_id: int, action: str = "session.read") -> Session:
    row = db.get(Session, session_id)
    if row is None or row.clinic_id != principal.clinic_id:
        require(principal, action, patient_id=-1 if principal.role == "patient" else None)
        raise ClinicError(f"SESSION: no session {session_id} in this clinic")
    require(principal, action, patient_id=row.patient_id)
    return row


def as_utc(value: datetime) -> datetime:
    """SQLite hands back naive datetimes; everything is stored in UTC."""
    return value if value.tzinfo else value.replace(tzinfo=timezone.utc)
