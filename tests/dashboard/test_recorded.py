"""Progress, session reports and the FCE report from real recordings: short simulated-time runs of
the templates by the session runtime with its virtual patient (the bar lift, which completes in a
few seconds; crate lifts at 5 kg, twice, and at 20 kg, which this patient, 120 N at most, cannot
lift). Checked against properties that must hold and against scipy for the CV."""
import csv
import io
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import scipy.stats

from tasks import templates
from tasks.document import Task

import studio.session as session_api
from studio.dashboard import fce, reports
from studio.dashboard import progress as pg
from studio.session.runtime import run_recorded

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("dashboard-recorded")]
CRATE_RUNS = (("stage_2", 0, 13.5), ("stage_2", 1, 13.5), ("stage_6", 0, 6.0))  # level, seed, seconds


def _run(task, folder, seconds, seed=0, mode="practice"):
    session = session_api.build(task, mode=mode, seed=seed)
    run_recorded(session, folder, seconds, {"mode": mode, "seed": seed})
    session.close()
    return folder


def _crate(level: str) -> Task:
    data = templates.make("crate_lift").to_json()
    data["difficulty"]["active"] = level
    data["goals"][0]["repetitions"] = 1  # one lift a session: a stage is the sessions at one load
    return Task.from_json(data)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("recorded")
    bar = _run(templates.make("bar_lift"), root / "bar", 6.0)
    crates = [_run(_crate(level), root / f"crate-{level}-{seed}", seconds, seed)
              for level, seed, seconds in CRATE_RUNS]
    helped = _run(_crate("stage_2"), root / "crate-demonstrated", 2.0, mode="demonstrate")
    return bar, crates, helped


def test_a_session_that_completes_shows_completion_rising_and_consistent_metrics(recorded):
    bar = recorded[0]
    m = pg.session_metrics(bar)
    assert m.completed and m.goal_completion == 1.0
    assert 0 < m.completion_time_s < m.duration_s
    from studio.recording import open_session

    t, p = pg.progress_curve(open_session(bar))
    assert p[0] == 0.0 and p[-1] == 1.0 and np.all(np.diff(p) >= -1e-9)  # completion only rises
    assert m.peak_force_n >= m.mean_force_n > 0
    assert m.movements and all(mv.sparc < 0 and mv.path_length_ratio >= 1 - 1e-9 for mv in m.movements)
    assert all(mv.movement_time_s <= mv.end_s - mv.start_s + 0.011 for mv in m.movements)
    assert all(0 < mv.peak_force_n <= m.peak_force_n for mv in m.movements)
    assert m.range_of_motion_m > 0.05  # the bar's end rises by a hand's reach
    assert m.assistance_share == 0.0 and m.assistance_setting == 0.0  # practice: nobody helps
    assert m.status == "completed" and m.mode == "practice" and m.task == "Cooperative bar lift"


def test_lifting_a_crate_takes_at_least_its_weight(recorded):
    crates = recorded[1]
    trial = reports.lift_trial(crates[0])
    assert trial.load_kg == 5.0 and trial.lifts_completed == 1 == trial.lifts_required
    assert trial.lift_peak_force_n >= 0.95 * 5.0 * 9.81
    assert trial.lift_range_m == (0.0, 0.75)  # the PILE template: floor to a 75 cm table
    heavy = reports.lift_trial(crates[2])
    assert heavy.load_kg == 20.0 and heavy.lifts_completed == 0


def test_fce_progression_consistency_and_demand_level_from_the_recordings(recorded, tmp_path):
    crates = recorded[1]
    a = reports.fce_assessment(crates, sex="male", body_mass_kg=80.0, age_years=40.0)
    light, heavy = a.stages
    assert (light.load_kg, len(light.trials), light.lifts_completed, light.completed) == (5.0, 2, 2, True)
    assert (heavy.load_kg, heavy.lifts_completed, heavy.completed) == (20.0, 0, False)
    assert a.pile.heaviest_safe_lift_kg == 5.0
    assert a.pile.endpoint == "psychophysical" and a.pile.endpoint_stage == 1
    assert a.pile.demand_level == fce.physical_demand_level(5.0) == "light"
    peaks = [t.lift_peak_force_n for t in light.trials]
    assert light.consistency.cv_percent == pytest.approx(100 * scipy.stats.variation(peaks, ddof=1))
    assert light.consistency.flagged == (light.consistency.cv_percent > 15.0) == a.consistency_flagged
    # a light patient: the same 5 kg stage is past the safety endpoint (55 % of 8 kg = 4.4 kg)
    assert reports.fce_assessment(crates, "female", 8.0, 40.0).pile.endpoint == "safety"
    files = reports.fce_report(a, tmp_path / "fce")
    page = files.html.read_text()
    assert "light" in page and "psychophysical" in page and _self_contained(page)
    rows = list(csv.DictReader(io.StringIO(files.csv.read_text())))
    assert [float(r["load_kg"]) for r in rows] == [5.0, 20.0] and rows[0]["completed"] == "True"
    assert json.loads(files.extra[0].read_text())["pile"]["demand_level"] == "light"
    _private(files)
    assert _self_contained(reports.fce_report_html(a))
    # a session where the therapist helped is not the patient's capacity: left out, by name
    helped = recorded[2]
    with_help = reports.fce_assessment([*crates, helped], sex="male", body_mass_kg=80.0, age_years=40.0)
    assert with_help.rows() == a.rows() and [f for f, _ in with_help.excluded] == [str(helped)]
    assert "Left out" in reports.fce_report_html(with_help)
    with pytest.raises(reports.FceError, match="every crate-lift session was assisted"):
        reports.fce_assessment([helped], "male", 80.0, 40.0)
    with pytest.raises(reports.FceError, match="sex: must be one of female, male"):
        reports.fce_assessment(crates, "", 80.0, 40.0)
    with pytest.raises(reports.FceError, match="crate_transfer"):
        reports.fce_assessment([recorded[0]], "male", 80.0, 40.0)


