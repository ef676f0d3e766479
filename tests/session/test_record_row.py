"""The record task's row (`SessionRecorder.tick`, one compiled call into the ring's slot) read back
from the session folder, against the session's own values spelled out here, for every template
(where the therapist's position comes from differs: a drawer's handle or a harness on its rail, a
bar's pivot, none), and the row kernel against numpy on made-up values."""
import numpy as np
import pytest

from studio.session.markers import MARKER_WIDTH
from tasks import templates

from .conftest import recorded_rows


def _expected(session):
    s, loop = session, session.loop
    sample, sent = s.sample, loop.sent
    command = sent.values[:3] if len(sent.values) >= 3 else np.zeros(3)
    nan = np.full(3, np.nan)
    markers = s.markers.row if s.markers is not None else np.r_[np.full(MARKER_WIDTH - 1, np.nan), 0.0]
    return np.concatenate([
        sample.tool_position, sample.tool_velocity, loop.state.q, command, loop.state.wrench_sensor,
        loop.hand_wrench[:3], loop.contact_wrench[:3], sample.tool_position, sample.tool_velocity,
        sample.patient_force if s.humans else nan, s.therapist_position, sample.therapist_force if s.humans else nan,
        sample.assist_force, [s.mean_progress_cached, 1.0 if sent.mode == "hold" else 0.0, s.lateness], markers])


@pytest.mark.parametrize("name,mode", [(n, "practice") for n in templates.names()] + [("drawer", "demonstrate"),
                                                                                     ("bar_lift", "demonstrate")])
def test_every_recorded_row_is_the_ticks_values(tmp_path, name, mode):
    import studio.session as session_api
    from studio.session import record

    session = session_api.build(templates.make(name), mode=mode)
    session.run(0.3)
    recorder = record.start(tmp_path / "s", session, {"test": True})
    expected, moved = [], set()
    for _ in range(250):
        session.step()
        expected.append(_expected(session))
        moved.add(session.therapist_position.tobytes())
    recorder.close("completed")
    session.close()
    back, rows = recorded_rows(tmp_path / "s")
    assert rows.shape == (250, sum(size for _, size, _ in record.SIGNALS))
    np.testing.assert_array_equal(rows, np.array(expected))
    if name in ("drawer", "treadmill_gait") or (name, mode) == ("bar_lift", "demonstrate"):
        assert len(moved) > 1  # the therapist's end moved: each row has its own tick's position


def test_the_row_kernel_packs_what_numpy_spells_out():
    from studio.session import _kernels

    rng = np.random.default_rng(3)
    width = 2 * 6 + 7 + 9 + 6 + 3 * 4 + 3 + MARKER_WIDTH
    v = lambda n: rng.normal(size=n) * 10.0 ** rng.integers(-3, 3)
    for sent_n, rail in ((6, True), (0, False), (6, False), (7, True)):
        rows = np.full((4, width + 3), -1.0)
        tp, tv, q, sent, wrench, hand, contact = v(3), v(3), v(7), v(sent_n), v(6), v(6), v(6)
        pf, at, along, s, tf, af, markers = v(3), v(3), v(3) if rail else np.zeros(0), v(2), v(3), v(3), v(MARKER_WIDTH)
        _kernels.pack_row(rows, 2, 1.25, tp, tv, q, sent, wrench, hand, contact, pf, at, along, s, tf, af, 0.5, rail,
                          -3e-4, markers, width)
        therapist = at + along * float(s[0]) if rail else at
        want = np.concatenate([[1.25], tp, tv, q, sent[:3] if sent_n >= 3 else np.zeros(3), wrench, hand[:3],
                               contact[:3], tp, tv, pf, therapist, tf, af, [0.5, 1.0 if rail else 0.0, -3e-4], markers,
                               [-1.0, -1.0]])
        np.testing.assert_array_equal(rows[2], want)
        assert np.all(rows[[0, 1, 3]] == -1.0)  # the other slots untouched
    with pytest.raises(ValueError, match="fill the row"):
        _kernels.pack_row(rows, 2, 0.0, tp, tv, q, sent, wrench, hand, contact, pf, at, along, s, tf, af, 0.0, False,
                          0.0, markers, width + 1)
    with pytest.raises(ValueError, match="rail"):
        _kernels.pack_row(rows, 2, 0.0, tp, tv, q, sent, wrench, hand, contact, pf, at, v(3), np.zeros(0), tf, af,
                          0.0, False, 0.0, markers, width)


