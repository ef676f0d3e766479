"""The interaction library: signed bundles, publish, search (checked against brute force), import."""

import io
import json
import zipfile

import numpy as np
import pytest
from sklearn.neighbors import NearestNeighbors

import lfd
from studio.clinic import bundles, features, library, records
from studio.clinic.errors import ClinicError
from studio.clinic.models import LearntModel
from studio.clinic.store import ClinicStore
from studio.clinic.testing import write_session_folder


@pytest.fixture
def key(tmp_path):
    return bundles.load_or_create_key(tmp_path / "clinic.pem")


def test_the_key_file_is_private_and_reused(tmp_path):
    path = tmp_path / "k" / "clinic.pem"
    first = bundles.load_or_create_key(path)
    assert path.stat().st_mode & 0o777 == 0o600
    assert bundles.load_or_create_key(path).private_bytes_raw() == first.private_bytes_raw()


def _rezip(data: bytes, change) -> bytes:
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        members = {n: archive.read(n) for n in archive.namelist()}
    change(members)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as archive:
        for name, value in members.items():
            archive.writestr(name, value)
    return out.getvalue()


def test_a_bundle_round_trips_and_any_tampering_is_refused(key):
    built = bundles.build({"task": {"hash": "h", "name": "t"}, "x": 1}, {"demonstrations/0.npz": b"\x93NUMPY"}, key)
    read = bundles.read(built.data)
    assert read.entry_id == built.entry_id and read.payload == built.payload and read.origin == built.origin

    def payload(m):
        m["payload.json"] = m["payload.json"].replace(b'"x":1', b'"x":2')

    def manifest(m):
        m["manifest.json"] = m["manifest.json"].replace(b'"schema":1', b'"schema":1 ')

    def extra(m):
        m["demonstrations/1.npz"] = b"evil"

    def demo(m):
        m["demonstrations/0.npz"] = b"\x93NUMPz"

    cases = [(payload, "payload.json was changed"), (manifest, "bad signature"), (extra, "not what was signed"),
             (demo, "demonstrations/0.npz was changed")]
    for change, rule in cases:
        with pytest.raises(ClinicError, match=rule):
            bundles.read(_rezip(built.data, change))
    with pytest.raises(ClinicError, match="not a bundle file"):
        bundles.read(b"PK\x03\x04 not really")
    head = bundles.head(built)  # the signed part without demonstration files, as the library keeps it
    assert bundles.read(head, partial=True).payload == built.payload
    with pytest.raises(ClinicError, match="demonstrations/0.npz is not what was signed"):
        bundles.read(head)
    with pytest.raises(ClinicError, match="payload.json was changed"):
        bundles.read(_rezip(head, payload), partial=True)
    with pytest.raises(ClinicError, match="not among the trusted"):
        bundles.read(built.data, trusted={"ed25519:" + "0" * 32})
    assert bundles.read(built.data, trusted={built.origin}).entry_id == built.entry_id


def test_a_bundle_from_a_newer_schema_is_refused(key, monkeypatch):
    monkeypatch.setattr(bundles, "SCHEMA", 2)
    newer = bundles.build({"task": {}}, {}, key)  # signed correctly, by a newer release
    monkeypatch.setattr(bundles, "SCHEMA", 1)
    with pytest.raises(ClinicError, match="schema 2 is newer than this software reads"):
        bundles.read(newer.data)


def _session(store, clinic_seed, tmp_path, name, **kwargs):
    folder = write_session_folder(tmp_path / name, **kwargs)
    return records.add_session(store, clinic_seed.therapist, str(folder), clinic_seed.patient_id)


def test_publish_needs_consent_and_sessions_of_one_patient(clinic, tmp_path, gmr_model_file, key):
    store, seed = clinic
    other = records.add_session(store, seed.therapist, str(write_session_folder(tmp_path / "o")), seed.other_patient_id)
    with pytest.raises(ClinicError, match="has not consented to sharing"):
        library.publish(store, seed.therapist, gmr_model_file, [other["id"]], bundle_path=tmp_path / "b.zip", key=key)
    own = _session(store, seed, tmp_path, "s")
    with pytest.raises(ClinicError, match="one patient and one task"):
        library.publish(store, seed.therapist, gmr_model_file, [own["id"], other["id"]], library=store, key=key)
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"format": "rehab-studio.lfd-model", "version": 2, "kind": "gmr"}))
    with pytest.raises(ClinicError, match="--model: mixture: is missing"):
        library.publish(store, seed.therapist, broken, [own["id"]], library=store, key=key)
    assert not (tmp_path / "b.zip").exists()
    with store.unit("count") as session:
        assert session.query(LearntModel).count() == 0


