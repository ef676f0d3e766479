"""Teleoperation (thesis ch. 3 and 6): a 6-DOF haptic master (HD2-like) held by the therapist, and
the slave arm at the patient. Position forward (master pose -> slave target pose, with workspace
scaling) and force feedback (the slave's measured contact wrench -> master, with force scaling).

Contact is made stable by two layers: a compliance on the slave (thesis ch. 6: the slave is
commanded at the master-mapped pose moved by a mass-damper-spring driven by the measured contact
wrench; the master feels that spring's force) and a time-domain passivity observer/controller on
the force-feedback port (Hannaford & Ryu 2002). Either alone still oscillates against a stiff,
position-servoed slave at a stiff wall (tests/haptics/control/test_teleop.py shows both).

In simulation both sides exist: the master is a small rigid handle with its own mass and damping,
driven by a scripted therapist hand (a spring-damper pulling the handle along a path), and the slave
follows its target through differential inverse kinematics into joint position commands.
Poses are position (m) + rotation matrix inside, quaternion wxyz at the interfaces.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .admittance import Admittance
from .passivity import PassivityObserver
from .robot.kinematics import FLANGE_FRAME
from .robot.rotations import quat_to_matrix


@dataclass(frozen=True)
class MasterDevice:
    """Parameters of an HD2-like 6-DOF impedance-type master. OUR estimates, not vendor data."""

    mass_kg: float = 0.4  # apparent mass at the handle
    inertia_kg_m2: float = 0.002  # apparent rotational inertia
    damping_n_s_per_m: float = 2.0
    damping_n_m_s_per_rad: float = 0.02
    workspace_half_extents_m: tuple[float, float, float] = (0.2, 0.15, 0.15)
    workspace_stiffness_n_per_m: float = 3000.0  # the device's own soft stop at the edge
    max_force_n: float = 20.0  # actuator limits of the feedback
    max_torque_nm: float = 1.0


class HapticMaster:
    """State of the master handle (pose, twist) relative to its workspace centre."""

    def __init__(self, device: MasterDevice = MasterDevice(), position=(0.0, 0.0, 0.0), quat_wxyz=(1, 0, 0, 0)):
        self.device = device
        self._half = np.asarray(device.workspace_half_extents_m, dtype=float)
        self.position = np.asarray(position, dtype=float).copy()
        self.rotation = quat_to_matrix(quat_wxyz)
        self.velocity = np.zeros(6)  # linear, angular (base axes)
        self.feedback_applied = np.zeros(6)

    def step(self, hand_wrench, feedback_wrench, dt: float) -> None:
        """Advance the handle by dt (semi-implicit Euler) under the hand and the device's motors."""
        d = self.device
        feedback = np.asarray(feedback_wrench, dtype=float).copy()
        _clip_norm(feedback[:3], d.max_force_n)
        _clip_norm(feedback[3:], d.max_torque_nm)
        self.feedback_applied = feedback
        total = np.asarray(hand_wrench, dtype=float) + feedback
        total[:3] += self._workspace_force() - d.damping_n_s_per_m * self.velocity[:3]
        total[3:] -= d.damping_n_m_s_per_rad * self.velocity[3:]
        self.velocity[:3] += dt * total[:3] / d.mass_kg
        self.velocity[3:] += dt * total[3:] / d.inertia_kg_m2
        self.position += dt * self.velocity[:3]
        self.rotation = pin.exp3(dt * self.velocity[3:]) @ self.rotation

    def _workspace_force(self) -> np.ndarray:
        over = np.abs(self.position) - self._half
        return -self.device.workspace_stiffness_n_per_m * np.where(over > 0, np.sign(self.position) * over, 0.0)


class ScriptedHand:
    """A therapist's hand on the master: a spring-damper from the handle to a scripted path.

    path(t) -> (position (3,), quat wxyz or None); with None the hand leaves the orientation free."""

    def __init__(self, path: Callable[[float], tuple], stiffness_n_per_m: float = 400.0,
                 damping_n_s_per_m: float = 15.0, stiffness_n_m_per_rad: float = 2.0,
                 damping_n_m_s_per_rad: float = 0.05):
        self.path = path
        self.k, self.b = stiffness_n_per_m, damping_n_s_per_m
        self.k_rot, self.b_rot = stiffness_n_m_per_rad, damping_n_m_s_per_rad

    def wrench(self, t: float, master: HapticMaster) -> np.ndarray:
        pos, quat = self.path(t)
        out = np.zeros(6)
        out[:3] = self.k * (np.asarray(pos, dtype=float) - master.position) - self.b * master.velocity[:3]
        if quat is not None:
            out[3:] = self.k_rot * pin.log3(quat_to_matrix(quat) @ master.rotation.T)
        out[3:] -= self.b_rot * master.velocity[3:]
        return out


