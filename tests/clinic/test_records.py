"""Patients, tasks and sessions: validation, duplicates, versioning, session folders."""

import json
from datetime import date

import numpy as np
import pytest
from sqlalchemy import func, select

from studio.clinic import features, records, store as clinic_store
from studio.clinic.errors import ClinicError
from studio.clinic.models import Demonstration, Patient, Session
from studio.clinic.testing import write_session_folder
from studio.recording import open_session


def _count(store, model):
    with store.unit("count") as session:
        return session.scalar(select(func.count()).select_from(model))


@pytest.mark.parametrize("birth, on, band", [("1936-06-01", "2026-05-31", "80-89"), ("1936-06-01", "2026-06-01", "90+"),
                                             ("2000-01-01", "2026-01-01", "20-29"), ("1990-12-31", "2000-12-30", "0-9")])
def test_age_bands_are_ten_years_and_90_plus(birth, on, band):
    assert records.age_band(date.fromisoformat(birth), date.fromisoformat(on)) == band


def test_duplicate_patients_are_refused(clinic):
    store, seed = clinic
    before = _count(store, Patient)
    with pytest.raises(ClinicError, match=r"--mrn: patient \d+ .* already has MRN 'MRN-SELF' \(duplicate patient\)"):
        records.add_patient(store, seed.therapist, name="Someone New", birth_date="1990-01-01", mrn="MRN-SELF",
                            affected_side="left", diagnosis="I63.9")
    with pytest.raises(ClinicError, match="same name and birth date"):
        records.add_patient(store, seed.therapist, name="Pat Self", birth_date="1960-05-06", mrn="MRN-NEW",
                            affected_side="left", diagnosis="I63.9")
    assert _count(store, Patient) == before
    # the same MRN in another clinic is another patient
    records.add_patient(store, seed.other_therapist, name="Pat Self", birth_date="1960-05-06", mrn="MRN-SELF",
                        affected_side="right", diagnosis="I63.9")


@pytest.mark.parametrize("field, value, rule", [
    ("birth_date", "1960-13-01", "--birth-date: must be a date"), ("birth_date", "2999-01-01", "in the future"),
    ("diagnosis", "stroke", "--diagnosis: must be an ICD-10"), ("affected_side", "up", "--affected-side: must be one of"),
    ("zip", "ABCDE", "--zip: must be a US ZIP"), ("email", "no-at-sign", "--email:"), ("mrn", " ", "--mrn: must not be empty"),
])
def test_bad_patient_fields_are_named(clinic, field, value, rule):
    store, seed = clinic
    fields = dict(name="Valid Name", birth_date="1970-01-01", mrn="M-VALID", affected_side="left", diagnosis="I63.9")
    fields[field] = value
    with pytest.raises(ClinicError, match=rule):
        records.add_patient(store, seed.therapist, **fields)
    assert _count(store, Patient) == 2


def _positions(folder):
    """patient.position as studio.recording reads it (independent of the clinic's adapter)."""
    t, v = open_session(folder).signal("patient.position")
    return t, v


def test_a_session_folder_is_indexed_with_its_task_version_and_trajectory(clinic, tmp_path):
    store, seed = clinic
    folder = write_session_folder(tmp_path / "s1", duration_s=6.0)
    first = records.add_session(store, seed.therapist, str(folder), seed.patient_id)
    same_task = records.add_session(store, seed.therapist, str(write_session_folder(tmp_path / "s2", seed=1)),
                                    seed.patient_id)
    changed = {"schema": "rehab-studio.task", "version": 1, "objects": [{"id": "shelf"}], "goals": [],
               "metadata": {"name": "Reach to shelf", "notes": "higher shelf"}}
    second = records.add_session(store, seed.therapist, str(write_session_folder(tmp_path / "s3", task=changed)),
                                 seed.patient_id)
    assert first["task_hash"] == same_task["task_hash"] and first["task_version"] == same_task["task_version"] == 1
    assert second["task_version"] == 2 and second["task_hash"] != first["task_hash"]
    listed = records.list_sessions(store, seed.therapist, seed.patient_id)
    assert [s["id"] for s in listed] == [first["id"], same_task["id"], second["id"]]
    assert listed[0]["mode"] == "assist" and listed[0]["duration_s"] == pytest.approx(6.0)
    assert listed[0]["started_at"].startswith("2026-03-14T09:30:00")
    with store.unit("demo") as session:
        demo = session.scalar(select(Demonstration).where(Demonstration.session_id == first["id"]))
    t, p = _positions(folder)
    expected = features.trajectory_features(t, p)
    np.testing.assert_allclose(features.vector_from_bytes(demo.features), expected, rtol=1e-6)
    assert demo.position_signal == "patient.position" and demo.n_samples == len(t)
    np.testing.assert_allclose(expected[3 * (features.N_POINTS - 1)], p[-1, 0] - p[0, 0], atol=1e-6)


