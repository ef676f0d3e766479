"""Progress metrics against their published definitions, on synthetic recordings whose values are
known in closed form: minimum-jerk reaches (Flash & Hogan 1985) with and without an added
sub-movement (SPARC, Balasubramanian et al. 2015), a semicircle (path-length ratio pi/2), set
forces, assistance events and goal events. The folders are written by the real recorder with the
session runtime's signal list, so the reading path is the one real sessions take."""
import csv
import io
import math
import os
import time

import numpy as np
import pytest

from studio.biomech import movement as mv
from studio.dashboard import progress as pg
from studio.recording import start_recording
from studio.session.record import SIGNALS

RATE = 1000.0
REACH_S = 1.0
PAUSE_S = 1.0
START, END = np.array([0.3, -0.2, 0.5]), np.array([0.3, 0.1, 0.5])  # a 0.3 m reach along y


def _minimum_jerk_time_fraction(threshold=pg.SPEED_FRACTION) -> float:
    """Share of a minimum-jerk reach's duration with speed >= threshold x peak: the normalised
    speed is 16 tau^2 (1 - tau)^2, so tau (1 - tau) = sqrt(threshold) / 4 at the crossings."""
    c = math.sqrt(threshold) / 4
    tau = (1 - math.sqrt(1 - 4 * c)) / 2
    return 1 - 2 * tau


def _pause(at, seconds=PAUSE_S):
    return np.repeat(np.atleast_2d(at), int(seconds * RATE), axis=0)


def _reaches(submovement: bool) -> np.ndarray:
    """Rest, reach out, rest, reach back, rest. With `submovement`, each reach stops at 70 %
    and a second minimum-jerk sub-movement starting 0.4 s later finishes it (a corrective stroke)."""
    def reach(a, b):
        if not submovement:
            return mv.minimum_jerk(a, b, REACH_S, RATE)
        n = int(REACH_S * RATE) + 1
        first = mv.minimum_jerk(a, a + 0.7 * (b - a), 0.6, RATE)
        second = mv.minimum_jerk(np.zeros(3), 0.3 * (b - a), 0.6, RATE)
        path = np.repeat(first[-1:], n, axis=0)
        path[:len(first)] = first
        k = int(0.4 * RATE)
        path[k:k + len(second)] += second
        path[k + len(second):] += second[-1]
        return path
    return np.vstack([_pause(START), reach(START, END), _pause(END), reach(END, START), _pause(START)])


def _record(folder, positions, force=None, assist=None, patient=None, events=(), metadata=None, mode="practice"):
    """A session folder with these 1 kHz signals (others zero), via the real recorder."""
    n = len(positions)
    t = np.arange(n) / RATE
    task = {"metadata": {"name": "Synthetic reach"}, "goals": [{"id": "g", "type": "synthetic"}]}
    recording = start_recording(folder, list(SIGNALS), {"task": task, "parameters": {"mode": "practice"},
                                                        **(metadata or {})})
    writer = recording.writer()
    cols = writer.columns
    row = np.zeros(recording.width)
    events = sorted(events, key=lambda e: e[0])
    writer.event(0.0, "mode", {"mode": mode})
    for i in range(n):
        row[:] = 0.0
        row[cols["patient.position"]] = positions[i]
        row[cols["goal.progress"]] = 0.0
        for name, values in (("hand.force", force), ("assist.force", assist), ("patient.force", patient)):
            if values is not None:
                row[cols[name]] = values[i]
        while events and events[0][0] <= t[i]:
            _, kind, payload = events.pop(0)
            while not writer.event(t[i], kind, payload):
                time.sleep(0.001)
        while not writer.write(t[i], row):
            time.sleep(0.001)
    recording.close("completed")
    return folder


