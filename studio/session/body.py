"""The virtual person's body: the arm's segments and posture constants, and the minimum-jerk
profile of a reach. Plain Python with no numba, shared by the Python side (`arm`, `humans`,
`world`) and the compiled kernels (`_kernels` compiles `minimum_jerk` itself: one definition)."""
from __future__ import annotations

UPPER_ARM_M, FOREARM_M = 0.30, 0.28
EASY_REACH = 0.9  # of the arm's length: beyond it the shoulder leans towards the hand
SWIVEL_REST_RAD, SWIVEL_SD_RAD, SWIVEL_PER_N = 0.35, 0.05, 0.02  # elbow out from hanging down
SHRUG_M_PER_N = 0.0008  # the shoulder rises with effort
POSTURE_TIME_S = 0.5
SHOULDER_SD_M = 0.01  # where a person stands differs a little from trial to trial


def minimum_jerk(tau: float) -> tuple[float, float]:
    """Position and velocity (per unit duration) of the minimum-jerk profile at phase tau in [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - tau) ** 2
