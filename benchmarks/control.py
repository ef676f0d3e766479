"""Per-step cost of the control code that runs in the 1 kHz loop, and of an IK solve.

Run: python benchmarks/control.py   (prints median and p99 per call, in microseconds)
"""
from __future__ import annotations

import time

import numpy as np

from haptics import (
    Admittance,
    DifferentialIK,
    HapticMaster,
    PinocchioArm,
    ScriptedHand,
    TDEImpedance,
    Teleoperation,
    ToolLoad,
    WrenchProcessing,
    WrenchProcessor,
)
from haptics.robot import SIA5, build_pinocchio, flange_pose, inverse_kinematics


def _time_calls(fn, n: int) -> np.ndarray:
    times = np.empty(n)
    for i in range(n):
        start = time.perf_counter()
        fn(i)
        times[i] = time.perf_counter() - start
    return times * 1e6


def _report(name: str, us: np.ndarray) -> None:
    print(f"{name:<44} p50 {np.percentile(us, 50):9.1f} us   p99 {np.percentile(us, 99):9.1f} us   (n={len(us)})")


def main() -> None:
    rng = np.random.default_rng(0)
    wrenches = rng.normal(scale=10.0, size=(20_000, 6))

    adm = Admittance.from_preset("ch7_painting")
    _report("Admittance.step (6 axes, velocity)", _time_calls(lambda i: adm.step(wrenches[i]), 20_000))
    adm5 = Admittance.from_preset("ch5_drawer")
    _report("Admittance.step (6 axes, position, ch. 5)", _time_calls(lambda i: adm5.step(wrenches[i]), 20_000))

    proc = WrenchProcessor(WrenchProcessing(tool=ToolLoad(1.0, (0.0, 0.0, 0.05)), filter="butterworth",
                                            filter_order=2, deadband_n=0.5, deadband_nm=0.05, saturation_n=150.0))
    rot = np.eye(3)
    proc.tare(np.zeros(6), rot)
    _report("WrenchProcessor.step (Butterworth 2nd order)", _time_calls(lambda i: proc.step(wrenches[i], rot), 20_000))

    model = build_pinocchio()
    q0 = np.array([1.07, 0.8, 0.03, -0.92, 0.02, -0.39, 0.1])
    pos, quat = flange_pose(model, model.createData(), q0)
    qs = q0 + rng.normal(scale=0.01, size=(5_000, 7))
    dqs = rng.normal(scale=0.1, size=(5_000, 7))
    tde3 = TDEImpedance.from_preset(PinocchioArm(model), "ch4_reproduction")
    _report("TDEImpedance.step (7-DOF, 3-D task)", _time_calls(lambda i: tde3.step(qs[i], dqs[i], wrenches[i, :3], pos), 5_000))
    tde6 = TDEImpedance.from_preset(PinocchioArm(model, orientation=True), "ch4_reproduction")
    _report("TDEImpedance.step (7-DOF, 6-D task)",
            _time_calls(lambda i: tde6.step(qs[i], dqs[i], wrenches[i], (pos, quat)), 5_000))

    _report("teleoperation tick (coupling + master + IK)", _teleop_ticks(model, q0, pos, quat, wrenches))
    teleop = _engaged_teleop(HapticMaster(), pos, quat)
    _report("Teleoperation.step (compliance + passivity)",
            _time_calls(lambda i: teleop.step(np.zeros(3), np.eye(3), np.zeros(6), wrenches[i]), 20_000))

    targets = [flange_pose(model, model.createData(), q) for q in rng.uniform(SIA5.lower, SIA5.upper, size=(40, 7))]
    results = []
    ik_us = _time_calls(lambda i: results.append(inverse_kinematics(model, *targets[i], seed=i)), len(targets))
    _report("inverse_kinematics (full pose, restarts)", ik_us)
    print(f"{'':<44} solved {sum(r.success for r in results)}/{len(results)} random reachable poses")


def _engaged_teleop(master: HapticMaster, pos, quat) -> Teleoperation:
    from haptics.robot.rotations import quat_to_matrix

    teleop = Teleoperation(feedback_limits=(20.0, 1.0))
    teleop.engage(master.position, master.rotation, pos, quat_to_matrix(quat))
    return teleop


def _teleop_ticks(model, q0, pos, quat, wrenches) -> np.ndarray:
    """One haptic tick of teleoperation without the physics: the coupling (slave compliance, force
    scaling, passivity controller), the master's step under the scripted hand, and the slave's IK."""
    master = HapticMaster()
    hand = ScriptedHand(lambda t: (np.array([0.02 * np.sin(t), 0.0, 0.0]), (1.0, 0.0, 0.0, 0.0)))
    teleop, ik = _engaged_teleop(master, pos, quat), DifferentialIK(model, q0)
    small = 0.05 * wrenches

    def tick(i: int) -> None:
        out = teleop.step(master.position, master.rotation, master.velocity, small[i])
        master.step(hand.wrench(i * 0.001, master), out.feedback_wrench, 0.001)
        ik.command(out.slave_position, out.slave_rotation)

    return _time_calls(tick, 5_000)


if __name__ == "__main__":
    main()
