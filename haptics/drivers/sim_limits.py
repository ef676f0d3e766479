"""The `sim` driver with the redundant arm's self-motion used to stay clear of joint limits.

The SIA5 has seven joints for a six-dimensional flange motion. A real controller's Cartesian
velocity mode spends the spare degree of freedom on something; `SimDriver` spends it on nothing
(the least-squares inverse), so a long admittance-driven session can drift a joint into its limit,
which the safety monitor rightly refuses. Here the joint rates get, in the Jacobian's null space
(damped), a push of each joint in the outer quarters of its range back towards the middle: the flange
moves as commanded and the arm's posture keeps its margins (Liegeois' gradient projection).
"""
from __future__ import annotations

import numpy as np

from .sim import SimDriver


class LimitAvoidingSimDriver(SimDriver):
    """`SimDriver` whose Cartesian commands move the arm's self-motion away from joint limits.
    null_gain: rad/s of self-motion per unit of the normalised limit-distance gradient."""

    def __init__(self, *args, null_gain: float = 2.0, **kwargs):
        super().__init__(*args, **kwargs)
        lo, hi = self.model.jnt_range[[self.model.dof_jntid[d] for d in self._dadr]].T
        self._mid, self._half = (lo + hi) / 2, (hi - lo) / 2
        self.null_gain = float(null_gain)

    def _joint_rates(self, twist_base: np.ndarray) -> np.ndarray:
        rates = super()._joint_rates(twist_base)  # also fills self._jac at the current pose
        if self.null_gain == 0:
            return rates
        jac = self._jac[:, self._dadr]
        x = (self.data.qpos[self._qadr] - self._mid) / self._half  # -1..1 across each range
        # no pull in the middle half of a range; outside it, back towards the middle, growing to the ends
        grad = -np.sign(x) * (np.maximum(np.abs(x) - 0.5, 0.0) / 0.5) ** 2 * 4.0
        damped = jac @ jac.T
        damped[np.diag_indices(6)] += self.dls_damping ** 2
        null = grad - jac.T @ np.linalg.solve(damped, jac @ grad)
        return rates + self.null_gain * null
