"""What the dashboard adds to the clinic records, on the clinic's service layer (`studio.clinic`):
the tasks that can be assigned, the audit of every live control, demonstrations marked good or bad,
and models learnt from the good ones (kept as clinic models with their provenance).

Every function takes the store and an authenticated `Principal`, checks the role policy
(`studio.clinic.access.require`) and appends to the audit chain in the same transaction.
"""
from __future__ import annotations

import json
from pathlib import Path

from sqlalchemy import select

from studio.clinic import audit
from studio.clinic.access import Principal, require
from studio.clinic.errors import ClinicError
from studio.clinic.models import Demonstration, LearntModel, Patient, Task
from studio.clinic.models import Session as SessionRow
from studio.clinic.records import session_for, task_row
from studio.clinic.store import ClinicStore, utcnow

QUALITIES = ("good", "bad")
BASELINE_MODES = ("unassisted", "practice")  # the patient alone: an impedance recipe's other half


# --------------------------------------------------------------------------------------- tasks

def task_catalog(tasks_dir: Path | None) -> dict[str, dict]:
    """Task name -> document: the built-in templates and every task file (*.json) in `tasks_dir`."""
    from tasks import templates
    from tasks.document import load

    catalog = {name: templates.make(name).to_json() for name in templates.names()}
    if tasks_dir is not None and Path(tasks_dir).is_dir():
        for path in sorted(Path(tasks_dir).glob("*.json")):
            try:
                catalog[path.stem] = load(path).to_json()
            except (ValueError, OSError):  # an invalid file is not offered; `rehab-studio validate` says why
                continue
    return catalog


def resolve_task(catalog: dict[str, dict], name) -> dict:
    if not isinstance(name, str) or name not in catalog:
        raise ClinicError(f"task: no task {name!r} to assign (tasks: {', '.join(sorted(catalog))})")
    return catalog[name]


def task_summary(name: str, document: dict) -> dict:
    levels = sorted(document.get("difficulty", {}).get("levels", {}))
    return {"name": name, "goals": [g["type"] for g in document.get("goals", [])], "levels": levels,
            "active_level": document.get("difficulty", {}).get("active")}


# ------------------------------------------------------------------------------- live controls

def check_patient(store: ClinicStore, principal: Principal, patient_id, action: str = "session.write") -> int:
    """The patient id after the role and clinic checks (a session is started or controlled for them)."""
    if not isinstance(patient_id, int) or isinstance(patient_id, bool):
        raise ClinicError("patient_id: must be a patient's id (an integer)")
    require(principal, action, patient_id=patient_id)
    with store.unit("patient check") as db:
        patient = db.get(Patient, patient_id)
        if patient is None or patient.clinic_id != principal.clinic_id:
            raise ClinicError(f"patient_id: no patient {patient_id} in this clinic")
    return patient_id


def audit_control(store: ClinicStore, principal: Principal, live_id: str, patient_id: int, change: dict) -> None:
    """One live control (start, pause, stop, e-stop, mode, assistance) in the clinic audit log."""
    require(principal, "session.write", patient_id=patient_id)
    detail = {"patient": patient_id, **{k: change.get(k) for k in ("kind", "value", "change_id")}}
    with store.unit("session control") as db:
        audit.append(db, principal.username, "session.control", f"live/{live_id}", detail)


def audit_start(store: ClinicStore, principal: Principal, live_id: str, spec) -> None:
    require(principal, "session.write", patient_id=spec.patient_id)
    detail = {"patient": spec.patient_id, "task": spec.task_name, "robot": spec.robot, "mode": spec.mode,
              "seconds": spec.seconds, "model": spec.model_id}
    with store.unit("session start") as db:
        audit.append(db, principal.username, "session.start", f"live/{live_id}", detail)


# ----------------------------------------------------------------------------- demonstrations

def mark_demonstration(store: ClinicStore, principal: Principal, session_id: int, quality: str) -> dict:
    """Mark a recorded session good or bad as a demonstration (kept in the session's metadata)."""
    if quality not in QUALITIES:
        raise ClinicError(f"quality: must be one of {', '.join(QUALITIES)}, got {quality!r}")
    with store.unit("demonstration mark") as db:
        row = session_for(db, principal, session_id, "session.write")
        row.metadata_doc = {**(row.metadata_doc or {}), "demonstration_quality": quality,
                            "marked_by": principal.username, "marked_at": utcnow().isoformat()}
        audit.append(db, principal.username, "demonstration.mark", f"session/{session_id}", {"quality": quality})
        return {"session_id": session_id, "quality": quality}


def quality_of(row: SessionRow) -> str | None:
    return (row.metadata_doc or {}).get("demonstration_quality")


def session_qualities(store: ClinicStore, principal: Principal, session_ids: list[int]) -> dict[int, str | None]:
    with store.unit("demonstration marks") as db:
        return {sid: quality_of(session_for(db, principal, sid)) for sid in session_ids}


