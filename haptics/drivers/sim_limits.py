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
    null_gain: rad/s of self-motion per unit of the normalised limit-distance gradient.

    The joint rates are `SimDriver`'s compiled servo with the limit push and the free rotation
    switched on: J^T (J J^T + l^2 I)^-1 (v - J g) + g on the task rows (all six, or five with a
    free rotation axis, or the position only), g the push of `_limit_push`."""

    def __init__(self, *args, null_gain: float = 1.0, **kwargs):
        super().__init__(*args, **kwargs)
        k = self._kernels
        lo, hi = self.model.jnt_range[[self.model.dof_jntid[d] for d in self._dadr]].T
        self._mid, self._half = self._jpar[k.JP_MID], self._jpar[k.JP_HALF]
        self._mid[:], self._half[:] = (lo + hi) / 2, (hi - lo) / 2
        self.null_gain = float(null_gain)
        self.free_axis = None
        self._idx[k.I_LIMITS] = 1

    @property
    def null_gain(self) -> float:
        return self._par[self._kernels.P_NULL_GAIN].item()

    @null_gain.setter
    def null_gain(self, gain) -> None:
        self._par[self._kernels.P_NULL_GAIN] = gain

    @property
    def free_axis(self):
        """The free rotation's axis (flange frame, as `set_free_rotation` left it), "all" or None."""
        return self._free_axis

    @free_axis.setter
    def free_axis(self, axis) -> None:
        k = self._kernels
        self._free_axis = axis
        if axis is None:
            self._idx[k.I_FREE] = k.FREE_NONE
        elif isinstance(axis, str):  # "all"
            self._idx[k.I_FREE] = k.FREE_ALL
        else:
            self._par[k.P_FREE_AXIS:k.P_FREE_AXIS + 3] = axis
            self._idx[k.I_FREE] = k.FREE_AXIS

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

    def _limit_push(self) -> np.ndarray | None:
        """The joints' push (7,) back from the outer quarters of their ranges, None when all are in
        their middle halves: -4 gain sign(x) ((|x| - 1/2) / (1/2))^2 with x = -1..1 across a range."""
        push = np.empty(len(self._mid))
        pushed = self._kernels.limit_push(self._joints, self._jpar, self.null_gain, self.data.qpos, push)
        return push if pushed else None


def perpendicular_basis(axis) -> np.ndarray:
    """Rows (2, 3): an orthonormal basis of the plane across the unit vector `axis`, in closed form
    (Duff et al. 2017, "Building an orthonormal basis, revisited"); the span an SVD of the 1 x 3
    `axis` gives, without the SVD. (The driver's compiled servo builds the same basis.)"""
    from . import _sim_kernels as kernels

    x, y, z = (float(c) for c in axis)
    b00, b01, b02, b10, b11, b12 = kernels.perpendicular_basis(x, y, z)
    return np.array([[b00, b01, b02], [b10, b11, b12]])