def _self_contained(page: str) -> bool:
    """No asset from anywhere else: every image inline, no link, script or remote URL."""
    return (not re.search(r"(src|href)\s*=\s*['\"](?!data:)", page, re.I) and "<link" not in page
            and "<script" not in page and "http://" not in page and "https://" not in page)


def _private(files):
    assert os.stat(files.folder).st_mode & 0o777 == 0o700
    for path in files.folder.iterdir():
        assert os.stat(path).st_mode & 0o777 == 0o600, path


def test_session_report_html_csv_and_pdf(recorded, tmp_path):
    bar = recorded[0]
    m = pg.session_metrics(bar)
    files = reports.session_report(m, tmp_path / "report")
    page = files.html.read_text()
    assert _self_contained(page) and page.count("data:image/png;base64,") == 4
    row, = csv.DictReader(io.StringIO(files.csv.read_text()))
    assert float(row["sparc"]) == pytest.approx(m.sparc) and float(row["peak_force_n"]) == pytest.approx(m.peak_force_n)
    moves = list(csv.DictReader(io.StringIO(files.extra[0].read_text())))
    assert len(moves) == len(m.movements)
    pdf = files.pdf.read_bytes()
    assert pdf.startswith(b"%PDF") and len(re.findall(rb"/Type\s*/Page\b", pdf)) == 1 + 4  # table + figures
    _private(files)
    # figures are drawn outside pyplot's global state: pages drawn in threads at once are the same
    from concurrent.futures import ThreadPoolExecutor

    alone = reports.session_report_html(m)
    with ThreadPoolExecutor(2) as pool:
        together = list(pool.map(reports.session_report_html, [m, bar]))
    assert alone.startswith("<!doctype html>") and together == [alone, alone]


def test_progress_across_sessions_from_the_clinic_index(recorded, tmp_path):
    from argon2 import PasswordHasher

    from studio.clinic import access, records, store
    from studio.clinic.models import AuditEvent
    from sqlalchemy import select

    access._hasher = PasswordHasher(time_cost=1, memory_cost=64, parallelism=1)
    url = f"sqlite:///{tmp_path / 'clinic.db'}"
    admin = store.initialise(url, "Clinic A", "admin", "correct horse battery")
    db = store.ClinicStore(url)
    therapist = store.add_user(db, admin, "ann", "therapist", "correct horse battery")
    patient = records.add_patient(db, therapist, name="Pat Self", birth_date="1960-05-06", mrn="MRN-1",
                                  affected_side="right", diagnosis="I63.9")
    bar, crates, _ = recorded
    for folder in [bar, *crates]:
        records.add_session(db, therapist, str(folder), patient["id"])
    table = pg.patient_progress(db, therapist, patient["id"])
    groups = table.groups()
    crate_key = (str(patient["id"]), "Crate lift (PILE-like)")
    assert set(groups) == {(str(patient["id"]), "Cooperative bar lift"), crate_key}
    assert table.series(*crate_key, "goal_completion") == [1.0, 1.0, 0.0]
    trend = table.trends()[crate_key]["goal_completion"]
    assert trend.slope_per_session == pytest.approx(-0.5) and trend.improving is False
    with db.unit("check") as s:
        assert s.scalars(select(AuditEvent.action).where(AuditEvent.actor == "ann")).all()[-1] == "session.read"
    files = reports.progress_report(table, tmp_path / "progress", pdf=False)
    assert files.pdf is None and _self_contained(files.html.read_text())
    assert reports.progress_report_html(table).count("data:image/png;base64,") == 2  # one figure a (patient, task)
    assert len(list(csv.DictReader(io.StringIO(files.csv.read_text())))) == 4
    _private(files)


def test_the_report_command(recorded, tmp_path):
    bar, crates, _ = recorded

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "studio", "report", *map(str, args)], capture_output=True,
                              text=True, timeout=300)

    done = cli(bar, crates[0], "-o", tmp_path / "out", "--no-pdf", "--json")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert len(out["sessions"]) == 2 and (tmp_path / "out" / "progress" / "progress.csv").is_file()
    assert (tmp_path / "out" / "bar" / "report.html").is_file()
    done = cli(*crates, "--fce", "-o", tmp_path / "fce", "--sex", "male", "--body-mass-kg", "80", "--age", "40",
               "--no-pdf")
    assert done.returncode == 0, done.stderr
    assert "light (DOT)" in done.stdout and (tmp_path / "fce" / "report.html").is_file()
    bad = cli(*crates, "--fce", "-o", tmp_path / "x")
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0 and "--sex" in bad.stderr
