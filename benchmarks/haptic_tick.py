"""Speed of the 1 kHz haptic tick (issue 3's acceptance figure).

    python benchmarks/haptic_tick.py [--seconds 3] [--repeats 5]

Prints, each as p50/p99/max per tick, the median over `--repeats` runs (and the spread of the p99
across runs, so noise from other processes on the shared machine shows as such):
- compute of wrench processing + contact + admittance + safety on recorded robot states, the issue's
  goal p99 <= 100 us; wall time and the thread's CPU time (time.thread_time_ns): a wall p99 far above
  the CPU p99 means the tick was preempted, not that the work is slow;
- the p50 of each stage of that compute;
- the chain on the sim driver (sensor read, the compute, command), physics excluded;
- the same tick with the MuJoCo physics step included, and the sim's real-time factor;
- mesh contact: one `MeshSurface.closest` query on a concave ~4,600-face mesh near its surface
  (beside trimesh.proximity.closest_point for the same point, the query it replaced);
- real-time mode: how late the 1 kHz ticks start, p50/p99/max;
- the cost of an authenticated packet (HMAC-SHA256): encode + sign, decode + verify + replay filter;
- UDP round trip to the loopback controller process (command sent -> first state acknowledging it).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time

import mujoco
import numpy as np

from haptics import (Admittance, Command, ContactMaterial, ContactRenderer, HapticLoop, SafetyInput, SafetyLimits,
                     SafetyMonitor, Tool, ToolLoad, WrenchProcessing, WrenchProcessor)
from haptics.robot.rotations import rotation_rows
from haptics.drivers.sim import SimDriver
from haptics.drivers.udp import UdpDriver
from haptics.robot import SIA5, add_arm, add_handle

GOAL_P99_US = 100.0
STAGES = ("rotation", "wrench", "contact", "admittance", "safety")

Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
HANDLE = (0.0, 0.0, 0.05)


def wall_session():
    """The arm with a 0.3 kg handle and a wall 10 mm ahead; a constant 4 N push into it."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    flange = add_arm(spec, spec.worldbody)
    add_handle(flange, HANDLE, 0.3)
    probe = SimDriver(spec.compile(), handle_site="handle")
    probe.set_joint_positions(Q0)
    x = probe.read().flange_pos[0] + 0.01
    spec.worldbody.add_geom(name="task/wall", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.5, 0.5, 0.01],
                            pos=[x, 0, 0.4], quat=[np.cos(-np.pi / 4), 0, np.sin(-np.pi / 4), 0], contype=0,
                            conaffinity=0)
    model = spec.compile()
    driver = SimDriver(model, handle_site="handle")
    driver.set_joint_positions(Q0)
    renderer = ContactRenderer.from_model(model, driver.data, "task/", ContactMaterial(2000.0, 10.0), 0.001, 30.0,
                                          Tool(offset_m=HANDLE))
    admittance = Admittance([1.0] * 3 + [0.1] * 3, [30.0] * 3 + [2.0] * 3, dt=0.001, axes=[1, 1, 1, 0, 0, 0])
    processor = WrenchProcessor(WrenchProcessing(tool=ToolLoad(0.3, HANDLE)))
    safety = SafetyMonitor(SafetyLimits.for_arm(SIA5, ramp_time_s=0.05))
    loop = HapticLoop(driver, admittance, safety, renderer, processor)
    driver.set_patient_wrench([4.0, 0, 0, 0, 0, 0])
    safety.enable(0.0)
    return loop, driver


def percentiles_us(samples) -> str:
    a = np.asarray(samples) * 1e6
    return f"p50 {np.percentile(a, 50):7.1f} us  p99 {np.percentile(a, 99):7.1f} us  max {a.max():8.1f} us"


def summary(runs_ns: list[np.ndarray]) -> str:
    """p50/p99/max (us) per run, their medians over the runs, and the range of the run p99s."""
    stats = np.array([[np.percentile(r, 50), np.percentile(r, 99), r.max()] for r in runs_ns]) / 1e3
    p50, p99, worst = np.median(stats, axis=0)
    return (f"p50 {p50:6.1f} us  p99 {p99:6.1f} us  max {worst:7.1f} us"
            f"   (p99 over {len(runs_ns)} runs: {stats[:, 1].min():.1f} .. {stats[:, 1].max():.1f} us)")


def recorded_states(seconds: float):
    """Robot states of a session pushing into the wall, to replay through the compute alone."""
    loop, driver = wall_session()
    states = []
    for _ in range(int(seconds * 1000)):
        loop.scheduler.step()
        states.append(driver.read())
    return states


