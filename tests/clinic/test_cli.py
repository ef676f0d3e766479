"""`rehab-studio clinic ...` end to end on SQLite, as a script would drive it (no prompts)."""

import json
import os
import sqlite3
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import lfd
from studio.cli import main
from studio.clinic.testing import write_session_folder

PASSWORD = "admin passphrase"


@pytest.fixture
def cli(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("REHAB_STUDIO_PASSWORD", PASSWORD)
    monkeypatch.setenv("REHAB_STUDIO_NEW_PASSWORD", PASSWORD)
    monkeypatch.delenv("REHAB_STUDIO_DB", raising=False)
    db = f"sqlite:///{tmp_path / 'clinic.db'}"

    def run(*args, user="admin"):
        head = ["clinic", "--db", db] + (["--user", user] if user else [])
        code = main(head + [str(a) for a in args])
        out, err = capsys.readouterr()
        return code, out, err

    assert run("init", "--admin", "admin", "--clinic", "Clinic A", user=None)[0] == 0
    return run


def test_a_clinic_day_from_the_command_line(cli, tmp_path, gmr_model_file):
    assert cli("user", "add", "thera", "--role", "therapist")[0] == 0
    code, out, _ = cli("patient", "add", "--name", "Ann Example", "--birth-date", "1958-02-01", "--mrn", "MRN-7",
                       "--phone", "555-201-3344", "--email", "ann@example.org", "--address", "5 Oak Road", "--zip",
                       "02139", "--affected-side", "left", "--diagnosis", "I63.9", "--consent", "library",
                       "--impairment", "fugl_meyer_ue=40", "--json", user="thera")
    assert code == 0 and json.loads(out)["id"] == 1
    code, _, err = cli("patient", "add", "--name", "Ann Example", "--birth-date", "1958-02-01", "--mrn", "MRN-7",
                       "--affected-side", "left", "--diagnosis", "I63.9", user="thera")
    assert code == 2 and "--mrn" in err and "duplicate patient" in err and len(err.strip().splitlines()) == 1
    folder = write_session_folder(tmp_path / "session-1")
    code, out, _ = cli("sessions", "add", folder, "--patient", "1", "--json", user="thera")
    session = json.loads(out)
    assert code == 0 and session["task_version"] == 1
    code, out, _ = cli("sessions", "--json", user="thera")
    assert [s["id"] for s in json.loads(out)] == [session["id"]]
    code, out, _ = cli("patient", "list", user="thera")
    assert "Ann Example" in out and "MRN-7" in out
    assert cli("export", "--deidentified", "-o", tmp_path / "research.zip", user="thera")[0] == 0
    import zipfile
    with zipfile.ZipFile(tmp_path / "research.zip") as archive:
        text = b"".join(archive.read(n) for n in archive.namelist())
    assert b"Ann" not in text and b"MRN-7" not in text and b"Oak" not in text
    code, out, _ = cli("publish", "--model", gmr_model_file, "--session", session["id"], "-o", tmp_path / "b.zip",
                       "--library", "local", "--json", user="thera")
    entry = json.loads(out)["entry"]
    assert code == 0 and (tmp_path / "home" / ".rehab-studio" / "clinic_ed25519.pem").exists()
    code, out, _ = cli("search", "--task", session["task_hash"], "--patient", "1", "--json", user="thera")
    assert code == 0 and json.loads(out)[0]["entry"] == entry
    code, out, _ = cli("import", entry[:10], "-o", tmp_path / "assist.json", user="thera")
    assert code == 0 and "--mode assist --model" in out
    assert lfd.load_model(tmp_path / "assist.json").kind == "gmr"
    code, out, _ = cli("fhir", session["id"], "-o", tmp_path / "s.fhir.json", user="thera")
    assert code == 0 and json.loads((tmp_path / "s.fhir.json").read_text())["resourceType"] == "Bundle"
    code, out, _ = cli("verify-audit")
    assert code == 0 and "intact" in out


def test_forbidden_and_broken_input_exit_2_with_one_line(cli, tmp_path):
    cli("user", "add", "res", "--role", "researcher")
    for args, needle in ((("patient", "list"), "role researcher"),
                         (("user", "add", "x", "--role", "admin"), "user.manage"),
                         (("export", "-o", tmp_path / "x.zip"), "export.identified")):
        code, _, err = cli(*args, user="res")
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("patient", "list", user=None)
    assert code == 2 and "clinic --user NAME login" in err
    code, _, err = cli("init", "--admin", "second-admin", user=None)
    assert code == 2 and "already has users" in err
    code, _, err = cli("import", tmp_path / "missing.zip", "-o", tmp_path / "m.json")
    assert code == 2 and "neither a bundle file nor a library entry" in err
    (tmp_path / "bad.zip").write_bytes(b"not a zip at all")
    code, _, err = cli("import", tmp_path / "bad.zip", "-o", tmp_path / "m.json")
    assert code == 2 and "not a bundle file" in err
    code, _, err = cli("sessions", "add", tmp_path / "nowhere", "--patient", "1")
    assert code == 2 and "does not exist" in err


def test_login_keeps_a_private_token_that_later_commands_use(cli, tmp_path):
    code, out, _ = cli("login")
    token_file = tmp_path / "home" / ".rehab-studio" / "token"
    assert code == 0 and stat.S_IMODE(token_file.stat().st_mode) == 0o600
    code, out, _ = cli("user", "list", "--json", user=None)
    assert code == 0 and json.loads(out)[0]["username"] == "admin"


def test_verify_audit_names_a_changed_row_and_exits_1(cli, tmp_path):
    cli("user", "add", "thera", "--role", "therapist")
    with sqlite3.connect(tmp_path / "clinic.db") as db:
        db.execute("UPDATE audit_events SET action = 'nothing' WHERE seq = 2")
    code, out, _ = cli("verify-audit")
    assert code == 1 and "event 2 changed" in out


def test_the_console_command_runs_without_a_terminal(tmp_path):
    """A real process: the password from the environment, no prompt, init then a failed login."""
    env = {**os.environ, "REHAB_STUDIO_PASSWORD": PASSWORD, "HOME": str(tmp_path)}
    db = f"sqlite:///{tmp_path / 'c.db'}"
    cwd = Path(__file__).resolve().parents[2]
    run = [sys.executable, "-m", "studio", "clinic", "--db", db]
    done = subprocess.run(run + ["init", "--admin", "root-admin"], env=env, cwd=cwd, capture_output=True, text=True,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    done = subprocess.run(run + ["--user", "root-admin", "verify-audit"], env={**env, "REHAB_STUDIO_PASSWORD": "wrong"},
                          cwd=cwd, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and "wrong user name or password" in done.stderr
