"""Acceptance (issue 3): in simulation a 2 N/mm wall rendered at 1 kHz with admittance control of
the arm is passive and penetration stays under 5 mm at a 0.1 m/s approach.

The arm (MuJoCo, `SimDriver`) holds a 0.3 kg handle; a virtual wall (a plane geom of the scene, not
colliding, rendered through the proxy model) stands 25 mm ahead of it. A virtual hand - a spring
and damper to a reference moving toward the wall at 0.1 m/s and stopping 20 mm behind the wall
surface - pushes the handle through `xfrc_applied`. The wrist sensor's reading goes through
`haptics.WrenchProcessor`, the wall's force is added, `haptics.Admittance` turns the sum into a
flange velocity, the safety monitor passes it and the driver executes it.
"""
import mujoco
import numpy as np
import pytest

from haptics.admittance import Admittance
from haptics.contact import ContactMaterial, ContactRenderer, Tool
from haptics.drivers.sim import SimDriver
from haptics.forces import ToolLoad, WrenchProcessing, WrenchProcessor
from haptics.loop import HapticLoop
from haptics.passivity import passivity_margin
from haptics.robot import SIA5, add_arm, add_handle
from haptics.safety import SafetyLimits, SafetyMonitor

Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
HANDLE_OFFSET = np.array([0.0, 0.0, 0.05])  # flange frame
HANDLE_MASS = 0.3
WALL_K = 2000.0  # 2 N/mm
WALL_B = 10.0
ADMITTANCE_B = 30.0  # N s/m translational
APPROACH = 0.1  # m/s
HAND_K, HAND_B = 300.0, 20.0


def wall_scene(wall_x: float):
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    flange = add_arm(spec, spec.worldbody)
    add_handle(flange, HANDLE_OFFSET, HANDLE_MASS)
    # The wall's face at x = wall_x, solid beyond it: a plane whose +z (outward) points to -x.
    spec.worldbody.add_geom(name="task/wall", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.5, 0.5, 0.01],
                            pos=[wall_x, 0, 0.4], quat=[np.cos(-np.pi / 4), 0, np.sin(-np.pi / 4), 0],
                            contype=0, conaffinity=0)
    return spec.compile()


def start_x() -> float:
    model = wall_scene(10.0)
    driver = SimDriver(model, handle_site="handle")
    driver.set_joint_positions(Q0)
    return float(driver.data.site_xpos[handle_site(model)][0])


def handle_site(model) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "handle")


@pytest.fixture(scope="module")
def run():
    x0 = start_x()
    wall_x = x0 + 0.025
    model = wall_scene(wall_x)
    driver = SimDriver(model, handle_site="handle")
    driver.set_joint_positions(Q0)
    data = driver.data
    renderer = ContactRenderer.from_model(model, data, "task/", ContactMaterial(WALL_K, WALL_B), dt=0.001,
                                          device_damping=ADMITTANCE_B, tool=Tool(offset_m=tuple(HANDLE_OFFSET)))
    admittance = Admittance(mass=[1.0, 1.0, 1.0, 0.1, 0.1, 0.1], damping=[ADMITTANCE_B] * 3 + [2.0] * 3,
                            dt=0.001, output="velocity", axes=[1, 1, 1, 0, 0, 0])
    processor = WrenchProcessor(WrenchProcessing(tool=ToolLoad(HANDLE_MASS, tuple(HANDLE_OFFSET))))
    safety = SafetyMonitor(SafetyLimits.for_arm(SIA5, ramp_time_s=0.05))
    loop = HapticLoop(driver, admittance, safety, renderer, processor, command_rate_hz=1000.0)
    handle_id = handle_site(model)
    hold = data.site_xpos[handle_id].copy()
    log = {"t": [], "x": [], "v": [], "hand": [], "contact": []}

    def hand(t):
        x, v = data.site_xpos[handle_id], loop.renderer.tool_state.velocity
        ref = hold.copy()
        ref[0] = min(hold[0] + APPROACH * t, wall_x + 0.02)
        v_ref = np.array([APPROACH if ref[0] < wall_x + 0.02 else 0.0, 0, 0])
        force = HAND_K * (ref - x) + HAND_B * (v_ref - v)
        driver.set_patient_wrench([*force, 0, 0, 0])
        log["t"].append(t)
        log["x"].append(x[0])
        log["v"].append(v[0])
        log["hand"].append(force[0])
        log["contact"].append(loop.contact_wrench[0])

    loop.scheduler.add("hand", 1000.0, hand)
    safety.enable(0.0)
    loop.run(1.5)
    return loop, wall_x, {k: np.asarray(v) for k, v in log.items()}


def test_the_wall_is_within_colgates_bound():
    assert passivity_margin(WALL_K, WALL_B, 0.001, ADMITTANCE_B) > 0


def test_approach_is_at_0_1_m_per_s(run):
    loop, wall_x, log = run
    first_contact = np.argmax(log["contact"] < 0)
    assert first_contact > 0, "the tool never reached the wall"
    assert log["v"][first_contact - 5] == pytest.approx(APPROACH, rel=0.05)


def test_penetration_stays_under_5_mm_and_settles_at_hookes_law(run):
    loop, wall_x, log = run
    penetration = np.maximum(log["x"] - wall_x, 0.0)
    assert 0.001 < penetration.max() < 0.005
    # At rest against the wall the rendered force balances the hand: F = K * depth.
    assert log["contact"][-1] == pytest.approx(-log["hand"][-1], rel=0.02)
    assert -log["contact"][-1] == pytest.approx(WALL_K * penetration[-1], rel=0.02)
    assert loop.safety.tripped is None


def test_observed_energy_is_never_negative(run):
    loop, wall_x, log = run
    noise = 1e-6  # J
    assert loop.contact_observer.samples == 1500
    assert loop.contact_observer.min_energy > -noise
    assert loop.hand_observer.min_energy > -noise
    assert loop.contact_observer.energy > 0.001  # the wall did store energy (K d^2 / 2 ~ 7 mJ)
