"""The library of learnt interactions (thesis 8.2.6): publish, search, import.

A library is the `library_entries` table of a clinic database: usually the clinic network's
PostgreSQL server (`--library URL`), else the clinic's own database. Entries are signed bundles
(`studio.clinic.bundles`) that can also travel as files for offline exchange.

- publish: a learnt model, the sessions it was learnt from (their de-identified demonstrations),
  the task and the patient's descriptors; needs the patient's consent to library sharing;
- search: the most similar entries for a patient and a task: candidates are entries of the same
  task (by name, any version), ranked by Euclidean distance between [descriptor, trajectory]
  vectors (`studio.clinic.features`): exact k-nearest neighbours over an in-memory index that is
  topped up from the database before each query;
- import: verify an entry and write its model as an lfd model file, usable at once with
  `rehab-studio run --mode assist --model FILE`.
"""

from __future__ import annotations

import copy
import io
import json
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from sqlalchemy import func, select

from studio.clinic import audit, bundles, features
from studio.clinic.access import Principal, require
from studio.clinic.deidentify import Scrubber
from studio.clinic.errors import ClinicError
from studio.clinic.exports import scrubber_for
from studio.clinic.models import (Demonstration, LearntModel, LibraryDemonstration, LibraryEntry, Patient,
                                  PatientDescriptor, Session, Task)
from studio.clinic.records import has_consent, session_for, task_row
from studio.clinic.store import ClinicStore, utcnow

PAYLOAD_FORMAT = "rehab-studio.interaction"
# training fields kept verbatim: a task content hash identifies a task document, not a person, and
# `run --mode assist` checks a model against its task by it
KEPT_TRAINING_KEYS = ("task_hash", "mode")