def test_the_same_folder_is_not_indexed_twice(clinic, tmp_path):
    store, seed = clinic
    folder = write_session_folder(tmp_path / "s")
    records.add_session(store, seed.therapist, str(folder), seed.patient_id)
    with pytest.raises(ClinicError, match="already indexed"):
        records.add_session(store, seed.therapist, str(folder), seed.patient_id)
    assert _count(store, Session) == 1


def _edit_metadata(folder, **changes):
    path = folder / "metadata.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


@pytest.mark.parametrize("damage, rule", [
    (lambda f: __import__("shutil").rmtree(f), "does not exist"),
    (lambda f: (f / "metadata.json").unlink(), "metadata.json is missing"),
    (lambda f: (f / "metadata.json").write_text("{not json"), "not valid JSON"),
    (lambda f: (f / "metadata.json").write_text('{"task": {}, "mode": 3}'), "format: must be"),
    (lambda f: _edit_metadata(f, task="a string"), "task: must be the task document"),
    (lambda f: _edit_metadata(f, started_at="yesterday"), "started_at: must be an ISO 8601"),
    (lambda f: (f / "signals.mcap").unlink(), "signals.mcap is missing"),
    (lambda f: (f / "signals.mcap").write_bytes(b"garbage" * 100), "not a readable MCAP"),
])
def test_a_missing_or_corrupt_session_folder_is_refused_and_nothing_is_written(clinic, tmp_path, damage, rule):
    store, seed = clinic
    folder = write_session_folder(tmp_path / "s")
    damage(folder)
    with pytest.raises(ClinicError, match=rule):
        records.add_session(store, seed.therapist, str(folder), seed.patient_id)
    assert _count(store, Session) == 0 and _count(store, Demonstration) == 0
    assert clinic_store.verify_audit(store, seed.admin)[1] == []


def _chunk_offsets(path):
    from mcap.reader import make_reader

    with open(path, "rb") as stream:
        return [c.chunk_start_offset for c in make_reader(stream).get_summary().chunk_indexes]


def test_a_recording_killed_between_chunks_is_read_up_to_its_last_chunk(clinic, tmp_path):
    store, seed = clinic
    folder = write_session_folder(tmp_path / "s", duration_s=10.0)
    data = (folder / "signals.mcap").read_bytes()
    offsets = _chunk_offsets(folder / "signals.mcap")
    (folder / "signals.mcap").write_bytes(data[:offsets[len(offsets) // 2]])  # no footer: a killed writer
    records.add_session(store, seed.therapist, str(folder), seed.patient_id)
    duration = records.list_sessions(store, seed.therapist)[0]["duration_s"]
    assert 3.0 < duration < 7.0


def test_a_recording_torn_inside_a_record_gives_a_clear_answer(clinic, tmp_path):
    """Either the whole records before the tear are read, or a one-line error names the file."""
    store, seed = clinic
    folder = write_session_folder(tmp_path / "s", duration_s=10.0)
    data = (folder / "signals.mcap").read_bytes()
    offsets = _chunk_offsets(folder / "signals.mcap")
    (folder / "signals.mcap").write_bytes(data[:offsets[len(offsets) // 2] + 7])  # mid record header
    try:
        records.add_session(store, seed.therapist, str(folder), seed.patient_id)
    except ClinicError as exc:
        assert "signals.mcap" in str(exc) and "\n" not in str(exc)
        assert _count(store, Session) == 0
    else:
        assert 3.0 < records.list_sessions(store, seed.therapist)[0]["duration_s"] < 7.0


def test_consent_latest_decision_counts(clinic):
    store, seed = clinic
    with store.unit("c") as session:
        assert records.has_consent(session, seed.patient_id, "library")
        assert not records.has_consent(session, seed.other_patient_id, "library")
    records.record_consent(store, seed.therapist, seed.patient_id, "library", False)
    with store.unit("c") as session:
        assert not records.has_consent(session, seed.patient_id, "library")
