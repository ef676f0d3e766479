"""`rehab-studio clinic`: the clinic database, users, patients, sessions, exports, the interaction library.

    rehab-studio clinic [--db URL] [--user NAME] COMMAND ...
      init --admin NAME [--clinic NAME]        create/upgrade the schema, first admin
      user add NAME --role ROLE [--patient ID]  (admin) new user; password REHAB_STUDIO_NEW_PASSWORD or prompt
      login                                    keep a token in ~/.rehab-studio/token (mode 0600)
      patient add --name ... | patient list
      sessions [--patient ID] | sessions add FOLDER --patient ID
      export [--deidentified] -o FILE
      publish --model FILE --session ID... (-o BUNDLE | --library URL)
      search --task HASH|NAME (--patient ID | --age-band B --affected-side S --diagnosis ICD)
      import ENTRY|BUNDLE -o MODEL.json        then: rehab-studio run --mode assist --model MODEL.json
      verify-audit
      fhir SESSION [-o FILE]
      serve [--host H] [--port N]              the therapist's dashboard in the browser (login required)

--db (or REHAB_STUDIO_DB) is sqlite:///PATH (default sqlite:///rehab-studio.db) or
postgresql://USER@HOST:PORT/DB. The caller's password comes from REHAB_STUDIO_PASSWORD when set,
else a prompt; without --user the token saved by `login` is used.
"""

from __future__ import annotations

import getpass
import json
import os
from pathlib import Path

from studio.commands._output import add_json_flag, emit

PASSWORD_ENV, NEW_PASSWORD_ENV, TOKEN_ENV = "REHAB_STUDIO_PASSWORD", "REHAB_STUDIO_NEW_PASSWORD", "REHAB_STUDIO_TOKEN"


