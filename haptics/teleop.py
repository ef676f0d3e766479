"""Teleoperation (thesis ch. 3 and 6): a 6-DOF haptic master (HD2-like) held by the therapist, and
the slave arm at the patient. Position forward (master pose -> slave target pose, with workspace
scaling) and force feedback (the slave's measured contact wrench -> master, with force scaling).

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

from .robot.kinematics import FLANGE_FRAME, rotation_from_wxyz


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
        self.rotation = rotation_from_wxyz(quat_wxyz)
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
            out[3:] = self.k_rot * pin.log3(rotation_from_wxyz(quat) @ master.rotation.T)
        out[3:] -= self.b_rot * master.velocity[3:]
        return out


@dataclass(frozen=True)
class TeleopScaling:
    """position_scale: slave metres per master metre; force_scale: master newtons per slave newton
    (torques alike); rotation_slave_master: the master's axes expressed in the slave base frame."""

    position_scale: float = 1.0
    force_scale: float = 1.0
    rotation_slave_master: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


class Teleoperation:
    """The coupling: anchored at the poses both sides have when `engage` is called."""

    def __init__(self, scaling: TeleopScaling = TeleopScaling()):
        if not (scaling.position_scale > 0 and scaling.force_scale >= 0):
            raise ValueError("scaling: position_scale must be > 0 and force_scale >= 0")
        self.scaling = scaling
        self._r = np.asarray(scaling.rotation_slave_master, dtype=float)
        if self._r.shape != (3, 3) or not np.allclose(self._r @ self._r.T, np.eye(3), atol=1e-9):
            raise ValueError("scaling.rotation_slave_master: must be a 3x3 rotation matrix")
        self._anchors = None

    def engage(self, master_pos, master_rot, slave_pos, slave_rot) -> None:
        """Clutch in: from now on, master displacements from here move the slave from its pose."""
        self._anchors = (np.array(master_pos, float), np.array(master_rot, float),
                         np.array(slave_pos, float), np.array(slave_rot, float))

    def slave_target(self, master_pos, master_rot) -> tuple[np.ndarray, np.ndarray]:
        """Position forward: the slave's target position (3,) and rotation (3, 3)."""
        if self._anchors is None:
            raise RuntimeError("engage() the teleoperation before asking for a slave target")
        m_pos, m_rot, s_pos, s_rot = self._anchors
        position = s_pos + self.scaling.position_scale * (self._r @ (np.asarray(master_pos) - m_pos))
        relative = self._r @ (np.asarray(master_rot) @ m_rot.T) @ self._r.T  # master's rotation since engage
        return position, relative @ s_rot

    def feedback(self, slave_wrench_base) -> np.ndarray:
        """Force feedback: the environment's wrench on the slave tool, scaled into master axes."""
        w = np.asarray(slave_wrench_base, dtype=float)
        return self.scaling.force_scale * np.concatenate([self._r.T @ w[:3], self._r.T @ w[3:]])


class DifferentialIK:
    """Joint position commands that bring a pinocchio arm's flange to a target pose, one tick at a
    time: q_cmd += dt * J^+ (gain * error), the error taken at q_cmd (so the command converges to
    the target however the servos lag or sag), clipped to joint speed and position limits."""

    def __init__(self, model: pin.Model, q0, dt: float = 0.001, gain: float = 50.0,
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