def test_publish_records_provenance_and_import_gives_a_usable_model(clinic, tmp_path, gmr_model_file, key):
    store, seed = clinic
    session = _session(store, seed, tmp_path, "s")
    published = library.publish(store, seed.therapist, gmr_model_file, [session["id"]], bundle_path=tmp_path / "b.zip",
                                library=store, key=key)
    with store.unit("look") as db:
        model = db.get(LearntModel, published.model_id)
        assert [d.session_id for d in model.demonstrations] == [session["id"]]
        assert model.task_id is not None and model.parameters["n_components"] == 3
        assert model.origin == published.entry_id
    result = library.import_model(store, seed.therapist, published.entry_id[:12], tmp_path / "imported.json")
    original, imported = lfd.load_model(gmr_model_file), lfd.load_model(tmp_path / "imported.json")
    x = np.linspace(0, 0.3, 7)[:, None]
    np.testing.assert_allclose(imported.gmr().predict(x)[0], original.gmr().predict(x)[0])
    assert imported.mapping == original.mapping and result["entry"] == published.entry_id
    assert imported.training["library_entry"] == published.entry_id
    assert "demonstrations" not in imported.training  # the patient's file paths stayed home
    assert imported.training["task_hash"] == original.training["task_hash"]  # run --mode assist checks it
    with bundles.zipfile.ZipFile(tmp_path / "b.zip") as archive:
        payload = json.loads(archive.read("payload.json"))
    signals = library.demonstration_signals(bundles.read_file(tmp_path / "b.zip"), 0)
    assert signals["patient.position.time_s"][0] == 0.0 and payload["descriptors"]["affected_side"] == "right"


def test_import_of_a_bundle_file_adds_it_to_the_clinics_library(clinic, tmp_path, gmr_model_file, key):
    store, seed = clinic
    session = _session(store, seed, tmp_path, "s")
    library.publish(store, seed.therapist, gmr_model_file, [session["id"]], bundle_path=tmp_path / "b.zip", key=key)
    assert library.search(store, seed.therapist, task=session["task_hash"], patient_id=seed.patient_id) == []
    library.import_model(store, seed.therapist, str(tmp_path / "b.zip"), tmp_path / "m.json")
    found = library.search(store, seed.therapist, task=session["task_hash"], patient_id=seed.patient_id)
    assert len(found) == 1 and found[0]["distance"] == pytest.approx(0.0, abs=1e-6)
    tampered = tmp_path / "t.zip"
    tampered.write_bytes(_rezip((tmp_path / "b.zip").read_bytes(),
                                lambda m: m.update({"payload.json": m["payload.json"].replace(b"right", b"left_")})))
    with pytest.raises(ClinicError, match="payload.json was changed after signing"):
        library.import_model(store, seed.therapist, str(tampered), tmp_path / "m2.json")
    assert not (tmp_path / "m2.json").exists()


def _descriptors(age, side, code, fm):
    return {"age_band": age, "affected_side": side, "diagnosis_code": code, "impairment": {"fugl_meyer_ue": fm}}


def _entry_payload(descriptors, trajectory, task_name="Reach to shelf"):
    return {"task": {"hash": "h-" + task_name, "name": task_name, "version": 1, "document": {}},
            "model": {"kind": "gmr"}, "descriptors": descriptors,
            "demonstrations": [{"file": "d.npz", "trajectory": trajectory.tolist()}]}