@dataclass(frozen=True)
class TeleopScaling:
    """position_scale: slave metres per master metre; force_scale: master newtons per slave newton
    (torques alike); rotation_slave_master: the master's axes expressed in the slave base frame."""

    position_scale: float = 1.0
    force_scale: float = 1.0
    rotation_slave_master: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class SlaveCompliance:
    """The slave-side admittance of thesis ch. 6 (eq. 6.2 with the master's motion as x_{r,d}):
    M e'' + B e' + K e = F_e, the slave commanded at x_d + e, where x_d is the master-mapped pose and
    F_e the measured contact wrench on the slave tool (base axes). Without it a stiff position
    servo against a stiff wall turns every master motion into a force spike and the loop
    limit-cycles. Per axis (x, y, z, rx, ry, rz) in SI units; `axes` selects which axes are compliant
    (the others follow the master rigidly). Compliant axes need K > 0: the master feels the force
    in that spring, K e, which is the contact wrench low-pass filtered by K/(M s^2 + B s + K) (unit
    gain at rest, so the steady contact force is felt in full). Values are OUR choices (0.5 N/mm,
    damped far past critical so an impact's impulse barely bounces the slave off), not thesis numbers."""

    mass: tuple = (1.0,) * 3 + (0.005,) * 3
    damping: tuple = (600.0,) * 3 + (3.0,) * 3
    stiffness: tuple = (500.0,) * 3 + (5.0,) * 3
    axes: tuple = (True, True, True, False, False, False)


@dataclass(frozen=True)
class PassivityControl:
    """Hannaford & Ryu (2002) time-domain passivity at the master's force-feedback port: the observer
    sums the energy the therapist's hand puts into the teleoperator through the master; whenever the
    sum would go negative (the teleoperator giving back energy it never received) a damper of just
    enough gain, at most `max_damping` (N s/m; N m s/rad on the rotations scaled by
    `rotational_ratio`), is added to the feedback to dissipate it. Keep max_damping * dt / handle mass
    below 1, or the damper itself reverses the handle (300 N s/m on the 0.4 kg master at 1 kHz: 0.75).
    The observer samples force and velocity at the tick, as the paper's does."""

    max_damping_n_s_per_m: float = 300.0
    rotational_ratio: float = 0.01


@dataclass(frozen=True)
class TeleopCommand:
    """One tick's outputs: the slave's target pose and the wrench for the master's motors."""

    slave_position: np.ndarray
    slave_rotation: np.ndarray
    feedback_wrench: np.ndarray  # master axes, force (N) and torque (N m)
    passivity_damping: float = 0.0  # the passivity controller's damper this tick (N s/m), 0 when idle


