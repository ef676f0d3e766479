"""The `sim` driver with the redundant arm's self-motion used to stay clear of joint limits.

The SIA5 has seven joints for a six-dimensional flange motion. A real controller's Cartesian
velocity mode spends the spare degree of freedom on something; `SimDriver` spends it on nothing
(the least-squares inverse), so a long admittance-driven session can drift a joint into its limit,
which the safety monitor rightly refuses. Here the joint rates get, in the Jacobian's null space
(damped), a push of each joint in the outer quarters of its range back towards the middle: the flange
moves as commanded and the arm's posture keeps its margins (Liegeois' gradient projection).
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .sim import SimDriver, damped_solve


class LimitAvoidingSimDriver(SimDriver):
    """`SimDriver` whose Cartesian commands move the arm's self-motion away from joint limits.
    null_gain: rad/s of self-motion per unit of the normalised limit-distance gradient."""

    def __init__(self, *args, null_gain: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        lo, hi = self.model.jnt_range[[self.model.dof_jntid[d] for d in self._dadr]].T
        self._mid, self._half = (lo + hi) / 2, (hi - lo) / 2
        self._mid_list, self._half_list = self._mid.tolist(), self._half.tolist()
        self.null_gain = float(null_gain)
        self.free_axis = None

    def set_free_rotation(self, axis_flange) -> None:
        """Leave the rotation about `axis_flange` (a flange-frame direction, e.g. its approach axis
        for a hanging load, a roller's spin axis) to the arm's self-motion: commands no longer hold
        it, and the joints use the freedom to keep their margins. "all": only the flange's position is
        held (a load that hangs the same however the hand turns). None: hold all six."""
        if axis_flange is None or isinstance(axis_flange, str):
            if axis_flange not in (None, "all"):
                raise ValueError("free rotation: must be a 3-vector, 'all' or None")
            self.free_axis = axis_flange
        else:
            self.free_axis = np.asarray(axis_flange, float) / np.linalg.norm(axis_flange)

    def _joint_rates(self, twist_base: np.ndarray) -> np.ndarray:
        """Damped least squares on the task rows (all six, or five with a free rotation) with the
        limit push in their null space, as one solve: J^T (J J^T + l^2 I)^-1 (v - J g) + g."""
        grad = self._limit_push()
        free = getattr(self, "free_axis", None)
        if free is None and grad is None:
            return super()._joint_rates(twist_base)
        d = self.data
        rot = d.xmat[self._base].reshape(3, 3)
        v_world = (twist_base.reshape(2, 3) @ rot.T).reshape(-1)
        mujoco.mj_jacSite(self.model, d, self._jac[:3], self._jac[3:], self._flange)
        jac = self._jac[:, self._dof]
        if isinstance(free, str):  # "all": the position only
            jac, v_world = jac[:3], v_world[:3]
        elif free is not None:  # keep the rotations about two axes across the free one
            basis = perpendicular_basis(d.site_xmat[self._flange].reshape(3, 3) @ free)
            rows = np.empty((5, jac.shape[1]))
            rows[:3] = jac[:3]
            np.matmul(basis, jac[3:], out=rows[3:])
            jac = rows
            v_world = np.concatenate([v_world[:3], basis @ v_world[3:]])
        if grad is None:  # no push: J g = 0 and + g changes nothing
            return jac.T @ damped_solve(jac, v_world, self.dls_damping ** 2)
        return jac.T @ damped_solve(jac, v_world - jac @ grad, self.dls_damping ** 2) + grad

    def _limit_push(self) -> np.ndarray | None:
        """The joints' push (7,) back from the outer quarters of their ranges, None when all are in
        their middle halves: -4 gain sign(x) ((|x| - 1/2) / (1/2))^2 with x = -1..1 across a range."""
        q = self.data.qpos[self._q].tolist()
        push, c = None, -4.0 * self.null_gain
        for i, (qi, mid, half) in enumerate(zip(q, self._mid_list, self._half_list)):
            x = (qi - mid) / half
            over = abs(x) - 0.5
            if not over <= 0.0:  # (a NaN pushes NaN, as before)
                if push is None:
                    push = [0.0] * len(q)
                s = over / 0.5
                push[i] = (c if x > 0 else -c) * (s * s)
        return None if push is None else np.array(push)


def perpendicular_basis(axis) -> np.ndarray:
    """Rows (2, 3): an orthonormal basis of the plane across the unit vector `axis`, in closed form
    (Duff et al. 2017, "Building an orthonormal basis, revisited"); the span an SVD of the 1 x 3
    `axis` gives, without the SVD."""
    x, y, z = (float(c) for c in axis)
    sign = math.copysign(1.0, z)
    a = -1.0 / (sign + z)
    b = x * y * a
    return np.array([[1.0 + sign * x * x * a, sign * b, -sign * x], [b, sign + y * y * a, -y]])
