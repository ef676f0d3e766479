"""The `sim` driver with the redundant arm's self-motion used to stay clear of joint limits.

The SIA5 has seven joints for a six-dimensional flange motion. A real controller's Cartesian
velocity mode spends the spare degree of freedom on something; `SimDriver` spends it on nothing
(the least-squares inverse), so a long admittance-driven session can drift a joint into its limit,
which the safety monitor rightly refuses. Here the joint rates get, in the Jacobian's null space
(damped), a push of each joint in the outer quarters of its range back towards the middle: the flange
moves as commanded and the arm's posture keeps its margins (Liegeois' gradient projection).
"""
from __future__ import annotations

import mujoco
import numpy as np

from .sim import SimDriver


class LimitAvoidingSimDriver(SimDriver):
    """`SimDriver` whose Cartesian commands move the arm's self-motion away from joint limits.
    null_gain: rad/s of self-motion per unit of the normalised limit-distance gradient."""

    def __init__(self, *args, null_gain: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        lo, hi = self.model.jnt_range[[self.model.dof_jntid[d] for d in self._dadr]].T
        self._mid, self._half = (lo + hi) / 2, (hi - lo) / 2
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
        x = (self.data.qpos[self._qadr] - self._mid) / self._half  # -1..1 across each range
        # no push in the middle half of a range; outside it, back towards the middle, growing to the ends
        grad = (-4.0 * self.null_gain) * np.sign(x) * (np.maximum(np.abs(x) - 0.5, 0.0) / 0.5) ** 2
        free = getattr(self, "free_axis", None)
        if free is None and not grad.any():
            return super()._joint_rates(twist_base)
        rot = self.data.xmat[self._base].reshape(3, 3)
        v_world = (twist_base.reshape(2, 3) @ rot.T).reshape(-1)
        mujoco.mj_jacSite(self.model, self.data, self._jac[:3], self._jac[3:], self._flange)
        jac = self._jac[:, self._dadr]
        if isinstance(free, str):  # "all": the position only
            jac, v_world = jac[:3], v_world[:3]
        elif free is not None:  # keep the rotations about two axes across the free one
            axis = self.data.site_xmat[self._flange].reshape(3, 3) @ free
            basis = np.linalg.svd(axis[None])[2][1:]  # (2, 3) orthonormal, across `axis`
            jac = np.vstack([jac[:3], basis @ jac[3:]])
            v_world = np.concatenate([v_world[:3], basis @ v_world[3:]])
        damped = jac @ jac.T
        damped[np.diag_indices(len(damped))] += self.dls_damping ** 2
        return jac.T @ np.linalg.solve(damped, v_world - jac @ grad) + grad
