"""The `sim` driver: the arm in a MuJoCo scene, stepped on simulated time.

Takes any compiled `MjModel` that contains the arm as `haptics.robot.add_arm` builds it (hinge
joints and position actuators `{prefix}S..T`, body `{prefix}base`, sites `{prefix}flange` and
`{prefix}ft_site`, sensors `{prefix}ft_force`/`{prefix}ft_torque`) plus whatever scene. It plays the
robot controller: velocity commands are integrated into the position actuators' targets (Cartesian
ones through a damped least-squares inverse of MuJoCo's flange Jacobian; a Cartesian pose target
is servoed as a twist proportional to the pose error, capped in speed), and the controller's
model-based gravity/bias compensation is applied as joint forces. A virtual patient pushes on the
handle through `xfrc_applied`. All reported poses and twists are in the arm's base frame.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .base import Command, RobotState

JOINTS = ("S", "L", "E", "U", "R", "B", "T")


def _contiguous(index: np.ndarray):
    """`index` as a slice where its entries are consecutive, else itself."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def damped_solve(jac: np.ndarray, rhs: np.ndarray, damping_sq: float) -> np.ndarray:
    """y of (J J^T + l^2 I) y = rhs (the damped least-squares system, symmetric positive definite)
    by MuJoCo's Cholesky: one small C call each, where `np.linalg.solve` spends microseconds in
    Python around a 6 x 6 LU."""
    damped = jac @ jac.T
    damped.flat[::len(damped) + 1] += damping_sq
    mujoco.mju_cholFactor(damped, 0.0)
    out = np.empty(len(rhs))
    mujoco.mju_cholSolve(out, damped, np.ascontiguousarray(rhs))
    return out


def _id(model, kind, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"model: no {kind.name[6:].lower()} named {name!r} (is the arm added with this prefix?)")
    return i