def compute_tick(loop, s, t: float) -> None:
    """The issue's compute: wrench processing + contact + admittance + safety, for one state."""
    hand = loop.wrench_processor.step(s.wrench_sensor, np.array(rotation_rows(s.flange_quat)))
    contact = loop.renderer.render(s.flange_pos, s.flange_quat, s.flange_twist)
    v = loop.admittance.step(hand + contact)
    loop.safety.check(t, Command.cartesian_velocity(v), SafetyInput(hand, s.flange_pos, s.flange_twist, s.q, s.dq,
                                                                     s.stamp))


def compute_only(states, repeats: int) -> None:
    wall_runs, cpu_runs = [], []
    for _ in range(repeats):
        loop, _ = wall_session()
        wall, cpu = np.empty(len(states)), np.empty(len(states))
        for i, s in enumerate(states):
            c0, w0 = time.thread_time_ns(), time.perf_counter_ns()
            compute_tick(loop, s, i * 0.001)
            w1, c1 = time.perf_counter_ns(), time.thread_time_ns()
            wall[i], cpu[i] = w1 - w0, c1 - c0
        wall_runs.append(wall)
        cpu_runs.append(cpu)
    p99 = np.median([np.percentile(r, 99) for r in wall_runs]) / 1e3
    verdict = "meets" if p99 <= GOAL_P99_US else "MISSES"
    print(f"compute (wrench processing + contact + admittance + safety), {len(states)} ticks x {repeats} runs:")
    print(f"  wall time  {summary(wall_runs)}")
    print(f"  CPU time   {summary(cpu_runs)}")
    print(f"  goal p99 <= {GOAL_P99_US:.0f} us: {verdict} it (median wall p99 {p99:.1f} us)")
    print(f"  wall contact reached: {loop.renderer.in_contact}, safety: {loop.safety.tripped or 'ok'}")


def stage_medians(states) -> None:
    """Each stage timed on its own (timer overhead of ~0.1 us per stage included)."""
    loop, _ = wall_session()
    clock = time.perf_counter_ns
    times = np.empty((len(states), len(STAGES)))
    for i, s in enumerate(states):
        t0 = clock()
        rot = np.array(rotation_rows(s.flange_quat))
        t1 = clock()
        hand = loop.wrench_processor.step(s.wrench_sensor, rot)
        t2 = clock()
        contact = loop.renderer.render(s.flange_pos, s.flange_quat, s.flange_twist)
        t3 = clock()
        v = loop.admittance.step(hand + contact)
        t4 = clock()
        loop.safety.check(i * 0.001, Command.cartesian_velocity(v),
                          SafetyInput(hand, s.flange_pos, s.flange_twist, s.q, s.dq, s.stamp))
        t5 = clock()
        times[i] = t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4
    medians = np.median(times, axis=0) / 1e3
    print("  per stage p50: " + ", ".join(f"{name} {m:.1f} us" for name, m in zip(STAGES, medians))
          + "  (safety includes building its Command and SafetyInput)")


def chain_compute(seconds: float, repeats: int) -> None:
    """The chain on the sim driver, physics stepped outside the timed region."""
    runs = []
    for _ in range(repeats):
        loop, driver = wall_session()
        sched = loop.scheduler
        times = np.empty(int(seconds * 1000))
        for i in range(len(times)):
            t = sched.time
            driver.advance_to(t)  # physics, not timed
            start = time.perf_counter_ns()
            loop.haptic_tick(t)  # (its advance_to is now a no-op) read, process, render, admittance
            loop.command_tick(t)  # safety, command
            times[i] = time.perf_counter_ns() - start
            sched.tick += 1
        runs.append(times)
    print("chain on the sim driver (read + compute + passivity observers + command), physics excluded:")
    print(f"  wall time  {summary(runs)}")


def with_physics(seconds: float, repeats: int) -> None:
    runs = []
    for _ in range(repeats):
        loop, _ = wall_session()
        times = np.empty(int(seconds * 1000))
        for i in range(len(times)):
            start = time.perf_counter_ns()
            loop.scheduler.step()
            times[i] = time.perf_counter_ns() - start
        runs.append(times)
    total = np.median([r.sum() for r in runs]) / 1e9
    print("full tick incl. MuJoCo physics (1 ms step):")
    print(f"  wall time  {summary(runs)}")
    print(f"  sim real-time factor {seconds / total:.1f}x ({seconds:g} s simulated in {total:.2f} s, median run)")