class Teleoperation:
    """The coupling: anchored at the poses both sides have when `engage` is called.

    Per tick (`step`): the slave's measured contact wrench drives the slave compliance; the spring
    force of the compliance (compliant axes) or the measured wrench (rigid axes) is force-scaled into
    the master's axes, limited to `feedback_limits` (force N, torque N m), and passed through the
    passivity controller; the slave's target is the position-scaled master pose moved by the
    compliance's displacement."""

    def __init__(self, scaling: TeleopScaling = TeleopScaling(), compliance: SlaveCompliance | None = SlaveCompliance(),
                 passivity: PassivityControl | None = PassivityControl(), dt: float = 0.001,
                 feedback_limits: tuple[float, float] | None = None):
        if not (scaling.position_scale > 0 and scaling.force_scale >= 0):
            raise ValueError("scaling: position_scale must be > 0 and force_scale >= 0")
        self.scaling = scaling
        self._r = np.asarray(scaling.rotation_slave_master, dtype=float)
        if self._r.shape != (3, 3) or not np.allclose(self._r @ self._r.T, np.eye(3), atol=1e-9):
            raise ValueError("scaling.rotation_slave_master: must be a 3x3 rotation matrix")
        self.compliance = compliance
        self._admittance = _compliance_admittance(compliance, dt) if compliance is not None else None
        self.passivity = passivity
        if passivity is not None and not (passivity.max_damping_n_s_per_m >= 0 and passivity.rotational_ratio >= 0):
            raise ValueError("passivity: max_damping_n_s_per_m and rotational_ratio must be >= 0")
        self.observer = PassivityObserver(dt)
        self.feedback_limits = feedback_limits
        self.offset = np.zeros(6)  # the compliance's displacement of the slave target (base axes)
        self._anchors = None

    def engage(self, master_pos, master_rot, slave_pos, slave_rot) -> None:
        """Clutch in: from now on, master displacements from here move the slave from its pose."""
        self._anchors = (np.array(master_pos, float), np.array(master_rot, float),
                         np.array(slave_pos, float), np.array(slave_rot, float))
        self.offset = np.zeros(6)
        if self._admittance is not None:
            self._admittance.reset()
        self.observer.reset()

    def step(self, master_pos, master_rot, master_twist, slave_wrench_base) -> TeleopCommand:
        """One tick. master_twist (6,): the master's linear and angular velocity (master axes);
        slave_wrench_base (6,): the environment's wrench on the slave tool (base axes)."""
        wrench = np.asarray(slave_wrench_base, dtype=float)
        felt = wrench.copy()
        if self._admittance is not None:
            self.offset = self._admittance.step(wrench)
            compliant = self._admittance.axes
            felt[compliant] = self._admittance.stiffness[compliant] * self.offset[compliant]
        feedback = self.feedback(felt)
        if self.feedback_limits is not None:
            _clip_norm(feedback[:3], self.feedback_limits[0])
            _clip_norm(feedback[3:], self.feedback_limits[1])
        feedback, alpha = self._passivate(feedback, np.asarray(master_twist, dtype=float))
        position, rotation = self.slave_target(master_pos, master_rot)
        return TeleopCommand(position, rotation, feedback, alpha)

    def slave_target(self, master_pos, master_rot) -> tuple[np.ndarray, np.ndarray]:
        """Position forward: the slave's target position (3,) and rotation (3, 3), including the
        compliance's current displacement."""
        if self._anchors is None:
            raise RuntimeError("engage() the teleoperation before asking for a slave target")
        m_pos, m_rot, s_pos, s_rot = self._anchors
        position = s_pos + self.scaling.position_scale * (self._r @ (np.asarray(master_pos) - m_pos))
        relative = self._r @ (np.asarray(master_rot) @ m_rot.T) @ self._r.T  # master's rotation since engage
        return position + self.offset[:3], pin.exp3(self.offset[3:]) @ relative @ s_rot

    def feedback(self, slave_wrench_base) -> np.ndarray:
        """Force feedback mapping: a wrench on the slave tool, scaled into master axes."""
        w = np.asarray(slave_wrench_base, dtype=float)
        return self.scaling.force_scale * np.concatenate([self._r.T @ w[:3], self._r.T @ w[3:]])

    def _passivate(self, feedback: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, float]:
        """Hannaford-Ryu observer/controller on (-feedback, master twist): the hand's energy into
        the teleoperator; a damper dissipates whatever would make it negative."""
        alpha = 0.0
        if self.passivity is not None:
            predicted = self.observer.energy - self.observer.dt * float(feedback @ twist)
            weights = np.array([1.0] * 3 + [self.passivity.rotational_ratio] * 3)
            dissipation = self.observer.dt * float(twist @ (weights * twist))  # per unit damping gain
            if predicted < 0 and dissipation > 0:
                alpha = min(-predicted / dissipation, self.passivity.max_damping_n_s_per_m)
                feedback = feedback - alpha * weights * twist
        self.observer.update(-feedback, twist)
        return feedback, alpha


def _compliance_admittance(c: SlaveCompliance, dt: float) -> Admittance:
    admittance = Admittance(c.mass, c.damping, c.stiffness, dt=dt, output="position", axes=c.axes)
    if np.any(admittance.stiffness[admittance.axes] <= 0):
        raise ValueError("compliance.stiffness: must be > 0 on every compliant axis (the master feels that spring)")
    return admittance


class DifferentialIK:
    """Joint position commands that bring a pinocchio arm's flange to a target pose, one tick at a
    time: q_cmd += dt * J^+ (gain * error), the error taken at q_cmd (so the command converges to
    the target however the servos lag or sag), clipped to joint speed and position limits. The
    command is a first-order lag of the target (time constant 1/gain, 5 ms by default): any lag
    here adds to the slave's in the teleoperation loop, so it is kept short of the servo's."""

    def __init__(self, model: pin.Model, q0, dt: float = 0.001, gain: float = 200.0,
                 damping_lambda: float = 1e-2, orientation_weight: float = 1.0):
        self.model, self.data = model, model.createData()
        self.fid = model.getFrameId(FLANGE_FRAME)
        self.dt, self.gain = float(dt), float(gain)
        self._lambda2 = damping_lambda**2
        self._w = np.array([1.0, 1.0, 1.0] + [orientation_weight] * 3)
        self._vmax = model.velocityLimit.copy()
        self.reset(q0)

    def reset(self, q0) -> None:
        self.q_cmd = np.array(q0, dtype=float)

    def command(self, target_pos, target_rot) -> np.ndarray:
        """The next joint position command (nq,)."""
        q = self.q_cmd
        jac = pin.computeFrameJacobian(self.model, self.data, q, self.fid, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacement(self.model, self.data, self.fid)
        m = self.data.oMf[self.fid]
        error = np.concatenate([target_pos - m.translation, pin.log3(target_rot @ m.rotation.T)])
        jw = self._w[:, None] * jac
        dq = jw.T @ np.linalg.solve(jw @ jw.T + self._lambda2 * np.eye(6), self._w * (self.gain * error))
        dq = np.clip(dq, -self._vmax, self._vmax)
        self.q_cmd = np.clip(q + self.dt * dq, self.model.lowerPositionLimit, self.model.upperPositionLimit)
        return self.q_cmd.copy()


def _clip_norm(v: np.ndarray, limit: float) -> None:
    norm = np.linalg.norm(v)
    if norm > limit:
        v *= limit / norm