def _model_document(model: str | Path | dict) -> dict:
    """A validated lfd model document (from a file or a parsed dict)."""
    import lfd

    if isinstance(model, dict):
        document = model
    else:
        try:
            document = json.loads(Path(model).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ClinicError(f"--model: {model} does not exist") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ClinicError(f"--model: {model} is not valid JSON ({exc})") from None
    try:
        lfd.model_from_dict(document)
    except lfd.LfdInputError as exc:
        raise ClinicError(f"--model: {exc}") from None
    return document


def _shareable_model(document: dict, scrub: Scrubber) -> dict:
    """The model with its training record stripped of file paths and free text that could identify."""
    shared = copy.deepcopy(document)
    training = shared.get("training", {})
    demos = training.pop("demonstrations", None)
    if isinstance(demos, dict):
        training["n_demonstrations"] = {k: len(v) for k, v in demos.items() if isinstance(v, list)}
    elif isinstance(demos, list):
        training["n_demonstrations"] = len(demos)
    kept = {k: training[k] for k in KEPT_TRAINING_KEYS if isinstance(training.get(k), str)}
    shared["training"] = {**scrub.value(training), **kept}
    return shared


@dataclass(frozen=True)
class Published:
    entry_id: str
    model_id: int
    bundle_path: str | None
    library: str | None
    n_demonstrations: int


def publish(store: ClinicStore, principal: Principal, model: str | Path | dict, session_ids: list[int], *,
            bundle_path: str | Path | None = None, library: ClinicStore | None = None,
            key=None) -> Published:
    """Record the model with its provenance, then publish it to a bundle file and/or a library."""
    require(principal, "library.publish")
    if not session_ids:
        raise ClinicError("--session: name the sessions the model was learnt from")
    if bundle_path is None and library is None:
        raise ClinicError("publish: give -o BUNDLE and/or --library URL")
    document = _model_document(model)
    key = key or bundles.load_or_create_key()
    with store.unit("publish") as db:
        sessions = [session_for(db, principal, sid) for sid in session_ids]
        patients, tasks = {s.patient_id for s in sessions}, {s.task_id for s in sessions}
        if len(patients) != 1 or len(tasks) != 1:
            raise ClinicError("--session: the sessions of one published interaction must share one patient and "
                              "one task")
        patient = db.get(Patient, patients.pop())
        if not has_consent(db, patient.id, "library"):
            raise ClinicError(f"publish: patient {patient.id} has not consented to sharing in the library "
                              f"(consent scope 'library')")
        task = db.get(Task, tasks.pop())
        demos = db.scalars(select(Demonstration).where(Demonstration.session_id.in_(session_ids))
                           .order_by(Demonstration.id)).all()
        scrub = scrubber_for(db, patient)
        record = LearntModel(clinic_id=principal.clinic_id, task_id=task.id, kind=document["kind"] if
                             "kind" in document else "gmr", document=document,
                             parameters={k: v for k, v in document.get("training", {}).items()
                                         if k != "demonstrations"},
                             created_by=principal.user_id, created_at=utcnow(), demonstrations=list(demos))
        db.add(record)
        db.flush()
        bundle = _bundle(demos, task, patient.descriptor, _shareable_model(document, scrub), scrub, key)
        record.origin = bundle.entry_id
        if bundle_path is not None:
            _write_atomically(Path(bundle_path), bundle.data)
        if library is not None and library.url == store.url:
            _add_entry(db, bundle)  # one transaction with the model record
        elif library is not None:
            add_to_library(library, bundle)
        audit.append(db, principal.username, "library.publish", f"patient/{patient.id}",
                     {"model": record.id, "entry": bundle.entry_id, "sessions": sorted(session_ids)})
        return Published(bundle.entry_id, record.id, str(bundle_path) if bundle_path else None,
                         library.url if library else None, len(demos))


def _bundle(demos: list[Demonstration], task: Task, descriptor: PatientDescriptor,
            model: dict, scrub: Scrubber, key) -> bundles.Bundle:
    descriptors = {"age_band": descriptor.age_band, "affected_side": descriptor.affected_side,
                   "diagnosis_code": descriptor.diagnosis_code, "impairment": scrub.value(descriptor.impairment)}
    desc_vector = features.descriptor_features(descriptors)
    files, records = {}, []
    for i, demo in enumerate(demos):
        name = f"demonstrations/{i}.npz"
        files[name] = demo.data  # numeric signals only, times from the session start
        trajectory = features.vector_from_bytes(demo.features) if demo.features else None
        records.append({"file": name, "signals": demo.signals, "duration_s": demo.duration_s,
                        "position_signal": demo.position_signal,
                        "trajectory": trajectory.tolist() if trajectory is not None else None})
    payload = {"format": PAYLOAD_FORMAT, "task": {"hash": task.content_hash, "name": scrub.text(task.name),
                                                  "version": task.version, "document": scrub.value(task.document)},
               "model": model, "descriptors": descriptors, "descriptor_vector": desc_vector.tolist(),
               "demonstrations": records}
    return bundles.build(payload, files, key)


def _write_atomically(path: Path, data: bytes) -> None:
    partial = path.with_name(path.name + ".partial")
    partial.write_bytes(data)
    partial.replace(path)


def add_to_library(library: ClinicStore, bundle: bundles.Bundle) -> bool:
    """Store a verified bundle in a library database; False if it was already there."""
    with library.unit("library add") as db:
        return _add_entry(db, bundle)


def _add_entry(db, bundle: bundles.Bundle) -> bool:
    payload = bundle.payload
    if db.get(LibraryEntry, bundle.entry_id) is not None:
        return False
    db.add(LibraryEntry(id=bundle.entry_id, origin=bundle.origin, task_hash=payload["task"]["hash"],
                        task_name=payload["task"]["name"], kind=payload["model"].get("kind", "gmr"),
                        descriptors=payload["descriptors"], head=bundles.head(bundle), bundle=bundle.data,
                        published_at=utcnow()))
    db.flush()
    for vector in entry_vectors(payload):
        db.add(LibraryDemonstration(entry_id=bundle.entry_id, vector=features.vector_bytes(vector)))
    return True


def entry_vectors(payload: dict) -> list[np.ndarray]:
    desc = features.descriptor_features(payload["descriptors"])
    out = []
    for demo in payload["demonstrations"]:
        trajectory = demo.get("trajectory")
        if trajectory is not None and len(trajectory) == features.TRAJECTORY_DIM:
            out.append(np.concatenate([desc, np.asarray(trajectory, dtype=np.float32)]))
    return out


class LibraryIndex:
    """Vectors of every library demonstration in memory, grouped by task name, refreshed by row id."""

    def __init__(self):
        self._lock = threading.Lock()
        self._last_id = 0
        self._entry_ids: list[str] = []
        self._entries: dict[str, dict] = {}  # entry id -> task, kind, origin, descriptors
        self._task_names: list[str] = []
        self._task_hashes: list[str] = []
        self._chunks: list[np.ndarray] = []
        self._matrix = np.zeros((0, features.DESCRIPTOR_DIM + features.TRAJECTORY_DIM), dtype=np.float32)
        self._groups: dict[tuple[str, bool], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def refresh(self, db) -> int:
        """Load rows added since the last refresh (in the caller's transaction); returns how many."""
        with self._lock:
            newest = db.scalar(select(func.max(LibraryDemonstration.id)))  # an index lookup: cheap when nothing is new
            if newest is None or newest <= self._last_id:
                return 0
            rows = db.execute(select(LibraryDemonstration.id, LibraryDemonstration.vector, LibraryEntry.id,
                                     LibraryEntry.task_name, LibraryEntry.task_hash)
                              .join(LibraryEntry, LibraryEntry.id == LibraryDemonstration.entry_id)
                              .where(LibraryDemonstration.id > self._last_id)
                              .order_by(LibraryDemonstration.id)).all()
            if not rows:
                return 0
            new_entries = {r[2] for r in rows} - self._entries.keys()
            for start in range(0, len(new_entries), 5000):  # what results show, so a query needs no lookup
                chunk = sorted(new_entries)[start:start + 5000]
                for e in db.execute(select(LibraryEntry.id, LibraryEntry.task_name, LibraryEntry.kind,
                                           LibraryEntry.origin, LibraryEntry.descriptors)
                                    .where(LibraryEntry.id.in_(chunk))):
                    self._entries[e.id] = {"task": e.task_name, "kind": e.kind, "origin": e.origin,
                                           "descriptors": e.descriptors}
            block = np.frombuffer(b"".join(r[1] for r in rows), dtype="<f4").reshape(len(rows), -1)
            self._matrix = np.vstack([self._matrix, block]) if len(self._matrix) else block
            self._entry_ids += [r[2] for r in rows]
            self._task_names += [r[3] for r in rows]
            self._task_hashes += [r[4] for r in rows]
            self._last_id = rows[-1][0]
            self._groups.clear()
            return len(rows)

    def _group(self, task_name: str, with_trajectory: bool):
        """(matrix rows, their vectors, squared norms) of one task; descriptor columns only if asked."""
        key = (task_name, with_trajectory)
        if key not in self._groups:
            rows = np.flatnonzero(np.asarray(self._task_names, dtype=object) == task_name)
            vectors = self._matrix[rows] if with_trajectory else self._matrix[rows, :features.DESCRIPTOR_DIM]
            vectors = np.ascontiguousarray(vectors, dtype=np.float32)
            self._groups[key] = (rows, vectors, np.einsum("ij,ij->i", vectors, vectors, dtype=np.float64))
        return self._groups[key]

    def query(self, task_name: str, vector: np.ndarray, k: int) -> list[tuple[str, float, int]]:
        """[(entry id, distance, matrix row)] of the k nearest entries (best demonstration of each).

        Exact brute-force Euclidean k-NN, as scikit-learn's NearestNeighbors(algorithm="brute")
        computes it (the tests check against it), as one float32 matrix-vector product with
        precomputed squared norms: the fastest exact search at this size on one core.
        """
        with_trajectory = len(vector) == self._matrix.shape[1]
        rows, vectors, norms = self._group(task_name, with_trajectory)
        if not len(rows):
            return []
        q = np.asarray(vector, dtype=np.float32)
        squared = norms - 2.0 * (vectors @ q) + float(q.astype(np.float64) @ q)
        n = min(len(rows), max(4 * k, k + 8))
        while True:
            nearest = np.argpartition(squared, n - 1)[:n] if n < len(rows) else np.arange(len(rows))
            # exact distances of the candidates (the expansion above loses digits near zero)
            exact = np.linalg.norm(vectors[nearest].astype(np.float64) - q.astype(np.float64), axis=1)
            order = np.argsort(exact, kind="stable")
            best: dict[str, tuple[float, int]] = {}
            for i, d in zip(nearest[order], exact[order]):
                entry = self._entry_ids[rows[i]]
                if entry not in best:
                    best[entry] = (float(d), int(rows[i]))
            if len(best) >= k or n == len(rows):
                break
            n = min(len(rows), 4 * n)
        ranked = sorted(best.items(), key=lambda item: item[1][0])[:k]
        return [(entry, d, row) for entry, (d, row) in ranked]

    def entry(self, entry_id: str) -> dict:
        return dict(self._entries[entry_id])

    def task_hash_of(self, row: int) -> str:
        return self._task_hashes[row]

    def vector_of(self, row: int) -> np.ndarray:
        return self._matrix[row]


_indexes: dict[str, LibraryIndex] = {}


def index_for(library: ClinicStore) -> LibraryIndex:
    return _indexes.setdefault(library.url, LibraryIndex())


def search(store: ClinicStore, principal: Principal, *, task: str, patient_id: int | None = None,
           descriptors: dict | None = None, session_id: int | None = None, k: int = 5,
           library: ClinicStore | None = None) -> list[dict]:
    """The k library entries most similar for a patient (or explicit descriptors) and a task.

    task: a task content hash known to the clinic, or a task name. The trajectory part uses
    `session_id`'s demonstration, else the patient's latest session of the task; without either
    the ranking is by descriptors alone.
    """
    require(principal, "library.search")
    if k < 1:
        raise ClinicError(f"-k: must be >= 1, got {k}")
    library = library or store
    trajectory = None
    with store.unit("library search") as db:  # one transaction (and round trip set) when the library is local
        looks_like_hash = len(task) == 64 and all(c in "0123456789abcdef" for c in task)
        task_row_ = db.scalar(select(Task).where(Task.content_hash == task)) if looks_like_hash else None
        task_name, task_hash = (task_row_.name, task_row_.content_hash) if task_row_ else (task, None)
        if patient_id is not None:
            require(principal, "patient.read", patient_id=patient_id)
            patient = db.get(Patient, patient_id)
            if patient is None or patient.clinic_id != principal.clinic_id:
                raise ClinicError(f"--patient: no patient {patient_id} in this clinic")
            d = patient.descriptor
            descriptors = {"age_band": d.age_band, "affected_side": d.affected_side,
                           "diagnosis_code": d.diagnosis_code, "impairment": d.impairment}
            trajectory = _patient_trajectory(db, principal, patient_id, session_id, task_row_)
            audit.append(db, principal.username, "library.search", f"patient/{patient_id}", {"task": task_name})
        if descriptors is None:
            raise ClinicError("search: give --patient, or the descriptors --age-band, --affected-side, --diagnosis")
        try:
            query = features.descriptor_features(descriptors)
        except (KeyError, ValueError) as exc:
            raise ClinicError(f"search: descriptors: {exc}") from None
        if trajectory is not None:
            query = np.concatenate([query, trajectory])
        if library.url == store.url:
            return _nearest(db, index_for(store), task_name, task_hash, query, trajectory, k)
    with library.unit("library search") as db:
        return _nearest(db, index_for(library), task_name, task_hash, query, trajectory, k)


def _nearest(db, index: LibraryIndex, task_name: str, task_hash: str | None, query: np.ndarray,
             trajectory: np.ndarray | None, k: int) -> list[dict]:
    index.refresh(db)
    results = []
    for entry, distance, row in index.query(task_name, query, k):
        stored = index.vector_of(row)
        desc_d = float(np.linalg.norm(stored[:features.DESCRIPTOR_DIM] - query[:features.DESCRIPTOR_DIM]))
        results.append({"entry": entry, "distance": distance, "descriptor_distance": desc_d,
                        "trajectory_distance": (float(np.linalg.norm(stored[features.DESCRIPTOR_DIM:] - trajectory))
                                                if trajectory is not None else None),
                        "same_task_version": task_hash is not None and index.task_hash_of(row) == task_hash})
    for result in results:
        result.update(index.entry(result["entry"]))
    return results


def _patient_trajectory(db, principal, patient_id, session_id, task) -> np.ndarray | None:
    query = select(Demonstration).join(Session, Session.id == Demonstration.session_id)
    if session_id is not None:
        session = session_for(db, principal, session_id)
        if session.patient_id != patient_id:
            raise ClinicError(f"--session: session {session_id} is not one of patient {patient_id}'s")
        query = query.where(Session.id == session_id)
    else:
        query = query.where(Session.patient_id == patient_id)
        if task is not None:
            query = query.where(Session.task_id == task.id)
    demo = db.scalars(query.order_by(Demonstration.id.desc()).limit(1)).first()
    if demo is None or not demo.features:
        return None
    return features.vector_from_bytes(demo.features)


def import_model(store: ClinicStore, principal: Principal, source: str, output: str | Path, *,
                 library: ClinicStore | None = None, trusted: set[str] | None = None) -> dict:
    """Write a library entry's model (by entry id, or from a bundle file) as an lfd model file.

    A bundle file is also added to the clinic's own library, so later searches find it. The model
    is recorded in `learnt_models` with the entry as its origin.
    """
    require(principal, "library.import")
    library = library or store
    path = Path(source)
    if path.is_file():
        bundle = bundles.read_file(path, trusted)
        add_to_library(store, bundle)
    else:
        with library.unit("library import") as db:
            entry = db.get(LibraryEntry, source)
            if entry is None:
                matches = db.scalars(select(LibraryEntry.id).where(LibraryEntry.id.startswith(source))).all() \
                    if len(source) >= 8 else []
                if len(matches) != 1:
                    raise ClinicError(f"import: {source!r} is neither a bundle file nor a library entry id")
                entry = db.get(LibraryEntry, matches[0])
            data = entry.head  # the model needs no demonstration files: skip reading them
        bundle = bundles.read(data, f"library entry {entry.id}", trusted, partial=True)
    document = _model_document(bundle.payload["model"])
    document = {**document, "training": {**document.get("training", {}), "library_entry": bundle.entry_id,
                                         "library_origin": bundle.origin}}
    with store.unit("library import") as db:
        task = (db.scalar(select(Task).where(Task.content_hash == bundle.payload["task"]["hash"]))
                or task_row(db, bundle.payload["task"]["document"]))
        record = LearntModel(clinic_id=principal.clinic_id, task_id=task.id, kind=document.get("kind", "gmr"),
                             document=document, parameters=document.get("training", {}), created_by=principal.user_id,
                             origin=bundle.entry_id, created_at=utcnow())
        db.add(record)
        db.flush()
        audit.append(db, principal.username, "library.import", f"model/{record.id}", {"entry": bundle.entry_id})
        # the file last, inside the transaction: a failed write leaves no record, a failed commit no file
        _write_atomically(Path(output), (json.dumps(document, indent=2, allow_nan=False) + "\n").encode())
    return {"entry": bundle.entry_id, "origin": bundle.origin, "model_id": record.id, "file": str(output),
            "kind": document.get("kind", "gmr"), "task": bundle.payload["task"]["name"]}


def demonstration_signals(bundle: bundles.Bundle, index: int) -> dict[str, np.ndarray]:
    """A bundle's demonstration arrays (`NAME`, `NAME.time_s`)."""
    record = bundle.payload["demonstrations"][index]
    with np.load(io.BytesIO(bundle.files[record["file"]]), allow_pickle=False) as arrays:
        return {name: arrays[name] for name in arrays.files}