def test_search_ranks_like_brute_force_over_descriptors_and_trajectories(clinic, key):
    store, seed = clinic
    rng = np.random.default_rng(11)
    sides, codes, ages = ["left", "right"], ["I63.9", "I61.0", "S42.2"], ["50-59", "60-69", "70-79"]
    vectors = {}
    for i in range(60):
        d = _descriptors(ages[i % 3], sides[i % 2], codes[i % 3], float(rng.integers(10, 60)))
        trajectory = rng.normal(0, 0.1, features.TRAJECTORY_DIM).astype(np.float32)
        bundle = bundles.build(_entry_payload(d, trajectory, "Reach to shelf" if i % 4 else "Paint wall"), {}, key)
        library.add_to_library(store, bundle)
        if i % 4:
            vectors[bundle.entry_id] = np.concatenate([features.descriptor_features(d), trajectory])
    query_desc = _descriptors("60-69", "right", "I63.9", 30)
    query_traj = rng.normal(0, 0.1, features.TRAJECTORY_DIM).astype(np.float32)
    query = np.concatenate([features.descriptor_features(query_desc), query_traj])
    ids = list(vectors)
    reference = NearestNeighbors(n_neighbors=5).fit(np.array([vectors[e] for e in ids]))
    distances, found = reference.kneighbors(query[None, :])
    index = library.index_for(store)
    with store.unit("refresh") as session:
        index.refresh(session)
    got = index.query("Reach to shelf", query, 5)
    assert [e for e, _, _ in got] == [ids[i] for i in found[0]]  # the same as scikit-learn's exact k-NN
    np.testing.assert_allclose([d for _, d, _ in got], distances[0], rtol=1e-4)
    by_descriptors = library.search(store, seed.researcher, task="Reach to shelf", descriptors=query_desc, k=3)
    assert all(r["task"] == "Reach to shelf" and r["trajectory_distance"] is None for r in by_descriptors)
    best = min(np.linalg.norm(v[:features.DESCRIPTOR_DIM] - query[:features.DESCRIPTOR_DIM]) for v in vectors.values())
    assert by_descriptors[0]["descriptor_distance"] == pytest.approx(best, abs=1e-6)
    assert [r["distance"] for r in by_descriptors] == sorted(r["distance"] for r in by_descriptors)


def test_a_similar_patient_and_trajectory_ranks_first(clinic, tmp_path, gmr_model_file, key):
    store, seed = clinic
    near = _session(store, seed, tmp_path, "near", amplitude_m=0.2, seed=1)
    library.publish(store, seed.therapist, gmr_model_file, [near["id"]], library=store, key=key)
    for i, (amplitude, side) in enumerate([(0.05, "left"), (0.4, "right"), (0.2, "left")]):
        d = _descriptors("30-39", side, "S42.2", 60)
        t = np.linspace(0, 10, 1001)
        x = amplitude * (0.5 - 0.5 * np.cos(2 * np.pi * t / 5))
        traj = features.trajectory_features(t, np.column_stack([x, 0 * x, 0 * x]))
        library.add_to_library(store, bundles.build(_entry_payload(d, traj), {}, key))
    query = _session(store, seed, tmp_path, "query", amplitude_m=0.2, seed=2)
    found = library.search(store, seed.therapist, task=query["task_hash"], patient_id=seed.patient_id,
                           session_id=query["id"], k=4)
    assert len(found) == 4
    assert found[0]["descriptors"]["affected_side"] == "right" and found[0]["same_task_version"]
    assert found[0]["trajectory_distance"] < 0.05


def test_a_separate_library_database(clinic, tmp_path, gmr_model_file, key, engine_name, request):
    store, seed = clinic
    if engine_name == "sqlite":
        url = f"sqlite:///{tmp_path / 'library.db'}"
    else:
        url = request.getfixturevalue("postgres").create_database(f"library_{tmp_path.name[-20:]}".replace("-", "_"))
    from studio.clinic import db
    engine = db.create_clinic_engine(url)
    db.upgrade(engine)
    engine.dispose()
    shared = ClinicStore(url)
    session = _session(store, seed, tmp_path, "s")
    published = library.publish(store, seed.therapist, gmr_model_file, [session["id"]], library=shared, key=key)
    assert library.search(store, seed.therapist, task=session["task_hash"], patient_id=seed.patient_id) == []
    found = library.search(store, seed.therapist, task=session["task_hash"], patient_id=seed.patient_id, library=shared)
    assert [r["entry"] for r in found] == [published.entry_id]
    library.import_model(store, seed.therapist, published.entry_id, tmp_path / "m.json", library=shared)
    assert lfd.load_model(tmp_path / "m.json").kind == "gmr"
    shared.close()
