"""The clinic store: patients, users and roles, sessions, audit, de-identified sharing, the library
of learnt interactions (thesis 8.2.6) and FHIR, on SQLite (default) or PostgreSQL 15.

Service layer (every function takes the store and an authenticated `Principal`; the CLI
`rehab-studio clinic` and the therapist dashboard stand on it):

    from studio.clinic import store, records, exports, library, fhir

    admin = store.initialise("sqlite:///clinic.db", "Clinic A", "admin", password)  # schema + first admin
    db = store.ClinicStore("sqlite:///clinic.db")          # or postgresql://USER@HOST:PORT/DB
    therapist = store.add_user(db, admin, "ann", "therapist", password)
    me = store.authenticate(db, "ann", password)          # or store.login(...) -> (principal, token);
                                                          #    store.from_token(db, token)
    p = records.add_patient(db, me, name=..., birth_date="1950-02-03", mrn=..., affected_side="left",
                            diagnosis="I63.9", consents=("library",))          # -> {"id", "code"}
    records.list_patients(db, me); records.get_patient(db, me, p["id"])
    s = records.add_session(db, me, "sessions/s1", p["id"])   # a studio.recording session folder
    records.list_sessions(db, me, patient_id=None)
    exports.export(db, me, "out.zip", deidentified=True)      # HIPAA Safe Harbor
    library.publish(db, me, "model.json", [s["id"]], bundle_path="b.zip", library=shared_db)
    library.search(db, me, task=s["task_hash"], patient_id=p["id"], k=5)
    library.import_model(db, me, entry_id_or_bundle_file, "assist.json")   # an lfd model file
    fhir.session_bundle(db, me, s["id"])                    # FHIR R5 Bundle (validated JSON dict)
    store.verify_audit(db, admin)                           # (events, problems)

Modules: `models` (schema), `migrations` (Alembic), `db` (URLs, engines), `access` (KDF, tokens,
role policy), `audit` (hash chain), `store` (transactions, users, login), `records` (patients,
consents, tasks, sessions), `session_folder` (reading studio.recording folders), `deidentify`
(Safe Harbor), `exports`, `features` (search vectors), `bundles` (signed exchange files),
`library`, `fhir`, `testing` (a throwaway PostgreSQL server and synthetic session folders).
Errors are `ClinicError` (a ValueError: the CLI prints one line, exit 2) and its subclasses
`AccessDenied` and `AuthenticationFailed`.
"""
