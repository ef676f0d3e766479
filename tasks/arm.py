"""The arm for scripted runs: IK of tool frames at the task's base pose (pinocchio), position
actuator commands within the joints' speed limits, and joint-space moves and paths between tool
frames. Indices come from the compiled scene's ids (`CompiledScene.ids`)."""

from __future__ import annotations

import math

import numpy as np

from tasks.frames import matrix_to_quat, pose_matrix

WAYPOINT_SPACING_M = 0.02


class Arm:
    """IK for the arm at its base pose, and the joint/actuator indices of the compiled model."""

    def __init__(self, scene, model=None):
        from haptics.robot import SIA5, build_pinocchio

        self.names = list(SIA5.joint_names)
        self.pin = build_pinocchio(SIA5)
        self.base_inv = np.linalg.inv(scene.resolved.base)
        ids = scene.ids
        self.qadr, self.dadr, self.act = ids.arm_qpos, ids.arm_dof, ids.arm_actuators
        self.tcp, _ = scene.resolved.tool_point
        self.speed_limits = np.asarray(SIA5.velocity_limits, float)

    def solve(self, tool_world: np.ndarray, q0=None, posture=None):
        """Joint angles putting the tool's working point at `tool_world` (4x4), or None; with
        `posture`, the solution nearest it (see `haptics.robot.inverse_kinematics`)."""
        from haptics.robot import inverse_kinematics

        flange = self.base_inv @ tool_world @ np.linalg.inv(self.tcp)
        fit = inverse_kinematics(self.pin, flange[:3, 3], matrix_to_quat(flange[:3, :3]), q0=q0,
                                 restarts=2 if q0 is not None and posture is None else 8, posture=posture)
        return fit.q if fit.success else None

    def track(self, tool_world: np.ndarray, q_prev: np.ndarray, iterations: int = 30, tol: float = 1e-4,
              fallback: bool = True):
        """Joint angles near `q_prev` for a nearby target: damped least squares on pinocchio's
        Jacobian (much cheaper than a global solve along a dense path); when it does not converge,
        falls back to `solve`, or with `fallback=False` returns its nearest attempt."""
        import pinocchio as pin

        from haptics.robot.kinematics import FLANGE_FRAME

        flange = self.base_inv @ tool_world @ np.linalg.inv(self.tcp)
        data, fid = self._pin_data(), self.pin.getFrameId(FLANGE_FRAME)
        lo, hi = self.pin.lowerPositionLimit, self.pin.upperPositionLimit
        q = np.array(q_prev, dtype=float)
        for _ in range(iterations):
            pin.framesForwardKinematics(self.pin, data, q)
            current = data.oMf[fid]
            err = np.concatenate([flange[:3, 3] - current.translation,
                                  current.rotation @ pin.log3(current.rotation.T @ flange[:3, :3])])
            if np.linalg.norm(err[:3]) < tol and np.linalg.norm(err[3:]) < 10 * tol:
                return q
            jac = pin.computeFrameJacobian(self.pin, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            dq = jac.T @ np.linalg.solve(jac @ jac.T + 1e-4 * np.eye(6), err)
            q = np.clip(q + dq, lo, hi)
        return self.solve(tool_world, q_prev) if fallback else q

    def _pin_data(self):
        if not hasattr(self, "_data"):
            self._data = self.pin.createData()
        return self._data  # one per arm: the scripted patient's paths reuse it

    def solve_any_turn(self, tool_world: np.ndarray, q0=None, near=None):
        """As `solve`, letting the tool turn about its approach axis (eighth turns up to 135 deg):
        the first turn that solves, or with `near` (joint angles, e.g. the arm's home) the solution
        of any turn nearest `near`, so the arm gets there with the least motion."""
        found = []
        for k in range(4):
            turn = pose_matrix([0, 0, 0], [math.cos(math.pi * k / 4), 0, 0, math.sin(math.pi * k / 4)])
            q = self.solve(tool_world @ turn, q0, posture=near)
            if q is not None:
                if near is None:
                    return q, turn
                found.append((float(np.linalg.norm(q - near)), k, q, turn))
        if found:
            _, _, q, turn = min(found, key=lambda item: item[:2])
            return q, turn
        return None, np.eye(4)

    def home(self, data) -> np.ndarray:
        """The arm's joint angles in `data` (at the start of a run: the task's home keyframe)."""
        return data.qpos[self.qadr].copy()

    def command(self, model, data, q) -> None:
        """Set the position actuators' targets to `q`, moving each at most its joint's speed limit
        per step from the last targets (a path that asks for more lags behind, never jumps)."""
        previous = data.ctrl[self.act]
        most = self.speed_limits * model.opt.timestep
        data.ctrl[self.act] = previous + np.clip(np.asarray(q) - previous, -most, most)

    def teleport(self, data, q) -> None:
        data.qpos[self.qadr] = q
        data.qvel[self.dadr] = 0.0
        data.ctrl[self.act] = q


APPROACH_SPEED_SHARE = 0.5  # the move from home to a script's first pose peaks at this share of each joint's speed limit
MIN_APPROACH_S = 0.2


class JointMove:
    """A smooth (minimum-jerk) joint-space move from `q_from` to `q_to` starting at time `start`,
    as long as needed for no joint to pass `APPROACH_SPEED_SHARE` of its speed limit."""

    PEAK_OVER_MEAN = 1.875  # a minimum-jerk profile's peak speed over its mean speed

    def __init__(self, q_from, q_to, speed_limits, start: float = 0.0):
        self.q_from, self.q_to = np.asarray(q_from, float), np.asarray(q_to, float)
        delta = np.abs(self.q_to - self.q_from)
        slowest = float(np.max(delta / (APPROACH_SPEED_SHARE * np.asarray(speed_limits, float))))
        self.start = start
        self.duration = max(MIN_APPROACH_S, self.PEAK_OVER_MEAN * slowest)
        self.end = start + self.duration

    def target(self, t: float) -> np.ndarray:
        s = min(max((t - self.start) / self.duration, 0.0), 1.0)
        blend = s ** 3 * (10 - 15 * s + 6 * s * s)
        return self.q_from + blend * (self.q_to - self.q_from)


class JointPath:
    """Joint targets along timed waypoints (linear in joint space between them), solved lazily."""

    def __init__(self, arm: Arm, poses: list[np.ndarray], times: list[float], q_start):
        self.arm, self.poses, self.times = arm, poses, np.asarray(times)
        self.qs = [q_start]

    def target(self, t: float):
        i = int(np.searchsorted(self.times, t, side="right"))
        while len(self.qs) <= min(i, len(self.poses) - 1):
            q = self.arm.track(self.poses[len(self.qs)], self.qs[-1])
            self.qs.append(self.qs[-1] if q is None else q)
        if i >= len(self.poses):
            return self.qs[-1]
        a = (t - self.times[i - 1]) / max(self.times[i] - self.times[i - 1], 1e-9)
        return (1 - a) * self.qs[i - 1] + a * self.qs[i]


def timed(points: list[np.ndarray], speed: float, start: float = 0.0) -> list[float]:
    times = [start]
    for a, b in zip(points, points[1:]):
        times.append(times[-1] + max(np.linalg.norm(b[:3, 3] - a[:3, 3]) / speed, 1e-3))
    return times


def densify(frames: list[np.ndarray], spacing: float) -> list[np.ndarray]:
    out = [frames[0]]
    for a, b in zip(frames, frames[1:]):
        n = max(1, int(math.ceil(np.linalg.norm(b[:3, 3] - a[:3, 3]) / spacing)))
        for k in range(1, n + 1):
            f = b.copy()
            f[:3, 3] = a[:3, 3] + (b[:3, 3] - a[:3, 3]) * k / n
            out.append(f)
    return out


# ---------------------------------------------------------------- virtual patients


def densify_timed(poses: list[np.ndarray], times: list[float], spacing: float):
    """Poses at most `spacing` apart (positions interpolated, orientation of the later pose), with
    their times interpolated alike."""
    dense, dense_t = [poses[0]], [times[0]]
    for (a, ta), (b, tb) in zip(zip(poses, times), zip(poses[1:], times[1:])):
        n = max(1, int(math.ceil(np.linalg.norm(b[:3, 3] - a[:3, 3]) / spacing)))
        for k in range(1, n + 1):
            f = b.copy()
            f[:3, 3] = a[:3, 3] + (b[:3, 3] - a[:3, 3]) * k / n
            dense.append(f)
            dense_t.append(ta + (tb - ta) * k / n)
    return dense, dense_t
