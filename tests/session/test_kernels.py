"""The session's compiled per-tick pieces (`studio.session._kernels`) against independent
references spelled out here: the minimum-jerk closed form, the impedance law in matrix form, the
hand's noise as numpy draws it tick by tick, the push and the tool's world point in numpy, and a
recorded row read back through `studio.recording.open_session`."""
import os
import subprocess
import sys

import numpy as np
import pytest

from studio.session.humans import NOISE_BLOCK, Abilities, Hand, Reach, Waypoint

from .conftest import recorded_rows


def closed_form_reference(t, plan):
    """Position and velocity of a minimum-jerk plan at t, from the closed form
    x = a + (b - a)(10 s^3 - 15 s^4 + 6 s^5), v = (b - a)(30 s^2 - 60 s^3 + 30 s^4) / T."""
    for t0, t1, t_end, a, b in plan:  # the segment t is in (or before), else the last
        if t < t_end:
            break
    if t <= t0:
        return a.copy(), np.zeros(3)
    s = min(1.0, (t - t0) / (t1 - t0))
    pos = a + (b - a) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    vel = (b - a) * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / (t1 - t0)
    return pos, vel


def test_a_reach_follows_the_minimum_jerk_closed_form_through_its_waypoints_and_dwells():
    rng = np.random.default_rng(0)
    start = rng.normal(0.0, 0.2, 3)
    points = [rng.normal(0.0, 0.2, 3) for _ in range(4)]
    dwells = [0.3, 0.0, 0.5, 0.2]
    speed, t_start, min_move = 0.15, 0.4, 0.6
    reach = Reach(start, [Waypoint(p, d, rng.normal(size=3)) for p, d in zip(points, dwells)], speed,
                  start_time=t_start)
    plan, a, t = [], start, t_start  # the plan spelled out: each move lasts max(0.6, 1.875 distance / speed)
    for p, d in zip(points, dwells):
        move = max(min_move, 1.875 * np.linalg.norm(p - a) / speed)
        plan.append((t, t + move, t + move + d, a, p))
        a, t = p, t + move + d
    for t in np.linspace(0.0, plan[-1][2] + 1.0, 2001):
        pos, vel, press = reach.reference(t)
        want_pos, want_vel = closed_form_reference(t, plan)
        np.testing.assert_allclose(pos, want_pos, rtol=0, atol=1e-12)
        np.testing.assert_allclose(vel, want_vel, rtol=0, atol=1e-11)
        assert press.shape == (3,)


def test_a_repeating_reach_wraps_from_its_loop_waypoint():
    a, b, c = np.zeros(3), np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.1, 0.0])
    reach = Reach(a, [Waypoint(b, 0.2), Waypoint(c, 0.1), Waypoint(b, 0.1)], 0.15, start_time=0.0, repeat=True,
                  loop_from=1)
    segments = reach.segments
    loop_t0, end = segments[1][0], segments[-1][2]
    for t in np.linspace(end, end + 3 * (end - loop_t0), 500):
        wrapped = loop_t0 + (t - loop_t0) % (end - loop_t0)
        fresh = Reach(a, [Waypoint(b, 0.2), Waypoint(c, 0.1), Waypoint(b, 0.1)], 0.15)  # not repeating
        want_pos, want_vel, _ = fresh.reference(wrapped)
        pos, vel, _ = reach.reference(t)
        np.testing.assert_allclose(pos, want_pos, atol=1e-12)
        np.testing.assert_allclose(vel, want_vel, atol=1e-12)


@pytest.mark.parametrize("axis", [None, (0.0, 0.6, 0.8), (1.0, -2.0, 0.5)])
def test_the_hand_is_the_impedance_law_saturated_at_its_fatiguing_strength(axis):
    """F = K (x_ref - x) + B (v_ref - v) + press with K = k (I - a a^T) + k_axial a a^T (B alike),
    scaled down to the hand's strength, which fatigue lowers linearly down to a fifth."""
    abilities = Abilities(max_force_n=25.0, fatigue_per_min=30.0, noise_n=0.0)
    k, b, ka, ba = 400.0, 25.0, 90.0, 4.0
    hand = Hand(abilities, k, b, axis=axis, axial_stiffness=ka, axial_damping=ba)
    if axis is None:
        stiffness, damping = k * np.eye(3), b * np.eye(3)
    else:
        u = np.asarray(axis, float) / np.linalg.norm(axis)
        along = np.outer(u, u)
        stiffness, damping = k * (np.eye(3) - along) + ka * along, b * (np.eye(3) - along) + ba * along
    rng = np.random.default_rng(4)
    dt, work, effort = 0.001, 0.0, 0.0
    for i in range(3000):  # 3 s at 30%/min fatigue: the strength falls 1.5%
        x, v, x_ref, v_ref, press = (rng.normal(scale=s, size=3) for s in (0.05, 0.2, 0.05, 0.2, 3.0))
        if i % 7 == 0:
            x_ref = x + rng.normal(scale=0.5, size=3)  # far: saturates
        active = i % 11 != 0
        force = stiffness @ (x_ref - x) + damping @ (v_ref - v) + press
        strength = 25.0 * max(0.2, 1.0 - 30.0 * work / 60.0)
        if np.linalg.norm(force) > strength:
            force *= strength / np.linalg.norm(force)
        if not active:
            force = np.zeros(3)
        got = hand.step(dt, x, v, x_ref, v_ref, press, active=active)
        np.testing.assert_allclose(got, force, rtol=1e-12, atol=1e-12)
        work += dt
        effort += np.linalg.norm(force) * dt
    assert hand.work_s == pytest.approx(work, abs=1e-12)
    assert hand.effort_n_s == pytest.approx(effort, rel=1e-12)


