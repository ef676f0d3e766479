"""A FHIR R5 bundle for one session, built and validated with `fhir.resources` (R5 models).

Resources: Patient, Practitioner (the therapist), Encounter (the session), Procedure (the robot
therapy), Device (the robot), Observation (one component per outcome metric, UCUM units),
ActivityDefinition (the task, versioned by its content hash), and Provenance for learnt models:
the model used in the session, and any model learnt from it.
"""

from __future__ import annotations

import uuid
from datetime import timedelta

from sqlalchemy import select

from studio.clinic import audit
from studio.clinic.access import Principal
from studio.clinic.models import Demonstration, LearntModel, Patient, Session, Task, User, model_demonstrations
from studio.clinic.records import as_utc, session_for
from studio.clinic.store import ClinicStore

METRIC_SYSTEM = "urn:rehab-studio:metric"
MODEL_SYSTEM = "urn:rehab-studio:learnt-model"
TASK_SYSTEM = "urn:rehab-studio:task"
# metric name suffix -> UCUM unit
UCUM_SUFFIXES = (("_m_per_s", "m/s"), ("_n_per_m", "N/m"), ("_m", "m"), ("_s", "s"), ("_n", "N"), ("_kg", "kg"),
                 ("_rad", "rad"), ("_j", "J"))


def _unit(metric: str) -> str:
    for suffix, unit in UCUM_SUFFIXES:
        if metric.endswith(suffix):
            return unit
    return "{count}" if metric in ("repetitions", "count") else "1"


def _ref(resource: dict) -> dict:
    return {"reference": resource["_url"]}


def _urn() -> str:
    return f"urn:uuid:{uuid.uuid4()}"


def session_bundle(store: ClinicStore, principal: Principal, session_id: int) -> dict:
    """The validated bundle as JSON (a dict); an audited read of identifiable data."""
    from fhir.resources.bundle import Bundle

    with store.unit("fhir") as db:
        row = session_for(db, principal, session_id)
        patient = db.get(Patient, row.patient_id)
        task = db.get(Task, row.task_id)
        therapist = db.get(User, row.therapist_id) if row.therapist_id else None
        learnt = db.scalars(select(LearntModel).join(model_demonstrations).join(
            Demonstration, Demonstration.id == model_demonstrations.c.demonstration_id)
            .where(Demonstration.session_id == row.id)).unique().all()
        resources = _resources(row, patient, task, therapist, learnt)
        audit.append(db, principal.username, "fhir.export", f"session/{row.id}", {"patient": patient.id})
    entries = []
    for resource in resources:
        url = resource.pop("_url")
        entries.append({"fullUrl": url, "resource": resource})
    document = {"resourceType": "Bundle", "type": "collection", "timestamp": as_utc(row.created_at).isoformat(),
                "entry": entries}
    return Bundle.model_validate(document).model_dump(mode="json", exclude_none=True)


def _resources(row: Session, patient: Patient, task: Task, therapist: User | None, learnt: list) -> list[dict]:
    ident = patient.identity
    start = as_utc(row.started_at)
    period = {"start": start.isoformat(), "end": (start + timedelta(seconds=row.duration_s)).isoformat()}
    fhir_patient = {"_url": _urn(), "resourceType": "Patient",
                    "identifier": [{"type": {"text": "Medical record number"}, "value": ident.mrn}],
                    "name": [{"text": ident.name}], "birthDate": ident.birth_date.isoformat()}
    telecom = [{"system": s, "value": v} for s, v in (("phone", ident.phone), ("email", ident.email)) if v]
    if telecom:
        fhir_patient["telecom"] = telecom
    if ident.address or ident.zip:
        fhir_patient["address"] = [{k: v for k, v in (("text", ident.address), ("city", ident.city),
                                                       ("state", ident.state), ("postalCode", ident.zip)) if v}]
    subject = _ref(fhir_patient)
    resources = [fhir_patient]
    practitioner = None
    if therapist is not None:
        practitioner = {"_url": _urn(), "resourceType": "Practitioner",
                        "identifier": [{"system": "urn:rehab-studio:user", "value": therapist.username}],
                        "name": [{"text": therapist.username}]}
        resources.append(practitioner)
    device = {"_url": _urn(), "resourceType": "Device", "status": "active",
              "displayName": "Rehab Studio robot arm (7-DOF, wrist force/torque sensor)",
              "type": [{"text": "Rehabilitation robot"}]}
    activity = {"_url": _urn(), "resourceType": "ActivityDefinition", "status": "active",
                "name": "".join(c for c in task.name.title() if c.isalnum())[:100] or "Task", "title": task.name,
                "version": task.content_hash, "kind": "Procedure",
                "identifier": [{"system": TASK_SYSTEM, "value": task.content_hash}]}
    encounter = {"_url": _urn(), "resourceType": "Encounter", "status": "completed", "subject": subject,
                 "class": [{"coding": [{"system": "http://terminology.hl7.org/CodeSystem/v3-ActCode",
                                        "code": "AMB", "display": "ambulatory"}]}],
                 "actualPeriod": period}
    if practitioner:
        encounter["participant"] = [{"actor": _ref(practitioner)}]
    procedure = {"_url": _urn(), "resourceType": "Procedure", "status": "completed", "subject": subject,
                 "encounter": _ref(encounter), "code": {"text": f"Robot-assisted rehabilitation ({row.mode} mode)"},
                 "occurrencePeriod": period, "used": [{"reference": _ref(device)}],
                 "instantiatesUri": [activity["_url"]]}
    if practitioner:
        procedure["performer"] = [{"actor": _ref(practitioner)}]
    resources += [device, activity, encounter, procedure]
    metrics = {k: v for k, v in (row.metrics or {}).items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
    if metrics:
        resources.append({"_url": _urn(), "resourceType": "Observation", "status": "final", "subject": subject,
                          "encounter": _ref(encounter), "effectivePeriod": period, "device": _ref(device),
                          "code": {"text": f"Outcome metrics of task {task.name}"},
                          "component": [{"code": {"coding": [{"system": METRIC_SYSTEM, "code": name}], "text": name},
                                         "valueQuantity": {"value": float(value), "unit": _unit(name),
                                                           "system": "http://unitsofmeasure.org", "code": _unit(name)}}
                                        for name, value in sorted(metrics.items())]})
    agent = [{"who": _ref(practitioner)}] if practitioner else [{"who": _ref(device)}]
    used = (row.metadata_doc or {}).get("model")
    if used:
        resources.append({"_url": _urn(), "resourceType": "Provenance", "target": [_ref(procedure)],
                          "recorded": period["end"], "agent": agent,
                          "activity": {"text": "assistance reproduced from a learnt model"},
                          "entity": [{"role": "source", "what": {"identifier": {"system": MODEL_SYSTEM,
                                                                                "value": str(used)}}}]})
    for model in learnt:
        resources.append({"_url": _urn(), "resourceType": "Provenance",
                          "target": [{"identifier": {"system": MODEL_SYSTEM, "value": str(model.id)},
                                      "display": f"learnt {model.kind} model {model.id}"}],
                          "recorded": as_utc(model.created_at).isoformat(), "agent": agent,
                          "activity": {"text": "learning from demonstration"},
                          "entity": [{"role": "source", "what": _ref(encounter)},
                                     {"role": "instantiates", "what": _ref(activity)}]})
    return resources