@pytest.mark.parametrize("name", templates.names())
def test_goals_see_the_same_with_kinematics_only_where_read(name):
    """The goals tick runs MuJoCo's kinematics only where a tracker reads them (`_reads_kinematics`),
    else when `scene_data` is read: the goal progress, every tick's, and the scene's data equal
    those of the same session (same seed) with the kinematics run on every goals tick."""
    import mujoco

    import studio.session as session_api

    runs = []
    for every_tick in (True, False):
        session = session_api.build(templates.make(name), seed=4)
        if every_tick:
            session._kinematics_each_tick = True
        progress = []
        for _ in range(60):
            session.run(0.05)
            progress.append({gid: (sc.score().to_json(), getattr(sc.tracker, "count", None),
                                   getattr(getattr(sc.tracker, "visits", None), "last", None))
                             for gid, sc in session.scenarios.items()})
        runs.append((progress, session))
    (want, reference), (got, lazy) = runs
    assert got == want
    assert not lazy._kinematics_each_tick  # a crate's height: its position, mirrored as mj_kinematics copies it
    data = lazy.scene_data
    np.testing.assert_array_equal(data.qpos, reference.scene_data.qpos)
    for field in ("xpos", "xquat", "xmat", "geom_xpos", "site_xpos"):
        np.testing.assert_array_equal(getattr(data, field), getattr(reference.scene_data, field))
    fresh = mujoco.MjData(lazy.scene.model)
    fresh.qpos[:] = data.qpos
    mujoco.mj_kinematics(lazy.scene.model, fresh)
    np.testing.assert_array_equal(fresh.xpos, data.xpos)
    for s in (reference, lazy):
        s.close()


def test_the_goals_frame_kernel_sets_the_arms_qpos_and_the_tool_point():
    from studio.session import _kernels

    rng = np.random.default_rng(5)
    qpos, q = rng.normal(size=12), rng.normal(size=7)
    pos, rot, x = rng.normal(size=3), rng.normal(size=(3, 3)), rng.normal(size=3)
    idx = np.array([3, 4, 5, 6, 7, 8, 9])
    want = qpos.copy()
    want[idx] = q
    out, ref = np.zeros(3), np.zeros(3)
    _kernels.goals_frame(qpos, idx, q, pos, rot, x, out)
    np.testing.assert_array_equal(qpos, want)
    _kernels.affine3(pos, rot, x, ref)
    np.testing.assert_array_equal(out, ref)
    np.testing.assert_allclose(out, pos + rot @ x, rtol=1e-13, atol=1e-12)
    with pytest.raises(IndexError):
        _kernels.goals_frame(qpos, np.array([0, 12]), q[:2], pos, rot, x, out)
    with pytest.raises(ValueError):
        _kernels.goals_frame(qpos, idx, q[:3], pos, rot, x, out)


@pytest.mark.parametrize("name", ["bar_lift", "drawer"])
def test_progress_events_written_a_tick_later_are_the_same_events(tmp_path, name):
    """The progress tick's goal_progress events are written on the tick after it (`RingWriter.defer`,
    flushed by the "record_events" task, or by an event written before it): the recording's events
    (times, kinds, payloads, order; faults written in between) equal those of the same session
    writing them at once."""
    import studio.session as session_api
    from studio.recording import open_session
    from studio.session import record

    got = []
    for at_once in (True, False):
        session = session_api.build(templates.make(name), seed=2)
        session.run(0.5)
        recorder = record.start(tmp_path / f"s{at_once}", session, {"test": True})
        if at_once:
            recorder.writer.defer = recorder.writer.event
        deferred = 0
        for k in range(3000):
            session.step()
            deferred = max(deferred, len(recorder.writer._deferred))
            if session.loop.scheduler.tick % 700 == 6:  # between a progress tick (5) and its events' (6)
                session.fault("test", {"k": k})
        recorder.close("completed")
        session.close()
        events = [(e.t, e.kind, e.payload) for e in open_session(tmp_path / f"s{at_once}").events()]
        got.append((events, deferred))
    (once, none), (later, some) = got
    assert none == 0 and some >= 1  # the second did defer
    assert sum(kind == "goal_progress" for _, kind, _ in once) >= 3
    assert later == once



def test_a_mirrored_crate_position_is_what_mj_kinematics_computes():
    """The crate's scenario writes its body's position as `mj_kinematics` copies it from qpos (a
    body whose one joint is free), so its tracker reads what a full kinematics pass would give."""
    import mujoco

    import studio.session as session_api

    session = session_api.build(templates.make("crate_lift"))
    scenario = session.primary
    assert scenario.mirrored_body_positions == (scenario.body,) == scenario.tracker.reads_body_positions
    fresh = mujoco.MjData(session.scene.model)
    heights = set()
    for _ in range(40):
        session.run(0.1)
        while session.loop.scheduler.tick % 10 != 1:  # just after a goals tick (every 10th, from tick 0)
            session.step()
        data = session._scene_data  # as the tracker saw it (not the lazily completed `scene_data`)
        fresh.qpos[:] = data.qpos
        mujoco.mj_kinematics(session.scene.model, fresh)
        np.testing.assert_array_equal(data.xpos[scenario.body], fresh.xpos[scenario.body])
        place, a = scenario.place, scenario.free_qpos  # the mirror's qpos, spelled out: the rotation's rows summed in order
        r, p, pos, off = (np.asarray(x).tolist() for x in (place.base_rot, scenario.load.position, place.base_pos,
                                                              scenario.body_from_handle))
        expected = [(pos[i] + (r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2])) + off[i] for i in range(3)]
        np.testing.assert_array_equal(data.qpos[a:a + 3], expected)
        np.testing.assert_allclose(data.qpos[a:a + 3], place.base_pos + place.base_rot @ scenario.load.position
                                   + scenario.body_from_handle, rtol=0, atol=1e-15)  # numpy's matmul, to its last bits
        heights.add(float(data.xpos[scenario.body, 2]))
    assert len(heights) > 10  # it was carried
    session.close()
