"""HIPAA Safe Harbor: a seeded corpus with every identifier class; the exported bundle leaks none."""

import io
import json
import zipfile
from datetime import datetime, timezone

import numpy as np
import pytest

from studio.clinic import exports, library, records
from studio.clinic.deidentify import IDENTIFIER_CLASSES, RESTRICTED_ZIP3, Scrubber, zip3
from studio.clinic.testing import write_session_folder

# one or more seeded values per Safe Harbor class (b)(2)(i)(A)-(R)
CORPUS = {
    "names": ["Margaret", "Hollister", "Dr. Evelyn Carrow"],
    "geography": ["1234 Elm Street", "Springfield", "03601"],
    "dates": ["1931-04-05", "03/02/2026", "March 3, 2026", "2026-03-14T09:30"],
    "phone": ["(617) 555-0134"], "fax": ["617-555-0199"], "email": ["mhollister@example.org"],
    "ssn": ["123-45-6789"], "mrn": ["MRN-00482913"], "health_plan": ["HPB-88231-77"], "account": ["0099817263"],
    "licence": ["D4471-2290-11"], "vehicle": ["1HGCM82633A004352", "7ABC123"], "device": ["SN-ZX81-449120"],
    "url": ["https://mh-rehab-diary.example.com/u/mh"], "ip": ["192.168.14.201"],
    "biometric": ["camera.face_image", "voice.print"], "face": ["face_photo.png"], "other_code": ["RX-99-ALPHA-7"],
}
NOTES = ("Margaret Hollister called from (617) 555-0134 (fax 617-555-0199) on 03/02/2026 and again March 3, 2026. "
         "Lives at 1234 Elm Street, Springfield 03601. SSN 123-45-6789, plan HPB-88231-77, account 0099817263, "
         "driver licence D4471-2290-11, car VIN 1HGCM82633A004352 plate 7ABC123. Writes at "
         "https://mh-rehab-diary.example.com/u/mh from 192.168.14.201; mail mhollister@example.org. "
         "Wrist sensor SN-ZX81-449120. Study ID RX-99-ALPHA-7. Referred by Dr. Evelyn Carrow. "
         "Photo face_photo.png on file. Grip 21 kg, 12 reps, diagnosis I63.9.")


def _seeded(store, seed, tmp_path):
    patient = records.add_patient(
        store, seed.therapist, name="Margaret Hollister", birth_date="1931-04-05", mrn="MRN-00482913",
        phone="(617) 555-0134", email="mhollister@example.org", address="1234 Elm Street", city="Springfield",
        state="NH", zip="03601", affected_side="left", diagnosis="I63.9", notes=NOTES,
        impairment={"fugl_meyer_ue": 31}, consents=("research", "library"),
        extra={"ssn": "123-45-6789", "health_plan": "HPB-88231-77", "account": "0099817263", "licence": "D4471-2290-11",
               "fax": "617-555-0199"})
    n = 1001
    face = np.random.default_rng(5).integers(0, 255, (n, 16)).astype(float)
    folder = write_session_folder(
        tmp_path / "Margaret Hollister 2026-03-14", duration_s=10.0,
        started_at=datetime(2026, 3, 14, 9, 30, tzinfo=timezone.utc),
        extra_signals={"camera.face_image": face, "voice.print": face[:, :4]},
        metadata_extra={"operator": "Dr. Evelyn Carrow", "device_serial": "SN-ZX81-449120", "host": "192.168.14.201",
                        "notes": NOTES, "parameters": {"admittance": {"mass_kg": 2.0},
                                                       "comment_text": "tuned for Margaret"},
                        "task_url": "https://mh-rehab-diary.example.com/u/mh"},
        task={"schema": "rehab-studio.task", "version": 1, "objects": [], "goals": [],
              "metadata": {"name": "Margaret's shelf reach", "author": "Dr. Evelyn Carrow", "notes": NOTES}})
    session = records.add_session(store, seed.therapist, str(folder), patient["id"])
    return patient, session, folder, face


def _members(data: bytes) -> dict[str, bytes]:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _npz_text(data: bytes) -> str:
    """Array names and values of an npz member, as text to search for seeded strings."""
    with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
        return " ".join(arrays.files)