@pytest.fixture(scope="module")
def smooth(tmp_path_factory):
    x = _reaches(False)
    n = len(x)
    force = np.tile([0.0, 0.0, 10.0], (n, 1))
    force[2500] = [0.0, 30.0, 40.0]  # one 50 N sample: the peak
    # as the dashboard records them: started in assist (level 1), turned down to 0.4 at 2 s, a
    # refused change at 3 s, practice (no assistance) from 4 s
    events = [(2.0, "command", {"kind": "assistance", "value": 0.4, "by": "ann"}),
              (3.0, "command", {"kind": "assistance", "value": 5.0, "error": "assistance: must be between 0 and 1"}),
              (4.0, "command", {"kind": "mode", "value": "practice"}),
              (2.0, "goal_progress", {"goal": "g", "progress": 0.5, "done": False}),
              (4.0, "goal_progress", {"goal": "g", "progress": 1.0, "done": True})]
    folder = _record(tmp_path_factory.mktemp("s") / "smooth", x, force=force, assist=np.tile([5.0, 0, 0], (n, 1)),
                     patient=np.tile([0, 15.0, 0], (n, 1)), events=events, metadata={"patient": "P-1"}, mode="assist")
    return pg.session_metrics(folder), force


@pytest.fixture(scope="module")
def corrected(tmp_path_factory):
    x = _reaches(True)
    return pg.session_metrics(_record(tmp_path_factory.mktemp("s") / "corrected", x,
                                      force=np.tile([0.0, 0.0, 12.0], (len(x), 1))))


def test_two_reaches_are_segmented_where_the_hand_rests(smooth):
    m, _ = smooth
    assert len(m.movements) == 2
    expected = _minimum_jerk_time_fraction() * REACH_S
    starts = [PAUSE_S, 2 * PAUSE_S + REACH_S]
    for move, start in zip(m.movements, starts):
        mid = start + REACH_S / 2
        assert move.start_s == pytest.approx(mid - expected / 2, abs=0.02)
        assert move.end_s == pytest.approx(mid + expected / 2, abs=0.02)
        assert move.movement_time_s == pytest.approx(expected, abs=0.03)
        assert move.path_length_ratio == pytest.approx(1.0, abs=1e-3)
        assert move.peak_speed_m_per_s == pytest.approx(1.875 * 0.3 / REACH_S, rel=0.01)  # 15/8 D/T
    assert m.movement_time_s == pytest.approx(expected, abs=0.03)


def test_sparc_of_a_minimum_jerk_reach_matches_the_definition_and_sub_movements_lower_it(smooth, corrected):
    m, _ = smooth
    # the published value for a minimum-jerk speed profile: about -1.40 (Balasubramanian 2015, Fig. 5)
    assert m.sparc == pytest.approx(-1.40, abs=0.06)
    # the same definition straight from the analytic speed profile, cut at the same 5 % threshold
    tau = np.linspace(0, 1, int(REACH_S * pg.ANALYSIS_RATE_HZ) + 1)
    speed = 30 * tau ** 2 * (1 - tau) ** 2
    speed = speed[speed >= pg.SPEED_FRACTION * speed.max()]
    assert m.sparc == pytest.approx(mv.sparc(speed, pg.ANALYSIS_RATE_HZ), abs=0.03)
    assert len(corrected.movements) == 2
    assert corrected.sparc < m.sparc - 0.1  # the corrective sub-movement is less smooth


def test_range_of_motion_forces_assistance_and_goals(smooth):
    m, force = smooth
    assert m.range_of_motion_xyz_m == pytest.approx((0.0, 0.3, 0.0), abs=1e-9)
    assert m.range_of_motion_m == pytest.approx(0.3)
    magnitude = np.linalg.norm(force, axis=1)
    assert m.peak_force_n == pytest.approx(50.0)
    assert m.mean_force_n == pytest.approx(magnitude.mean())
    assert m.peak_force_n >= m.mean_force_n
    assert m.assistance_share == pytest.approx(5.0 / (5.0 + 15.0))
    # 1 from 0 to 2 s, 0.4 to 4 s, then 0 in practice to the end
    assert m.assistance_setting == pytest.approx((1.0 * 2 + 0.4 * 2) / m.duration_s, abs=1e-3)
    assert m.goal_completion == 1.0 and m.completed and m.completion_time_s == pytest.approx(4.0, abs=1e-3)
    assert m.patient == "P-1" and m.task == "Synthetic reach" and m.mode == "assist"