class SimDriver:
    """Driver over (model, data). `handle_site`: where the virtual patient's force acts
    (default `{prefix}flange`). `dls_damping`: damping (m) of the least-squares Jacobian inverse."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None, prefix: str = "robot/",
                 handle_site: str | None = None, gravity_compensation: bool = True, dls_damping: float = 0.01):
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        obj = mujoco.mjtObj
        joints = [_id(model, obj.mjOBJ_JOINT, f"{prefix}{j}") for j in JOINTS]
        self._qadr = np.array([model.jnt_qposadr[j] for j in joints])
        self._dadr = np.array([model.jnt_dofadr[j] for j in joints])
        self._act = np.array([_id(model, obj.mjOBJ_ACTUATOR, f"{prefix}{j}") for j in JOINTS])
        # the same indices as slices where consecutive (as the arm's are): per physics step a view
        # costs a fraction of fancy indexing
        self._q, self._dof, self._ctrl = _contiguous(self._qadr), _contiguous(self._dadr), _contiguous(self._act)
        self._ctrl_lo, self._ctrl_hi = model.actuator_ctrlrange[self._act].T
        self._base = _id(model, obj.mjOBJ_BODY, f"{prefix}base")
        self._flange = _id(model, obj.mjOBJ_SITE, f"{prefix}flange")
        self._handle = _id(model, obj.mjOBJ_SITE, handle_site or f"{prefix}flange")
        self._handle_body = model.site_bodyid[self._handle]
        force = _id(model, obj.mjOBJ_SENSOR, f"{prefix}ft_force")
        torque = _id(model, obj.mjOBJ_SENSOR, f"{prefix}ft_torque")
        self._force_adr = model.sensor_adr[force]
        self._torque_adr = model.sensor_adr[torque]
        self._wrench_adr = int(self._force_adr) if self._torque_adr == self._force_adr + 3 else None
        self.gravity_compensation, self.dls_damping = gravity_compensation, float(dls_damping)
        self.pose_time_constant_s, self.pose_max_speed = 0.05, 0.25
        self._jac = np.zeros((6, model.nv))  # rows: translational then rotational Jacobian of the flange
        # outputs of MuJoCo calls in read()
        self._quat, self._vel, self._rel, self._offset = np.empty(4), np.empty(6), np.empty((3, 3)), np.empty(3)
        self.patient_wrench_world = np.zeros(6)
        self.stamp = 0
        self.rejected_commands = 0
        self._forward_holding()
        self._servo_damping = self._critical_damping()
        self._sample_q, self._sample_dq = self.data.qpos[self._qadr].copy(), self.data.qvel[self._dadr].copy()
        self._target = self.data.qpos[self._qadr].copy()
        self.data.ctrl[self._act] = self._target
        self._command = Command.hold()

    # --- clock -----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def advance_to(self, t: float) -> None:
        """Integrate physics until simulated time reaches `t` (in whole timesteps)."""
        h = self.model.opt.timestep
        stepped = False
        while self.data.time < t - 0.5 * h:
            self._physics_step()
            stepped = True
        if stepped:
            self.stamp += 1

    def _physics_step(self) -> None:
        m, d, h = self.model, self.data, self.model.opt.timestep
        mode, values = self._command.mode, self._command.values
        rate = None  # no joint rate (hold, or a joint position target)
        if mode == "joint_velocity":
            rate = values
        elif mode == "cartesian_velocity":
            rate = self._joint_rates(values)
        elif mode == "joint_position":
            self._target = values.copy()
        elif mode == "cartesian_position":
            rate = self._joint_rates(self._pose_servo_twist(values))
        target = self._target if rate is None else self._target + rate * h
        self._target = np.minimum(np.maximum(target, self._ctrl_lo), self._ctrl_hi)  # np.clip's definition
        d.ctrl[self._ctrl] = self._target
        # The controller's velocity loop (with the commanded rate fed forward) and its gravity model.
        qvel = d.qvel[self._dof]
        servo = self._servo_damping * ((0.0 - qvel) if rate is None else (rate - qvel))
        d.qfrc_applied[self._dof] = servo + d.qfrc_bias[self._dof] if self.gravity_compensation else servo + 0.0
        self._apply_patient()
        self._sample_q, self._sample_dq = d.qpos[self._q].copy(), qvel.copy()
        mujoco.mj_step(m, d)

    def _critical_damping(self) -> np.ndarray:
        """Per-joint velocity gain that critically damps each position servo (kp from the actuator)
        about the current pose's joint-space inertia."""
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, full)
        inertia = full[self._dadr, self._dadr]
        kp = self.model.actuator_gainprm[self._act, 0]
        return 2.0 * np.sqrt(kp * inertia)

    def _pose_servo_twist(self, pose_base: np.ndarray) -> np.ndarray:
        """Base-frame twist that closes the pose error with time constant `pose_time_constant_s`,
        capped at `pose_max_speed` (m/s, rad/s)."""
        d = self.data
        rot_wb, pos_wb = d.xmat[self._base].reshape(3, 3), d.xpos[self._base]
        pos = rot_wb.T @ (d.site_xpos[self._flange] - pos_wb)
        current = np.empty(4)
        mujoco.mju_mat2Quat(current, (rot_wb.T @ d.site_xmat[self._flange].reshape(3, 3)).reshape(-1))
        target = pose_base[3:] / np.linalg.norm(pose_base[3:])
        conj = current * np.array([1.0, -1.0, -1.0, -1.0])
        err = np.empty(4)
        mujoco.mju_mulQuat(err, target, conj)  # rotation from current to target, base axes
        if err[0] < 0:
            err = -err
        vec_norm = np.linalg.norm(err[1:])
        rotvec = 2.0 * np.arctan2(vec_norm, err[0]) * err[1:] / vec_norm if vec_norm > 1e-12 else np.zeros(3)
        twist = np.concatenate([pose_base[:3] - pos, rotvec]) / self.pose_time_constant_s
        for part in (slice(0, 3), slice(3, 6)):
            norm = np.linalg.norm(twist[part])
            if norm > self.pose_max_speed:
                twist[part] *= self.pose_max_speed / norm
        return twist

    def _joint_rates(self, twist_base: np.ndarray) -> np.ndarray:
        rot = self.data.xmat[self._base].reshape(3, 3)
        v_world = (twist_base.reshape(2, 3) @ rot.T).reshape(-1)  # linear and angular parts to world axes
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self._flange)
        jac = self._jac[:, self._dof]
        return jac.T @ damped_solve(jac, v_world, self.dls_damping ** 2)

    def _apply_patient(self) -> None:
        d, b = self.data, self._handle_body
        f0, f1, f2, t0, t1, t2 = self.patient_wrench_world.tolist()
        (h0, h1, h2), (c0, c1, c2) = d.site_xpos[self._handle].tolist(), d.xipos[b].tolist()
        l0, l1, l2 = h0 - c0, h1 - c1, h2 - c2  # xfrc_applied acts at the body's centre of mass
        d.xfrc_applied[b] = (f0, f1, f2, t0 + (l1 * f2 - l2 * f1), t1 + (l2 * f0 - l0 * f2), t2 + (l0 * f1 - l1 * f0))

    # --- patient -----------------------------------------------------------------------------------
    def set_patient_wrench(self, wrench_world) -> None:
        """The virtual patient's force (N) and torque (N m), world axes, applied at the handle site."""
        w = np.asarray(wrench_world, dtype=float).reshape(-1)
        if w.shape != (6,) or not all(map(math.isfinite, w.tolist())):
            raise ValueError("patient_wrench: must be 6 finite numbers (force N, torque N m, world axes)")
        self.patient_wrench_world = w

    # --- state and commands ---------------------------------------------------------------------------
    def read(self) -> RobotState:
        """The newest sample. MuJoCo's poses, velocities and sensors after `mj_step` belong to the
        state at the start of that step, so the joint values reported are that state's too (a
        consistent sample one physics step old, as a real sensor's is)."""
        d, mju = self.data, mujoco
        rot_wb, rel = d.xmat[self._base], self._rel  # rel: the flange's rotation in the base frame
        mju.mju_mulMatTMat(rel, rot_wb.reshape(3, 3), d.site_xmat[self._flange].reshape(3, 3))
        mju.mju_mat2Quat(self._quat, rel.reshape(-1))
        vel = self._vel  # [angular, linear] in world axes
        mju.mj_objectVelocity(self.model, d, mujoco.mjtObj.mjOBJ_SITE, self._flange, vel, 0)
        sensors = d.sensordata
        if self._wrench_adr is not None:
            wrench = -sensors[self._wrench_adr:self._wrench_adr + 6]  # MuJoCo reports the opposite of the load
        else:
            wrench = -np.concatenate([sensors[self._force_adr:self._force_adr + 3],
                                      sensors[self._torque_adr:self._torque_adr + 3]])
        pos, twist, offset = np.empty(3), np.empty(6), self._offset  # base axes; the twist [linear, angular]
        mju.mju_sub3(offset, d.site_xpos[self._flange], d.xpos[self._base])
        mju.mju_mulMatTVec3(pos, rot_wb, offset)
        mju.mju_mulMatTVec3(twist[:3], rot_wb, vel[3:])
        mju.mju_mulMatTVec3(twist[3:], rot_wb, vel[:3])
        return RobotState(time=float(d.time), q=self._sample_q.copy(), dq=self._sample_dq.copy(), wrench_sensor=wrench,
                          flange_pos=pos, flange_quat=self._quat.copy(), flange_twist=twist, stamp=self.stamp)

    def send(self, command: Command) -> None:
        """Obey `command` until the next one. A command with NaN/inf values is refused: the arm
        holds instead, and `rejected_commands` counts it."""
        if not all(map(math.isfinite, command.values.tolist())):
            self.rejected_commands += 1
            command = Command.hold()
        if command.mode == "hold" and self._command.mode != "hold":
            self._target = self.data.qpos[self._qadr].copy()  # hold where the arm is now
        self._command = command

    def set_joint_positions(self, q) -> None:
        """Place the arm at `q` at rest (for setting a scene up) and hold there."""
        q = np.asarray(q, dtype=float)
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._dadr] = 0.0
        self._target = q.copy()
        self.data.ctrl[self._act] = q
        self._command = Command.hold()
        self._forward_holding()
        self._sample_q, self._sample_dq = q.copy(), np.zeros(len(q))

    def _forward_holding(self) -> None:
        """Forward dynamics with the controller's gravity compensation already applied, so the first
        sample's sensors read a held arm (not one starting to fall)."""
        mujoco.mj_forward(self.model, self.data)
        if self.gravity_compensation:
            self.data.qfrc_applied[self._dadr] = self.data.qfrc_bias[self._dadr]
            mujoco.mj_forward(self.model, self.data)

    def close(self) -> None:
        pass