def register(subparsers) -> None:
    parser = subparsers.add_parser("clinic", help="clinic database: users, patients, sessions, audit, exports, "
                                                  "the shared library of learnt interactions, FHIR",
                                   description=__doc__.split("\n\n")[0])
    parser.add_argument("--db", help="database URL: sqlite:///PATH or postgresql://USER@HOST:PORT/DB "
                                     "(default $REHAB_STUDIO_DB, else sqlite:///rehab-studio.db)")
    parser.add_argument("--user", help="act as this user (password from $REHAB_STUDIO_PASSWORD or a prompt); "
                                       "default: the token saved by `clinic login`")
    parser.add_argument("--token-file", type=Path, default=None,
                        help="where `login` keeps the token (default ~/.rehab-studio/token)")
    commands = parser.add_subparsers(dest="clinic_command", metavar="COMMAND")
    parser.set_defaults(run=lambda args: parser.print_help() or 0)

    p = commands.add_parser("init", help="create or upgrade the schema; on a new database, the first admin")
    p.add_argument("--admin", required=True, help="user name of the first admin")
    p.add_argument("--clinic", default="Clinic", help="the clinic's name (default Clinic)")
    p.set_defaults(run=_init)

    user = commands.add_parser("user", help="manage users (admin)").add_subparsers(dest="user_command", metavar="ACTION")
    p = user.add_parser("add", help="add a user; password from $REHAB_STUDIO_NEW_PASSWORD or a prompt")
    p.add_argument("name")
    p.add_argument("--role", required=True, choices=("admin", "therapist", "patient", "researcher"))
    p.add_argument("--patient", type=int, help="for a patient user: the id of their patient record")
    add_json_flag(p)
    p.set_defaults(run=_user_add)
    p = user.add_parser("list", help="the clinic's users")
    add_json_flag(p)
    p.set_defaults(run=_user_list)

    p = commands.add_parser("login", help="log in and keep a token in a file only you can read")
    p.set_defaults(run=_login)

    patient = commands.add_parser("patient", help="patients").add_subparsers(dest="patient_command", metavar="ACTION")
    p = patient.add_parser("add", help="register a patient (identifiers are kept apart from descriptors)")
    for option in ("--name", "--birth-date", "--mrn", "--affected-side", "--diagnosis"):
        p.add_argument(option, required=True)
    for option in ("--phone", "--email", "--address", "--zip", "--city", "--state", "--notes"):
        p.add_argument(option)
    p.add_argument("--impairment", action="append", default=[], metavar="SCORE=VALUE",
                   help="an impairment score, e.g. fugl_meyer_ue=42 (repeatable)")
    p.add_argument("--identifier", action="append", default=[], metavar="KIND=VALUE",
                   help="another identifier, e.g. ssn=123-45-6789 or health_plan=HP-1 (repeatable)")
    p.add_argument("--consent", action="append", default=[], choices=("treatment", "research", "library"),
                   help="a consent the patient gave (repeatable)")
    add_json_flag(p)
    p.set_defaults(run=_patient_add)
    p = patient.add_parser("list", help="the patients you may see (an audited read)")
    add_json_flag(p)
    p.set_defaults(run=_patient_list)

    p = commands.add_parser("sessions", help="list sessions, or `sessions add FOLDER --patient ID` to index one")
    p.add_argument("action", nargs="?", choices=("list", "add"), default="list")
    p.add_argument("folder", nargs="?", help="add: the recorded session folder")
    p.add_argument("--patient", type=int, help="the patient (required for add)")
    add_json_flag(p)
    p.set_defaults(run=_sessions)

    p = commands.add_parser("export", help="export patients and sessions as one zip")
    p.add_argument("--deidentified", action="store_true", help="HIPAA Safe Harbor de-identified, for research")
    p.add_argument("-o", "--output", required=True, type=Path)
    p.add_argument("--patient", type=int, action="append", help="only this patient (repeatable)")
    add_json_flag(p)
    p.set_defaults(run=_export)

    p = commands.add_parser("publish", help="publish a learnt interaction to the library or a signed bundle")
    p.add_argument("--model", required=True, type=Path, help="the lfd model file (from `rehab-studio learn`)")
    p.add_argument("--session", type=int, action="append", required=True, help="a session it was learnt from")
    p.add_argument("-o", "--output", type=Path, help="write a signed bundle file for offline exchange")
    p.add_argument("--library", help="library database URL (the clinic network's PostgreSQL); 'local' for --db")
    p.add_argument("--key", type=Path, help="the clinic's Ed25519 key (default $REHAB_STUDIO_KEY or "
                                            "~/.rehab-studio/clinic_ed25519.pem, created if missing)")
    add_json_flag(p)
    p.set_defaults(run=_publish)

    p = commands.add_parser("search", help="the most similar library interactions for a patient and a task")
    p.add_argument("--task", required=True, help="a task content hash, or a task name")
    p.add_argument("--patient", type=int, help="the patient (descriptors and latest trajectory)")
    p.add_argument("--session", type=int, help="use this session's trajectory")
    p.add_argument("--age-band"), p.add_argument("--affected-side"), p.add_argument("--diagnosis")
    p.add_argument("--impairment", action="append", default=[], metavar="SCORE=VALUE")
    p.add_argument("-k", type=int, default=5, help="how many results (default 5)")
    p.add_argument("--library", help="library database URL (default: --db)")
    add_json_flag(p)
    p.set_defaults(run=_search)

    p = commands.add_parser("import", help="make a library entry's model usable: write an lfd model file")
    p.add_argument("source", help="a library entry id (or its first 8+ characters), or a bundle file")
    p.add_argument("-o", "--output", required=True, type=Path, help="model file to write")
    p.add_argument("--library", help="library database URL (default: --db)")
    p.add_argument("--trust", action="append", metavar="FINGERPRINT",
                   help="accept only bundles signed by these keys (repeatable; ed25519:...)")
    add_json_flag(p)
    p.set_defaults(run=_import)

    p = commands.add_parser("verify-audit", help="check the audit hash chain; names any changed, deleted or "
                                                 "reordered event")
    add_json_flag(p)
    p.set_defaults(run=_verify_audit)

    p = commands.add_parser("fhir", help="a FHIR R5 bundle (JSON) for one session")
    p.add_argument("session", type=int, metavar="SESSION")
    p.add_argument("-o", "--output", type=Path, help="file to write (default: print)")
    p.set_defaults(run=_fhir)

    from studio.commands import _clinic_serve

    _clinic_serve.register(commands)


def _password(prompt: str, env: str, confirm: bool = False) -> str:
    value = os.environ.get(env)
    if value is not None:
        return value
    value = getpass.getpass(prompt)
    if confirm and getpass.getpass("again: ") != value:
        raise ValueError("password: the two entries differ")
    return value


def _store(args):
    from studio.clinic.store import ClinicStore

    return ClinicStore(args.db)