def test_a_hand_learns_its_steady_error_into_feedforward_up_to_its_strength():
    """With integral_per_s the hand integrates its spring force at zero rate into `learnt`,
    whose magnitude the hand's strength caps."""
    hand = Hand(Abilities(max_force_n=10.0, fatigue_per_min=0.0, noise_n=0.0), 300.0, 20.0, integral_per_s=2.0)
    x, ref, zero = np.zeros(3), np.array([0.01, -0.02, 0.005]), np.zeros(3)
    learnt = np.zeros(3)
    for _ in range(5000):
        learnt = learnt + 2.0 * 300.0 * (ref - x) * 0.001
        learnt *= min(1.0, 10.0 / max(np.linalg.norm(learnt), 1e-9))
        hand.step(0.001, x, zero, ref, zero)
        np.testing.assert_allclose(hand.learnt, learnt, rtol=1e-12, atol=1e-12)
    assert np.linalg.norm(hand.learnt) == pytest.approx(10.0)


def test_the_hands_noise_is_its_generators_normal_draws_tick_by_tick_across_blocks():
    hand = Hand(Abilities(max_force_n=1e6, noise_n=0.7), 0.0, 0.0, seed=11)
    twin = np.random.default_rng(11)
    zero = np.zeros(3)
    for _ in range(2 * NOISE_BLOCK + 17):
        np.testing.assert_array_equal(hand.step(0.001, zero, zero, zero, zero), 0.0 + twin.normal(0.0, 0.7, 3))


def test_the_hand_takes_lists_and_read_only_arrays_and_refuses_a_wrong_length():
    hand, twin = Hand(Abilities(noise_n=0.0), 100.0, 10.0), Hand(Abilities(noise_n=0.0), 100.0, 10.0)
    ref = np.array([0.01, 0.02, 0.03])
    ref.flags.writeable = False
    np.testing.assert_array_equal(hand.step(0.001, [0, 0, 0], [0.0, 0.0, 0.0], ref, ref[::1]),
                                  twin.step(0.001, np.zeros(3), np.zeros(3), ref.copy(), ref.copy()))
    with pytest.raises(ValueError):
        hand.step(0.001, np.zeros(2), np.zeros(3), ref, ref)


def test_the_push_and_the_tools_world_point_are_the_numpy_forms():
    from haptics.robot.rotations import quat_to_matrix
    from studio.session import _kernels

    rng = np.random.default_rng(5)
    for _ in range(200):
        q = rng.normal(size=4)
        rot = quat_to_matrix(q / np.linalg.norm(q))
        f, g, pos, x = (rng.normal(scale=20.0, size=3) for _ in range(4))
        out = np.zeros(6)
        _kernels.push_wrench(rot, f, g, out)
        np.testing.assert_allclose(out, np.concatenate([rot @ (f + g), np.zeros(3)]), rtol=1e-13, atol=1e-12)
        world = np.zeros(3)
        _kernels.affine3(pos, rot, x, world)
        np.testing.assert_allclose(world, pos + rot @ x, rtol=1e-13, atol=1e-12)


def test_recorded_rows_read_back_as_the_signals_they_were_packed_from(tmp_path):
    """Each tick's row (packed into the ring in one call) read back from the session folder equals
    the tick's sources, concatenated here in SIGNALS' order."""
    from tasks import templates

    import studio.session as session_api
    from studio.session import record

    session = session_api.build(templates.make("drawer"))
    session.run(0.2)
    recorder = record.start(tmp_path / "s", session, {"test": True})
    expected = []
    for _ in range(300):
        session.step()  # the record task runs last in the tick: its sources are as it saw them
        s, loop = session, session.loop
        sample = s.sample
        expected.append(np.concatenate([
            sample.tool_position, sample.tool_velocity, loop.state.q, loop.sent.values[:3], loop.state.wrench_sensor,
            loop.hand_wrench[:3], loop.contact_wrench[:3], sample.tool_position, sample.tool_velocity,
            sample.patient_force, s.therapist_position, sample.therapist_force, sample.assist_force,
            [s.mean_progress_cached, 1.0 if loop.sent.mode == "hold" else 0.0, s.lateness], s.markers.row]))
    recorder.close("completed")
    session.close()
    back, rows = recorded_rows(tmp_path / "s")
    assert all(back.units[name] == unit for name, _, unit in record.SIGNALS)
    assert rows.shape[1] == sum(size for _, size, _ in record.SIGNALS)
    t, _ = back.signal("robot.q")
    assert len(t) == len(expected) and np.allclose(np.diff(t), session.loop.dt)
    np.testing.assert_array_equal(rows, np.array(expected))


def test_the_kernels_run_as_python_with_numba_disabled():
    code = ("import numpy as np\n"
            "from studio.session.humans import Abilities, Hand, Reach, Waypoint\n"
            "from studio.session.arm import ArmModel\n"
            "from studio.session import _kernels\n"
            "assert not hasattr(_kernels.hand_step, 'signatures')\n"
            "h = Hand(Abilities(noise_n=0.5), 200.0, 10.0, axis=(0, 0, 1), integral_per_s=1.0, seed=1)\n"
            "f = h.step(0.001, np.zeros(3), np.zeros(3), np.full(3, 0.01), np.zeros(3))\n"
            "r = Reach(np.zeros(3), [Waypoint(np.ones(3) * 0.1, 0.1)], 0.1, repeat=True)\n"
            "p, v, _ = r.reference(0.5)\n"
            "m = ArmModel(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.random.default_rng(0)).markers(p, f, 0.05)\n"
            "print(np.isfinite(np.concatenate([f, p, v, m])).all())\n")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "True"
