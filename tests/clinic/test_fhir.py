"""The FHIR R5 bundle of a session validates and holds what the session recorded."""

import pytest
from fhir.resources import __fhir_version__ as FHIR_VERSION
from fhir.resources.bundle import Bundle
from fhir.resources.observation import Observation

from studio.clinic import bundles, fhir, library, records
from studio.clinic.testing import write_session_folder


def _references(value):
    if isinstance(value, dict):
        if isinstance(value.get("reference"), str):
            yield value["reference"]
        for v in value.values():
            yield from _references(v)
    elif isinstance(value, list):
        for v in value:
            yield from _references(v)


def test_the_session_bundle_is_valid_r5_and_self_contained(clinic, tmp_path, gmr_model_file):
    assert FHIR_VERSION.startswith("5.")
    store, seed = clinic
    session = records.add_session(store, seed.therapist, str(write_session_folder(tmp_path / "s", duration_s=8.0)),
                                  seed.patient_id)
    library.publish(store, seed.therapist, gmr_model_file, [session["id"]], library=store,
                    key=bundles.load_or_create_key(tmp_path / "k.pem"))
    document = fhir.session_bundle(store, seed.therapist, session["id"])
    bundle = Bundle.model_validate(document)  # pydantic validation of every resource against R5
    kinds = [e.resource.get_resource_type() for e in bundle.entry]
    for kind in ("Patient", "Practitioner", "Encounter", "Procedure", "Device", "Observation", "ActivityDefinition",
                 "Provenance"):
        assert kind in kinds
    urls = {e["fullUrl"] for e in document["entry"]}
    assert set(_references(document)) <= urls  # every reference resolves inside the bundle
    resources = {e["resource"]["resourceType"]: e["resource"] for e in document["entry"]}
    assert resources["Patient"]["identifier"][0]["value"] == "MRN-SELF"
    assert resources["ActivityDefinition"]["version"] == session["task_hash"]
    period = resources["Encounter"]["actualPeriod"]
    assert period["start"].startswith("2026-03-14T09:30:00") and period["end"].startswith("2026-03-14T09:30:08")
    observation = Observation.model_validate(resources["Observation"])
    components = {c.code.coding[0].code: c.valueQuantity for c in observation.component}
    assert components["repetitions"].value == 2 and components["repetitions"].code == "{count}"
    assert components["mean_speed_m_per_s"].code == "m/s"
    assert components["goal.reach.progress"].value == pytest.approx(1.0)
    provenance = resources["Provenance"]
    assert provenance["target"][0]["identifier"]["system"] == fhir.MODEL_SYSTEM


def test_a_session_that_used_a_model_names_it_in_provenance(clinic, tmp_path):
    store, seed = clinic
    folder = write_session_folder(tmp_path / "s", metadata_extra={"model": "library:abc123"})
    session = records.add_session(store, seed.therapist, str(folder), seed.patient_id)
    document = fhir.session_bundle(store, seed.patient_user, session["id"])  # a patient may see their own
    provenances = [e["resource"] for e in document["entry"] if e["resource"]["resourceType"] == "Provenance"]
    assert provenances[0]["entity"][0]["what"]["identifier"]["value"] == "library:abc123"