def _token_file(args) -> Path:
    return args.token_file or Path.home() / ".rehab-studio" / "token"


def _principal(args, store):
    from studio.clinic import store as clinic

    if args.user:
        return clinic.authenticate(store, args.user, _password(f"password for {args.user}: ", PASSWORD_ENV))
    token = os.environ.get(TOKEN_ENV)
    if not token:
        path = _token_file(args)
        try:
            saved = json.loads(path.read_text(encoding="utf-8"))
        except (FileNotFoundError, json.JSONDecodeError):
            raise ValueError("--user: name a user, or run `rehab-studio clinic --user NAME login` first") from None
        if saved.get("db") != store.url:
            raise ValueError(f"--user: the saved token ({path}) is for {saved.get('db')}, not {store.url}")
        token = saved["token"]
    return clinic.from_token(store, token)


def _pairs(items: list[str], option: str, numbers: bool) -> dict:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{option}: {item!r} must be NAME=VALUE")
        if numbers:
            try:
                value = float(value)
            except ValueError:
                raise ValueError(f"{option}: {key}: {value!r} must be a number") from None
        out[key] = value
    return out


def _library(args, store):
    from studio.clinic.store import ClinicStore

    if not args.library or args.library == "local":
        return store
    return ClinicStore(args.library)


def _init(args) -> int:
    from studio.clinic import store

    password = _password(f"password for {args.admin}: ", PASSWORD_ENV, confirm=True)
    admin = store.initialise(args.db, args.clinic, args.admin, password)
    print(f"clinic database ready ({store.ClinicStore(args.db).url}); admin {admin.username} of {args.clinic}")
    return 0


def _user_add(args) -> int:
    from studio.clinic import store as clinic

    with _store(args) as store:
        caller = _principal(args, store)
        password = _password(f"password for new user {args.name}: ", NEW_PASSWORD_ENV, confirm=True)
        user = clinic.add_user(store, caller, args.name, args.role, password, args.patient)
    emit(args, {"id": user.user_id, "username": user.username, "role": user.role},
         lambda d: f"added {d['role']} {d['username']} (user {d['id']})")
    return 0


def _user_list(args) -> int:
    from studio.clinic import store as clinic

    with _store(args) as store:
        users = clinic.list_users(store, _principal(args, store))
    emit(args, users, lambda rows: "\n".join(f"{u['id']:>4}  {u['role']:<10}  {u['username']}" for u in rows))
    return 0


def _login(args) -> int:
    from studio.clinic import store as clinic

    if not args.user:
        raise ValueError("--user: login needs the user name (clinic --user NAME login)")
    with _store(args) as store:
        principal, token = clinic.login(store, args.user, _password(f"password for {args.user}: ", PASSWORD_ENV))
        url = store.url
    path = _token_file(args)
    path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as stream:
        json.dump({"db": url, "user": principal.username, "token": token}, stream)
    os.chmod(path, 0o600)
    print(f"logged in as {principal.username} ({principal.role}); token in {path} (valid 12 h)")
    return 0


def _patient_add(args) -> int:
    from studio.clinic import records

    with _store(args) as store:
        result = records.add_patient(
            store, _principal(args, store), name=args.name, birth_date=args.birth_date, mrn=args.mrn,
            affected_side=args.affected_side, diagnosis=args.diagnosis, phone=args.phone, email=args.email,
            address=args.address, zip=args.zip, city=args.city, state=args.state, notes=args.notes,
            impairment=_pairs(args.impairment, "--impairment", True),
            extra=_pairs(args.identifier, "--identifier", False), consents=tuple(args.consent))
    emit(args, result, lambda d: f"added patient {d['id']} ({d['code']})")
    return 0


def _patient_list(args) -> int:
    from studio.clinic import records

    with _store(args) as store:
        patients = records.list_patients(store, _principal(args, store))
    emit(args, patients, lambda rows: "\n".join(
        f"{p['id']:>4}  {p['code']}  {p['name']}  born {p['birth_date']}  MRN {p['mrn']}  "
        f"{p['affected_side']}  {p['diagnosis_code']}" for p in rows) or "no patients")
    return 0