def learn_model(store: ClinicStore, principal: Principal, session_ids: list[int], models_dir: Path) -> dict:
    """Learn the task's recipe (`studio.session.demos.RECIPES`: ch. 5 impedance for a drawer, GMR
    for the others) from the sessions marked good (all of one patient and one task; an impedance
    recipe adds that patient's unassisted or practice sessions of the task not marked bad), write
    the model file and keep it as a clinic model with its provenance (demonstrations, parameters, who)."""
    import lfd
    from studio.session.demos import learn_recipe, recipe_for, task_document

    if not session_ids or not all(isinstance(s, int) for s in session_ids):
        raise ClinicError("session_ids: name at least one recorded session (ids)")
    with store.unit("learn: read") as db:
        rows = [session_for(db, principal, sid, "session.write") for sid in session_ids]
        not_good = [r.id for r in rows if quality_of(r) != "good"]
        if not_good:
            raise ClinicError(f"session_ids: sessions {', '.join(map(str, not_good))} are not marked good; "
                              f"only good demonstrations are learnt from")
        patients, tasks = {r.patient_id for r in rows}, {r.task_id for r in rows}
        if len(patients) > 1 or len(tasks) > 1:
            raise ClinicError("session_ids: the demonstrations must be of one patient and one task")
        folders = [r.folder for r in rows]
        goal, recipe = recipe_for((rows[0].metadata_doc or {}).get("task") or task_document(folders[0]))
        baseline = []
        if recipe.kind == "impedance":
            alone = db.scalars(select(SessionRow).where(
                SessionRow.patient_id == rows[0].patient_id, SessionRow.task_id == rows[0].task_id,
                SessionRow.mode.in_(BASELINE_MODES), SessionRow.id.not_in(session_ids)).order_by(SessionRow.id)).all()
            baseline = [(r.id, r.folder) for r in alone if quality_of(r) != "bad"]
    try:
        learnt = learn_recipe(recipe, folders, [folder for _, folder in baseline])
    except (ValueError, KeyError) as exc:
        raise ClinicError(f"learn: {exc}") from None
    parameters = {"patient_id": rows[0].patient_id, "session_ids": list(session_ids),
                  "unassisted_session_ids": [sid for sid, _ in baseline], "goal_type": goal,
                  **{k: learnt.training[k] for k in ("recipe", "inputs", "outputs", "n_components",
                                                     "n_samples_per_demonstration", "reg", "seed")}}
    model = lfd.LearntModel(learnt.behaviour, learnt.mapping, {**learnt.training, **parameters})
    document = json.loads(json.dumps(model.to_dict()))
    with store.unit("learn: keep") as db:
        demo_rows = db.scalars(select(Demonstration).where(Demonstration.session_id.in_(session_ids))).all()
        record = LearntModel(clinic_id=principal.clinic_id, task_id=rows[0].task_id, kind=model.kind,
                             document=document, parameters=parameters, created_by=principal.user_id,
                             origin=None, created_at=utcnow(), demonstrations=list(demo_rows))
        db.add(record)
        db.flush()
        audit.append(db, principal.username, "model.learn", f"model/{record.id}",
                     {"patient": rows[0].patient_id, "sessions": list(session_ids), "kind": model.kind})
        model_id = record.id
    path = write_model_file(models_dir, model_id, document)
    return {"id": model_id, "kind": model.kind, "patient_id": rows[0].patient_id, "sessions": list(session_ids),
            "file": str(path)}


def write_model_file(models_dir: Path, model_id: int, document: dict) -> Path:
    path = Path(models_dir) / f"model-{model_id}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


def list_models(store: ClinicStore, principal: Principal, patient_id: int | None = None) -> list[dict]:
    """The clinic's models with their provenance (patient, task, demonstrations, who, when)."""
    require(principal, "session.read", patient_id=patient_id if principal.role == "patient" else None)
    if principal.role == "patient":
        patient_id = principal.patient_id
    with store.unit("models") as db:
        rows = db.execute(select(LearntModel, Task).join(Task, Task.id == LearntModel.task_id, isouter=True)
                          .where(LearntModel.clinic_id == principal.clinic_id).order_by(LearntModel.id)).all()
        out = []
        for model, task in rows:
            owner = (model.parameters or {}).get("patient_id")
            if patient_id is not None and owner != patient_id:
                continue
            out.append({"id": model.id, "kind": model.kind, "patient_id": owner,
                        "task": task.name if task else None, "task_hash": task.content_hash if task else None,
                        "sessions": (model.parameters or {}).get("session_ids", []),
                        "demonstrations": [d.id for d in model.demonstrations], "created_by": model.created_by,
                        "created_at": model.created_at.isoformat(), "origin": model.origin})
        audit.append(db, principal.username, "model.read", "models", {"ids": [m["id"] for m in out]})
        return out


def model_for_session(store: ClinicStore, principal: Principal, model_id, patient_id: int, task_document: dict,
                      models_dir: Path) -> Path:
    """The model file of clinic model `model_id`, checked to belong to this patient and task."""
    if not isinstance(model_id, int) or isinstance(model_id, bool):
        raise ClinicError("model_id: must be a model's id (an integer)")
    require(principal, "session.write", patient_id=patient_id)
    with store.unit("model use") as db:
        model = db.get(LearntModel, model_id)
        if model is None or model.clinic_id != principal.clinic_id:
            raise ClinicError(f"model_id: no model {model_id} in this clinic")
        owner = (model.parameters or {}).get("patient_id")
        if owner is not None and owner != patient_id:
            raise ClinicError(f"model_id: model {model_id} was learnt for patient {owner}, not {patient_id}")
        if model.task_id is not None and model.task_id != task_row(db, task_document).id:
            raise ClinicError(f"model_id: model {model_id} was learnt on another task")
        audit.append(db, principal.username, "model.use", f"model/{model_id}", {"patient": patient_id})
        document = model.document
    return write_model_file(models_dir, model_id, document)


def session_detail(store: ClinicStore, principal: Principal, session_id: int) -> dict:
    """One recorded session for its page: the record, its demonstration mark (an audited read)."""
    from studio.clinic.records import session_record

    with store.unit("session show") as db:
        row = session_for(db, principal, session_id)
        task = db.get(Task, row.task_id)
        audit.append(db, principal.username, "session.read", f"session/{session_id}")
        return {**session_record(row, task), "quality": quality_of(row),
                "status": (row.metadata_doc or {}).get("status")}