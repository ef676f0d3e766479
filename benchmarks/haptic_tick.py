"""Speed of the 1 kHz haptic chain.

    python benchmarks/haptic_tick.py [--seconds 3]

Prints:
- compute of wrench processing + contact + admittance + safety alone (the issue's p99 <= 100 us goal);
- per-tick compute of the chain (sensor read from MuJoCo, wrench processing, contact rendering
  against a wall, admittance, safety, command), physics excluded, p50/p99/max, in simulated mode;
- the same tick with the MuJoCo physics step included, and the sim's real-time factor;
- real-time mode: lateness of the 1 kHz ticks p50/p99/max over a few seconds;
- UDP round trip to the loopback controller process (command sent -> first state acknowledging it).
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time

import mujoco
import numpy as np

from haptics import (Admittance, Command, ContactMaterial, ContactRenderer, HapticLoop, SafetyLimits, SafetyMonitor,
                     Tool, ToolLoad, WrenchProcessing, WrenchProcessor)
from haptics.drivers.sim import SimDriver
from haptics.drivers.udp import UdpDriver
from haptics.robot import SIA5, add_arm

Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
HANDLE = (0.0, 0.0, 0.05)


def wall_session():
    """The arm with a 0.3 kg handle and a wall 10 mm ahead; a constant 4 N push into it."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    flange = add_arm(spec, spec.worldbody)
    handle = flange.add_body(name="handle", pos=list(HANDLE))
    handle.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0], mass=0.3, contype=0, conaffinity=0)
    handle.add_site(name="handle")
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


def chain_compute(seconds: float) -> None:
    """Time the chain alone: physics is stepped outside the timed region."""
    loop, driver = wall_session()
    sched = loop.scheduler
    n = int(seconds * 1000)
    times = np.empty(n)
    for i in range(n):
        t = sched.time
        driver.advance_to(t)  # physics, not timed
        start = time.perf_counter()
        loop.haptic_tick(t)  # (its advance_to is now a no-op) read, process, render, admittance
        loop.command_tick(t)  # safety, command
        times[i] = time.perf_counter() - start
        sched.tick += 1
    print(f"chain per tick (read+wrench+contact+admittance+safety+command): {percentiles_us(times)}")
    print(f"  wall contact reached: {loop.renderer.in_contact}, safety: {loop.safety.tripped or 'ok'}")


def compute_only(seconds: float) -> None:
    """The issue's figure: wrench processing + contact + admittance + safety on recorded states."""
    from haptics import SafetyInput
    from haptics.contact import rotation_matrix

    loop, driver = wall_session()
    states = []
    for i in range(int(seconds * 1000)):
        loop.scheduler.step()
        states.append(driver.read())
    loop, _ = wall_session()
    times = np.empty(len(states))
    for i, s in enumerate(states):
        t = i * 0.001
        start = time.perf_counter()
        hand = loop.wrench_processor.step(s.wrench_sensor, rotation_matrix(s.flange_quat))
        contact = loop.renderer.render(s.flange_pos, s.flange_quat, s.flange_twist)
        v = loop.admittance.step(hand + contact)
        loop.safety.check(t, Command.cartesian_velocity(v), SafetyInput(hand, s.flange_pos, s.flange_twist, s.q, s.dq, s.stamp))
        times[i] = time.perf_counter() - start
    print(f"compute only (wrench processing+contact+admittance+safety):     {percentiles_us(times)}  (goal p99 <= 100 us)")


def with_physics(seconds: float) -> None:
    loop, _ = wall_session()
    n = int(seconds * 1000)
    times = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        loop.scheduler.step()
        times[i] = time.perf_counter() - start
    print(f"tick incl. MuJoCo physics (1 ms step):                             {percentiles_us(times)}")
    print(f"sim real-time factor: {seconds / times.sum():.1f}x ({seconds:g} s simulated in {times.sum():.2f} s)")


def realtime(seconds: float) -> None:
    loop, _ = wall_session()
    report = loop.run(seconds, realtime=True)
    print(f"real-time mode, {seconds:g} s at 1 kHz: lateness p50 {report.p50_s * 1e6:.0f} us, "
          f"p99 {report.p99_s * 1e6:.0f} us, max {report.max_s * 1e6:.0f} us, {report.overruns} ticks > 1 ms late")


def udp_round_trip(samples: int) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "haptics.drivers.loopback", "--port", "0"], stdout=subprocess.PIPE,
                            text=True)
    try:
        port = int(proc.stdout.readline().rsplit(":", 1)[1])
        driver = UdpDriver(("127.0.0.1", port))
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    compute_only(args.seconds)
    chain_compute(args.seconds)
    with_physics(args.seconds)
    realtime(args.seconds)
    udp_round_trip(1000)


if __name__ == "__main__":
    main()