def _sessions(args) -> int:
    from studio.clinic import records

    with _store(args) as store:
        caller = _principal(args, store)
        if args.action == "add":
            if not args.folder or args.patient is None:
                raise ValueError("sessions add: needs FOLDER and --patient ID")
            result = records.add_session(store, caller, args.folder, args.patient)
            emit(args, result, lambda d: f"indexed session {d['id']}: task {d['task']} v{d['task_version']}")
            return 0
        sessions = records.list_sessions(store, caller, args.patient)
    emit(args, sessions, lambda rows: "\n".join(
        f"{s['id']:>4}  patient {s['patient_id']}  {s['started_at'][:16]}  {s['mode']:<10}  {s['task']} "
        f"v{s['task_version']}  {s['duration_s']:.1f} s" for s in rows) or "no sessions")
    return 0


def _export(args) -> int:
    from studio.clinic import exports

    with _store(args) as store:
        result = exports.export(store, _principal(args, store), args.output, deidentified=args.deidentified,
                                patient_ids=args.patient)
    emit(args, result, lambda d: f"wrote {d['file']}: {d['patients']} patients, {d['sessions']} sessions"
                                 f"{' (de-identified, HIPAA Safe Harbor)' if d['deidentified'] else ''}")
    return 0


def _publish(args) -> int:
    from studio.clinic import bundles, library

    with _store(args) as store:
        caller = _principal(args, store)
        target = _library(args, store) if args.library else None
        result = library.publish(store, caller, args.model, args.session, bundle_path=args.output, library=target,
                                 key=bundles.load_or_create_key(args.key))
    data = {"entry": result.entry_id, "model_id": result.model_id, "bundle": result.bundle_path,
            "library": result.library, "demonstrations": result.n_demonstrations}
    emit(args, data, lambda d: f"published entry {d['entry'][:16]} (model {d['model_id']}, {d['demonstrations']} "
                               f"demonstrations) to " + " and ".join(x for x in (d["bundle"], d["library"]) if x))
    return 0


def _search(args) -> int:
    from studio.clinic import library

    descriptors = None
    if args.patient is None:
        if not (args.age_band and args.affected_side and args.diagnosis):
            raise ValueError("search: give --patient ID, or --age-band, --affected-side and --diagnosis")
        descriptors = {"age_band": args.age_band, "affected_side": args.affected_side,
                       "diagnosis_code": args.diagnosis, "impairment": _pairs(args.impairment, "--impairment", True)}
    with _store(args) as store:
        results = library.search(store, _principal(args, store), task=args.task, patient_id=args.patient,
                                 descriptors=descriptors, session_id=args.session, k=args.k,
                                 library=_library(args, store))
    emit(args, results, lambda rows: "\n".join(
        f"{r['entry'][:16]}  distance {r['distance']:.3f}  {r['task']}  {r['kind']}  "
        f"{r['descriptors']['age_band']} {r['descriptors']['affected_side']} {r['descriptors']['diagnosis_code']}"
        for r in rows) or "no similar interactions in the library")
    return 0


def _import(args) -> int:
    from studio.clinic import library

    with _store(args) as store:
        result = library.import_model(store, _principal(args, store), args.source, args.output,
                                      library=_library(args, store), trusted=set(args.trust) if args.trust else None)
    emit(args, result, lambda d: f"wrote {d['file']}: {d['kind']} model for {d['task']} from entry "
                                 f"{d['entry'][:16]}; use: rehab-studio run --mode assist --model {d['file']}")
    return 0


def _verify_audit(args) -> int:
    from studio.clinic import store as clinic

    with _store(args) as store:
        n, problems = clinic.verify_audit(store, _principal(args, store))
    data = {"events": n, "ok": not problems, "problems": [{"seq": p.seq, "kind": p.kind, "message": p.message}
                                                          for p in problems]}
    emit(args, data, lambda d: f"audit chain intact: {d['events']} events" if d["ok"] else
         "audit chain BROKEN:\n" + "\n".join(f"  {p['message']}" for p in d["problems"]))
    return 0 if not problems else 1


def _fhir(args) -> int:
    from studio.clinic import fhir

    with _store(args) as store:
        bundle = fhir.session_bundle(store, _principal(args, store), args.session)
    text = json.dumps(bundle, indent=2)
    if args.output:
        args.output.write_text(text + "\n", encoding="utf-8")
        print(f"wrote {args.output}: FHIR R5 bundle with {len(bundle['entry'])} resources")
    else:
        print(text)
    return 0