def test_a_semicircle_has_a_path_length_ratio_of_half_pi():
    s = mv.minimum_jerk([0.0], [math.pi], 1.0, pg.ANALYSIS_RATE_HZ)[:, 0]
    x = np.stack([0.2 * np.cos(s), 0.2 * np.sin(s), np.zeros_like(s)], axis=1)
    x = np.vstack([_pause(x[0], 0.5)[::10], x, _pause(x[-1], 0.5)[::10]])
    (a, b), = pg.segment_movements(x, pg.ANALYSIS_RATE_HZ)
    assert mv.path_length_ratio(x[a:b]) == pytest.approx(math.pi / 2, rel=0.01)


def test_bin_mean_averages_each_bin_and_keeps_its_centre():
    t = np.arange(0, 0.05, 0.001)
    v = np.arange(len(t), dtype=float)[:, None]
    tb, vb = pg.bin_mean(t, v, 100.0)
    assert np.allclose(tb, [0.005, 0.015, 0.025, 0.035, 0.045])
    assert np.allclose(vb[:, 0], [4.5, 14.5, 24.5, 34.5, 44.5])


def test_progress_table_trends_and_csv(smooth, corrected, tmp_path):
    m, _ = smooth
    first = pg.SessionMetrics(**{**corrected.__dict__, "patient": "P-1", "started_at": "2026-01-01T10:00:00+00:00"})
    second = pg.SessionMetrics(**{**m.__dict__, "task": first.task, "started_at": "2026-01-08T10:00:00+00:00"})
    table = pg.ProgressTable([second, first])
    (key, sessions), = table.groups().items()
    assert key == ("P-1", "Synthetic reach") and sessions == [first, second]
    trends = table.trends()[key]
    assert trends["sparc"].slope_per_session == pytest.approx(second.sparc - first.sparc)
    assert trends["sparc"].improving is True
    assert trends["peak_force_n"].improving is None  # no better direction for force
    assert trends["completion_time_s"].n == 1 and trends["completion_time_s"].slope_per_session is None
    assert table.series("P-1", "Synthetic reach", "sparc") == [first.sparc, second.sparc]
    with pytest.raises(ValueError, match="metric: must be one of"):
        table.series("P-1", "Synthetic reach", "speed")
    path = table.write_csv(tmp_path / "progress.csv")
    assert os.stat(path).st_mode & 0o777 == 0o600
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    assert [float(r["sparc"]) for r in rows] == pytest.approx([first.sparc, second.sparc])
    assert rows[0]["completion_time_s"] == "" and rows[0]["assistance_setting"] == "0.0"
    assert float(rows[1]["assistance_share"]) == pytest.approx(0.25)
    assert set(pg.METRIC_KEYS) <= set(rows[0])


def test_a_folder_that_is_not_a_session_is_named(tmp_path):
    with pytest.raises(pg.ProgressError, match="not a session folder"):
        pg.session_metrics(tmp_path)


def test_a_session_with_nothing_measurable_is_refused_or_skipped_by_name(smooth, tmp_path):
    empty = _record(tmp_path / "empty", np.zeros((1, 3)))  # died after its first tick
    with pytest.raises(pg.ProgressError, match="patient.position: fewer than 2 finite samples"):
        pg.session_metrics(empty)
    table = pg.progress([smooth[0].folder, empty], skip_unreadable=True)
    assert [m.folder for m in table.sessions] == [smooth[0].folder]
    (folder, why), = table.skipped
    assert folder == str(empty) and "fewer than 2 finite samples" in why