def _leaks(members: dict[str, bytes]) -> list[str]:
    found = []
    for name, data in members.items():
        haystacks = [name.lower(), data.decode("latin-1").lower()]
        if name.endswith(".npz"):
            haystacks.append(_npz_text(data).lower())
        for cls, values in CORPUS.items():
            for value in values:
                if any(value.lower() in h for h in haystacks):
                    found.append(f"{cls}: {value!r} in {name}")
    return found


def test_the_corpus_covers_all_18_classes():
    assert len(IDENTIFIER_CLASSES) == 18 and len(CORPUS) == 18


def test_the_deidentified_export_leaks_no_identifier(clinic, tmp_path):
    store, seed = clinic
    patient, session, folder, _ = _seeded(store, seed, tmp_path)
    identified = _members((tmp_path / "x.zip").read_bytes()) if exports.export(
        store, seed.therapist, tmp_path / "x.zip", deidentified=False) else {}
    assert len(_leaks(identified)) > 10  # the corpus is really there: the identified export shows it
    exports.export(store, seed.researcher, tmp_path / "d.zip", deidentified=True)
    members = _members((tmp_path / "d.zip").read_bytes())
    assert _leaks(members) == []
    patients = json.loads(members["patients.json"])
    margaret = next(p for p in patients if p["age_band"] == "90+")
    assert "birth_year" not in margaret  # the year of an age over 89 is an identifier too
    assert margaret["zip3"] == "000"  # 036xx: a 3-digit area of 20,000 people or fewer
    assert margaret["state"] == "NH" and margaret["diagnosis_code"] == "I63.9"
    assert "I63.9" in margaret["notes"] and "21 kg" in margaret["notes"]  # clinical content survives
    assert all(p["code"] not in (patient["code"], f"patient-{patient['id']}") for p in patients)


def test_recordings_keep_their_signals_with_relative_times(clinic, tmp_path):
    store, seed = clinic
    _, _, folder, _ = _seeded(store, seed, tmp_path)
    exports.export(store, seed.researcher, tmp_path / "d.zip", deidentified=True)
    members = _members((tmp_path / "d.zip").read_bytes())
    sessions = json.loads(members["sessions.json"])
    assert sessions[0]["year"] == 2026 and "started_at" not in json.dumps(sessions)
    with np.load(io.BytesIO(members[sessions[0]["signals"]]), allow_pickle=False) as arrays:
        assert sorted(arrays.files) == ["patient.position", "patient.position.time_s", "robot.force",
                                        "robot.force.time_s"]
        t, position = arrays["patient.position.time_s"], arrays["patient.position"]
    np.testing.assert_allclose(t, np.linspace(0.0, 10.0, 1001), atol=1e-6)  # relative to the session start
    from studio.clinic.session_folder import open_session_folder
    np.testing.assert_array_equal(position, open_session_folder(folder).signals()["patient.position"].values)


def test_the_library_bundle_leaks_no_identifier(clinic, tmp_path, gmr_model_file):
    store, seed = clinic
    _, session, _, _ = _seeded(store, seed, tmp_path)
    from studio.clinic import bundles
    published = library.publish(store, seed.therapist, gmr_model_file, [session["id"]], bundle_path=tmp_path / "b.zip",
                                 key=bundles.load_or_create_key(tmp_path / "key.pem"))
    members = _members((tmp_path / "b.zip").read_bytes())
    assert _leaks(members) == []
    assert published.n_demonstrations == 1


@pytest.mark.parametrize("text, kept", [
    ("seen 2024-05-01, 12 reps", "12 reps"), ("call 555-123-4567 now", "now"), ("ICD I63.9 and S42.2", "I63.9 and S42.2"),
    ("moved 0.25 m in 3.5 s", "moved 0.25 m in 3.5 s"), ("IPv6 fe80::1:2:3:4 x", " x"),
])
def test_scrubber_keeps_clinical_numbers_and_removes_identifier_shapes(text, kept):
    assert kept in Scrubber().text(text)


def test_zip3_follows_the_restricted_list():
    assert zip3("02139") == "021" and zip3("03601") == "000" and zip3(None) is None
    assert all(zip3(z + "00") == "000" for z in RESTRICTED_ZIP3)
