"""Exports of the clinic's records as one zip file.

- de-identified (`deidentified=True`, HIPAA Safe Harbor, see `studio.clinic.deidentify`): for
  researchers; patients and sessions get fresh random codes, dates keep only the year, signals keep
  their values with times relative to the session start, image/biometric channels are left out;
- identified: the full records, for the clinic's own use (therapists and admins; audited).

Layout: manifest.json, patients.json, sessions.json, signals/<session code>.npz (arrays `NAME` and
`NAME.time_s` per signal; load with allow_pickle=False).
"""

from __future__ import annotations

import json
import secrets
import zipfile
from pathlib import Path

from sqlalchemy import select

from studio.clinic import audit
from studio.clinic.access import Principal, require
from studio.clinic.deidentify import IDENTIFIER_CLASSES, Scrubber, exportable_signal, zip3
from studio.clinic.errors import ClinicError
from studio.clinic.models import Clinic, Demonstration, Patient, Session, Task, User
from studio.clinic.records import as_utc, patient_record
from studio.clinic.session_folder import open_session_folder, signals_npz
from studio.clinic.store import ClinicStore

FORMAT = "rehab-studio.clinic-export"
VERSION = 1
METADATA_KEPT = ("format", "format_version", "mode", "parameters", "rate_hz")  # recording metadata allow-list


def scrubber_for(db, patient: Patient) -> Scrubber:
    """A scrubber that knows this patient's identifiers and the clinic's people and name."""
    ident = patient.identity
    known = [ident.name, ident.mrn, ident.phone, ident.email, ident.address, ident.city, ident.zip,
             *[str(v) for v in (ident.extra or {}).values()]]
    known += db.scalars(select(User.username).where(User.clinic_id == patient.clinic_id)).all()
    known += db.scalars(select(Clinic.name).where(Clinic.id == patient.clinic_id)).all()
    return Scrubber(known)


def deidentified_patient(patient: Patient, code: str, scrub: Scrubber) -> dict:
    ident, desc = patient.identity, patient.descriptor
    record = {"code": code, "age_band": desc.age_band, "affected_side": desc.affected_side,
              "diagnosis_code": desc.diagnosis_code, "impairment": scrub.value(desc.impairment),
              "state": ident.state, "zip3": zip3(ident.zip), "notes": scrub.text(ident.notes or "")}
    if desc.age_band != "90+":  # Safe Harbor: no year that reveals an age over 89
        record["birth_year"] = ident.birth_date.year
    return record


def deidentified_session(row: Session, task: Task, code: str, patient_code: str, scrub: Scrubber) -> dict:
    metadata = {k: scrub.value(row.metadata_doc[k]) for k in METADATA_KEPT if k in row.metadata_doc}
    units = row.metadata_doc.get("units")
    if isinstance(units, dict):  # keys are signal names, not identifiers
        metadata["units"] = {k: scrub.text(str(v)) for k, v in units.items() if exportable_signal(k)}
    signals = row.metadata_doc.get("signals")
    if isinstance(signals, list):
        metadata["signals"] = [{k: s.get(k) for k in ("name", "size", "unit")} for s in signals
                               if isinstance(s, dict) and exportable_signal(str(s.get("name")))]
    metrics = {scrub.text(k): v for k, v in (row.metrics or {}).items() if isinstance(v, (int, float))}
    return {"code": code, "patient": patient_code, "year": as_utc(row.started_at).year, "mode": row.mode,
            "duration_s": row.duration_s, "metrics": metrics, "metadata": metadata,
            "task": {"hash": task.content_hash, "version": task.version, "name": scrub.text(task.name),
                     "document": scrub.value(task.document)},
            "signals": f"signals/{code}.npz"}


def export(store: ClinicStore, principal: Principal, output: str | Path, *, deidentified: bool,
           patient_ids: list[int] | None = None) -> dict:
    """Write the export zip; returns a summary. Every included patient is audited."""
    require(principal, "export.deidentified" if deidentified else "export.identified")
    output = Path(output)
    with store.unit("export") as db:
        query = select(Patient).where(Patient.clinic_id == principal.clinic_id).order_by(Patient.id)
        if patient_ids:
            query = query.where(Patient.id.in_(patient_ids))
        patients = db.scalars(query).all()
        found = {p.id for p in patients}
        missing = sorted(set(patient_ids or ()) - found)
        if missing:
            raise ClinicError(f"--patient: no patient {missing[0]} in this clinic")
        rows = db.execute(select(Session, Task).join(Task, Task.id == Session.task_id)
                          .where(Session.patient_id.in_(found)).order_by(Session.id)).all() if found else []
        members, summary = _members(db, patients, rows, deidentified)
        audit.append(db, principal.username, "export.deidentified" if deidentified else "export.identified",
                     "patients", {"ids": sorted(found), "sessions": [s.id for s, _ in rows]})
    partial = output.with_name(output.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    partial.replace(output)
    return {"file": str(output), **summary}


def _members(db, patients, rows, deidentified: bool) -> tuple[dict[str, bytes], dict]:
    codes = {p.id: (f"S-{secrets.token_hex(4)}" if deidentified else p.code) for p in patients}
    scrubbers = {p.id: scrubber_for(db, p) for p in patients} if deidentified else {}
    members: dict[str, bytes] = {}
    patient_docs, session_docs = [], []
    for p in patients:
        patient_docs.append(deidentified_patient(p, codes[p.id], scrubbers[p.id]) if deidentified
                            else patient_record(p))
    for row, task in rows:
        code = f"E-{secrets.token_hex(4)}" if deidentified else f"session-{row.id}"
        if deidentified:  # the numeric signals, as stored at ingestion
            data = db.scalar(select(Demonstration.data).where(Demonstration.session_id == row.id))
        else:
            try:
                data = signals_npz(open_session_folder(row.folder).signals())
            except ClinicError as exc:
                raise ClinicError(f"export: session {row.id}: {exc}") from None
        if deidentified:
            session_docs.append(deidentified_session(row, task, code, codes[row.patient_id], scrubbers[row.patient_id]))
        else:
            session_docs.append({"code": code, "patient": codes[row.patient_id], "folder": row.folder,
                                 "started_at": as_utc(row.started_at).isoformat(), "mode": row.mode,
                                 "duration_s": row.duration_s, "metrics": row.metrics, "metadata": row.metadata_doc,
                                 "task": {"hash": task.content_hash, "version": task.version, "name": task.name},
                                 "signals": f"signals/{code}.npz"})
        members[f"signals/{code}.npz"] = data
    manifest = {"format": FORMAT, "version": VERSION, "deidentified": deidentified,
                "n_patients": len(patient_docs), "n_sessions": len(session_docs)}
    if deidentified:
        manifest["method"] = "HIPAA Safe Harbor, 45 CFR 164.514(b)(2)"
        manifest["identifier_classes_removed"] = list(IDENTIFIER_CLASSES)
        manifest["time_stamps"] = "signals: seconds from the session start; dates: year only"
    members["manifest.json"] = _json(manifest)
    members["patients.json"] = _json(patient_docs)
    members["sessions.json"] = _json(session_docs)
    return members, {"deidentified": deidentified, "patients": len(patient_docs), "sessions": len(session_docs)}


def _json(value) -> bytes:
    return (json.dumps(value, indent=2, sort_keys=True, allow_nan=False) + "\n").encode("utf-8")
