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


import mujoco
import numpy as np

from .base import Command, RobotState

JOINTS = ("S", "L", "E", "U", "R", "B", "T")


def damped_solve(jac: np.ndarray, rhs: np.ndarray, damping_sq: float) -> np.ndarray:
    """y of (J J^T + l^2 I) y = rhs (the damped least-squares system, symmetric positive definite)
    by a Cholesky factorisation (MuJoCo's `mju_cholFactor`/`mju_cholSolve`, compiled: the driver's
    physics step uses the same kernel)."""
    from . import _sim_kernels as kernels

    jac = np.ascontiguousarray(jac, dtype=float)
    rhs = np.ascontiguousarray(rhs, dtype=float).reshape(-1)
    if jac.ndim != 2 or rhs.shape != (len(jac),):
        raise ValueError(f"damped_solve: rhs must have one number per Jacobian row ({len(jac)}), got {rhs.size}")
    out = np.empty(len(jac))
    kernels.damped_solve(jac, rhs, float(damping_sq), np.empty(len(jac) ** 2), out)
    return out


def _id(model, kind, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"model: no {kind.name[6:].lower()} named {name!r} (is the arm added with this prefix?)")
    return i


class SimDriver:
    """Driver over (model, data). `handle_site`: where the virtual patient's force acts
    (default `{prefix}flange`). `dls_damping`: damping (m) of the least-squares Jacobian inverse.

    The controller's work between two `mj_step`s and the sample `read()` returns are one compiled
    call each (`haptics.drivers._sim_kernels`) on MjData's arrays and the driver's state in
    preallocated arrays. Neither moves, so each call takes them as one table of addresses, bound
    here (`haptics._kernel_calls.ArrayTable`): 34 arrays numba would otherwise unbox every tick."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData | None = None, prefix: str = "robot/",
                 handle_site: str | None = None, gravity_compensation: bool = True, dls_damping: float = 0.01):
        from .._kernel_calls import entry
        from . import _sim_kernels as kernels

        self._kernels = kernels
        self.model = model
        self.data = data if data is not None else mujoco.MjData(model)
        obj = mujoco.mjtObj
        joints = [_id(model, obj.mjOBJ_JOINT, f"{prefix}{j}") for j in JOINTS]
        self._qadr = np.array([model.jnt_qposadr[j] for j in joints])
        self._dadr = np.array([model.jnt_dofadr[j] for j in joints])
        self._act = np.array([_id(model, obj.mjOBJ_ACTUATOR, f"{prefix}{j}") for j in JOINTS])
        self._base = _id(model, obj.mjOBJ_BODY, f"{prefix}base")
        self._flange = _id(model, obj.mjOBJ_SITE, f"{prefix}flange")
        self._handle = _id(model, obj.mjOBJ_SITE, handle_site or f"{prefix}flange")
        self._handle_body = model.site_bodyid[self._handle]
        force = _id(model, obj.mjOBJ_SENSOR, f"{prefix}ft_force")
        torque = _id(model, obj.mjOBJ_SENSOR, f"{prefix}ft_torque")
        self._force_adr = model.sensor_adr[force]
        self._torque_adr = model.sensor_adr[torque]
        # the kernels' state (layouts in _sim_kernels)
        n = len(JOINTS)
        flange_body = int(model.site_bodyid[self._flange])
        weld = int(model.body_weldid[flange_body])
        chain = set()  # the dofs that move the flange (mj_jac's walk up the dof tree)
        if model.body_dofnum[weld]:
            i = int(model.body_dofadr[weld] + model.body_dofnum[weld] - 1)
            while i >= 0:
                chain.add(i)
                i = int(model.dof_parentid[i])
        k = kernels
        self._idx = np.zeros(k.IDX, dtype=np.int64)
        self._idx[[k.I_BASE, k.I_FLANGE, k.I_FLANGE_BODY, k.I_FLANGE_ROOT, k.I_FLANGE_MOVES, k.I_HANDLE,
                   k.I_HANDLE_BODY, k.I_FORCE, k.I_TORQUE]] = (
            self._base, self._flange, flange_body, model.body_rootid[flange_body], bool(model.body_dofnum[weld]),
            self._handle, self._handle_body, self._force_adr, self._torque_adr)
        self._joints = np.array([self._act, self._qadr, self._dadr, [int(d) in chain for d in self._dadr]],
                                dtype=np.int64)
        self._par = np.zeros(k.PAR)
        self._jpar = np.zeros((5, n))
        self._jpar[k.JP_LO], self._jpar[k.JP_HI] = model.actuator_ctrlrange[self._act].T
        self._servo_damping = self._jpar[k.JP_SERVO]
        self._jstate = np.zeros((3, n))
        self._target, self._sample_q, self._sample_dq = self._jstate[k.JS_TARGET], self._jstate[k.JS_Q], self._jstate[k.JS_DQ]
        self._values = np.zeros(7)  # the command's values
        self._patient = np.zeros(6)  # the patient's wrench, world axes, at the handle
        self._jac = np.zeros((6, n))  # the flange Jacobian's arm columns: translational, then rotational rows
        self._scratch = np.zeros(k.SCRATCH)
        self._out = np.zeros(k.OUT)
        self._samples = tuple(slice(start, start + size) for start, size in (
            (k.O_Q, n), (k.O_DQ, n), (k.O_WRENCH, 6), (k.O_POS, 3), (k.O_QUAT, 4), (k.O_TWIST, 6)))
        self.gravity_compensation, self.dls_damping = gravity_compensation, float(dls_damping)
        self.pose_time_constant_s, self.pose_max_speed = 0.05, 0.25
        self.stamp = 0
        self.rejected_commands = 0
        self._forward_holding()
        self._servo_damping[:] = self._critical_damping()
        self._sample_q[:], self._sample_dq[:] = self.data.qpos[self._qadr], self.data.qvel[self._dadr]
        self._target[:] = self.data.qpos[self._qadr]
        self.data.ctrl[self._act] = self._target
        self._command = Command.hold()
        self._opt = model.opt
        # the step and the read take their arrays as one table each (they never move: MjData's buffers
        # and the state above), the command one call past numba's dispatcher (its types are fixed here)
        self._step_table, self._read_table = self._kernel_tables(self.data)
        self._step, self._read = kernels.physics_step_table, kernels.read_state_table
        self._mode_codes = kernels.MODE_CODES
        self._take_patient_wrench = kernels.take_patient_wrench
        self._accept_args = (self._idx, self._joints, self._jstate, self.data.qpos, self._values)
        self._accept_command = entry(kernels.accept_command, self._values, kernels.HOLD, *(
            a.copy() for a in self._accept_args))
        # compile (or load numba's disk cache) here, not on the first haptic tick: both kernels once,
        # on a scratch MjData and copies of the state
        step, read = self._kernel_tables(mujoco.MjData(model), copy=True)
        kernels.physics_step_table(model.opt.timestep, step.addresses)
        kernels.read_state_table(read.addresses)

    def _kernel_tables(self, data: mujoco.MjData, copy: bool = False):
        """The array tables of `physics_step_table` and `read_state_table`: the state arrays
        (copies with `copy`) and `data`'s arrays, named as in `_sim_kernels.STEP_ARRAYS` and
        `READ_ARRAYS`."""
        from .._kernel_calls import ArrayTable

        k = self._kernels
        state = {"values": self._values, "patient": self._patient, "idx": self._idx, "joints": self._joints,
                 "par": self._par, "jpar": self._jpar, "jstate": self._jstate, "jac": self._jac,
                 "scratch": self._scratch, "out": self._out}
        if copy:
            state = {name: a.copy() for name, a in state.items()}
        return tuple(ArrayTable((state[n] if n in state else getattr(data, n) for n in names), data)
                     for names in (k.STEP_ARRAYS, k.READ_ARRAYS))

    # --- the controller's settings (read by the kernels from their arrays) -------------------------
    @property
    def gravity_compensation(self) -> bool:
        return self._gravity_compensation

    @gravity_compensation.setter
    def gravity_compensation(self, on) -> None:
        self._gravity_compensation = on
        self._idx[self._kernels.I_GRAVITY] = bool(on)

    @property
    def dls_damping(self) -> float:
        return self._dls_damping

    @dls_damping.setter
    def dls_damping(self, damping) -> None:
        self._dls_damping = damping
        self._par[self._kernels.P_DAMPING_SQ] = damping ** 2

    @property
    def pose_time_constant_s(self) -> float:
        return self._par[self._kernels.P_TIME_CONSTANT].item()

    @pose_time_constant_s.setter
    def pose_time_constant_s(self, seconds) -> None:
        self._par[self._kernels.P_TIME_CONSTANT] = seconds

    @property
    def pose_max_speed(self) -> float:
        return self._par[self._kernels.P_MAX_SPEED].item()

    @pose_max_speed.setter
    def pose_max_speed(self, speed) -> None:
        self._par[self._kernels.P_MAX_SPEED] = speed

    # --- clock -----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    def advance_to(self, t: float) -> None:
        """Integrate physics until simulated time reaches `t` (in whole timesteps)."""
        m, d, step, table = self.model, self.data, self._step, self._step_table.addresses
        h = self._opt.timestep
        stepped = False
        while d.time < t - 0.5 * h:
            step(h, table)  # the controller's servo and the patient's push, then the physics
            mujoco.mj_step(m, d)
            stepped = True
        if stepped:
            self.stamp += 1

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
        capped at `pose_max_speed` (m/s, rad/s), from the current kinematics."""
        d, twist = self.data, np.empty(6)
        self._kernels.pose_servo_twist(np.ascontiguousarray(pose_base, dtype=float), self._idx, self._par, d.xpos,
                                       d.xmat, d.site_xpos, d.site_xmat, self._scratch, twist)
        return twist

    def _joint_rates(self, twist_base: np.ndarray) -> np.ndarray:
        """The joint rates the servo gives the base-frame twist, from the current kinematics."""
        d, rates = self.data, np.empty(len(JOINTS))
        self._kernels.joint_rates(np.ascontiguousarray(twist_base, dtype=float), self._idx, self._joints, self._par,
                                  self._jpar, self._jac, self._scratch, rates, d.qpos, d.xmat, d.site_xpos,
                                  d.site_xmat, d.cdof, d.subtree_com)
        return rates

    # --- patient -----------------------------------------------------------------------------------
    def set_patient_wrench(self, wrench_world) -> None:
        """The virtual patient's force (N) and torque (N m), world axes, applied at the handle site."""
        try:  # copied in, in one compiled call, if it is 6 finite numbers
            taken = self._take_patient_wrench(wrench_world, self._patient)
        except TypeError:  # not a float64 vector: as one
            taken = self._take_patient_wrench(np.asarray(wrench_world, dtype=float).reshape(-1), self._patient)
        if not taken:
            raise ValueError("patient_wrench: must be 6 finite numbers (force N, torque N m, world axes)")

    @property
    def patient_wrench_world(self) -> np.ndarray:
        """The patient's wrench (6,) now applied (a copy)."""
        return self._patient.copy()

    @patient_wrench_world.setter
    def patient_wrench_world(self, wrench) -> None:
        self._patient[:] = wrench

    # --- state and commands ---------------------------------------------------------------------------
    def read(self) -> RobotState:
        """The newest sample. MuJoCo's poses, velocities and sensors after `mj_step` belong to the
        state at the start of that step, so the joint values reported are that state's too (a
        consistent sample one physics step old, as a real sensor's is)."""
        self._read(self._read_table.addresses)
        out, (q, dq, wrench, pos, quat, twist) = self._out.copy(), self._samples  # the state's own arrays: parts of a fresh copy
        return RobotState._trusted(float(self.data.time), out[q], out[dq], out[wrench], out[pos], out[quat], out[twist],
                                   self.stamp)

    def send(self, command: Command) -> None:
        """Obey `command` until the next one. A command with NaN/inf values is refused: the arm
        holds instead, and `rejected_commands` counts it."""
        accept, args = self._accept_command, self._accept_args  # (a change to hold holds where the arm is now)
        if not accept(command.values, self._mode_codes[command.mode], *args):
            self.rejected_commands += 1
            command = Command.hold()
            accept(command.values, self._kernels.HOLD, *args)
        self._command = command

    def set_joint_positions(self, q) -> None:
        """Place the arm at `q` at rest (for setting a scene up) and hold there."""
        q = np.asarray(q, dtype=float)
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._dadr] = 0.0
        self._target[:] = q
        self.data.ctrl[self._act] = q
        self._command = Command.hold()
        self._idx[self._kernels.I_MODE] = self._kernels.HOLD
        self._forward_holding()
        self._sample_q[:], self._sample_dq[:] = q, 0.0

    def _forward_holding(self) -> None:
        """Forward dynamics with the controller's gravity compensation already applied, so the first
        sample's sensors read a held arm (not one starting to fall)."""
        mujoco.mj_forward(self.model, self.data)
        if self.gravity_compensation:
            self.data.qfrc_applied[self._dadr] = self.data.qfrc_bias[self._dadr]
            mujoco.mj_forward(self.model, self.data)

    def close(self) -> None:
        pass