def mesh_contact(queries: int) -> None:
    import trimesh

    from haptics.contact import MeshSurface

    body = trimesh.creation.icosphere(4, 0.15)
    mesh = body.difference(trimesh.creation.box((0.12, 0.12, 0.12)).apply_translation((0.0, 0.0, 0.15)))
    surface = MeshSurface(mesh.vertices, mesh.faces)
    rng = np.random.default_rng(0)
    points = trimesh.sample.sample_surface(mesh, queries, seed=0)[0] + rng.normal(0, 0.005, (queries, 3))
    ours, reference = np.empty(queries), np.empty(min(queries, 500))
    for i, p in enumerate(points):
        start = time.perf_counter()
        surface.closest(p)
        ours[i] = time.perf_counter() - start
    for i, p in enumerate(points[:len(reference)]):
        start = time.perf_counter()
        trimesh.proximity.closest_point(mesh, p[None])
        reference[i] = time.perf_counter() - start
    print(f"mesh contact ({len(mesh.faces)} faces, {queries} queries within ~5 mm of the surface): "
          f"{percentiles_us(ours)}")
    print(f"  trimesh.proximity.closest_point, same points: {percentiles_us(reference)}")


def realtime(seconds: float, repeats: int) -> None:
    reports = []
    for _ in range(repeats):
        loop, _ = wall_session()
        reports.append(loop.run(seconds, realtime=True))
    p50, p99, worst = (np.median([getattr(r, f) for r in reports]) * 1e6 for f in ("p50_s", "p99_s", "max_s"))
    print(f"real-time mode, {seconds:g} s at 1 kHz x {repeats} runs: lateness p50 {p50:.0f} us, p99 {p99:.0f} us, "
          f"max {worst:.0f} us (medians over runs)")
    print("  per run: " + "; ".join(f"p99 {r.p99_s * 1e6:.0f} us, max {r.max_s * 1e6:.0f} us, {r.overruns} ticks "
                                  f"> 1 ms late" for r in reports))


def packet_cost(samples: int) -> None:
    """What authenticating a packet costs: encode + HMAC-SHA256 sign, and decode + verify + filter."""
    from haptics.drivers.protocol import TYPE_STATE, LinkKey, ReceiveFilter, encode, state_fields

    key = LinkKey(bytes(32))
    state = wall_session()[1].read()
    fields = state_fields(state)
    sign, admit = np.empty(samples), np.empty(samples)
    receiver = ReceiveFilter(key, session=1, max_age_s=1e9)
    for i in range(samples):
        start = time.perf_counter_ns()
        raw = encode(TYPE_STATE, i + 1, 0.0, fields, key, 2, 1)
        mid = time.perf_counter_ns()
        assert receiver.admit(raw, 0.0, TYPE_STATE) is not None
        sign[i], admit[i] = mid - start, time.perf_counter_ns() - mid
    print(f"UDP state packet ({len(raw)} bytes), per packet: encode + sign {percentiles_us(sign * 1e-9)}")
    print(f"  decode + verify + replay filter {percentiles_us(admit * 1e-9)}")


def udp_round_trip(samples: int) -> None:
    import tempfile
    from pathlib import Path

    from haptics.drivers.protocol import new_key_file

    folder = tempfile.TemporaryDirectory()
    key = new_key_file(Path(folder.name) / "robot.key")
    proc = subprocess.Popen([sys.executable, "-m", "haptics.drivers.loopback", "--key", str(key), "--port", "0"],
                            stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline().rsplit(":", 1)[1])
        driver = UdpDriver(("127.0.0.1", port), key)
        driver.wait_for_state(20.0)
        rtts = []
        for _ in range(samples):
            driver.send(Command.hold())
            seq, sent = driver._sequence, time.perf_counter()
            while driver.controller_ack < seq and time.perf_counter() - sent < 0.1:
                driver.poll()
            rtts.append(time.perf_counter() - sent)
            time.sleep(0.001)
        driver.close()
        print(f"UDP round trip to the loopback controller ({samples} commands): {percentiles_us(rtts)}")
        print("  (includes waiting for the controller's next 1 kHz tick: up to 1000 us by design)")
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        folder.cleanup()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated seconds (ticks / 1000) per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs per figure; medians over runs are printed")
    args = parser.parse_args()
    states = recorded_states(args.seconds)
    compute_only(states, args.repeats)
    stage_medians(states)
    chain_compute(args.seconds, args.repeats)
    with_physics(args.seconds, args.repeats)
    mesh_contact(5000)
    realtime(args.seconds, max(1, args.repeats // 2))
    packet_cost(20000)
    udp_round_trip(1000)


if __name__ == "__main__":
    main()
