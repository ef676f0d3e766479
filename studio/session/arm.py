"""The virtual patient's arm: hand, elbow and shoulder from the hand's position and force.

The virtual patient (`studio.session.humans`) has a hand, not an arm. Its arm markers come from a
stated two-link arm model (`ArmModel`, thesis ch. 7's study uses it too): a shoulder at rest in
front of the task, leaning towards the hand when it is out of easy reach and rising with effort;
the elbow on the circle the upper arm (0.30 m) and forearm (0.28 m) allow, swivelled out from
hanging straight down by an amount that grows with the force the hand gives (0.5 s low-pass).
Posture thus follows the effort a task asks. Base frame, metres.
"""
from __future__ import annotations

import math

import numpy as np

from studio.recording.exports.to_markers import MARKER_NAMES as MARKERS  # noqa: F401 (the stream's order)

UPPER_ARM_M, FOREARM_M = 0.30, 0.28
EASY_REACH = 0.9  # of the arm's length: beyond it the shoulder leans towards the hand
SWIVEL_REST_RAD, SWIVEL_SD_RAD, SWIVEL_PER_N = 0.35, 0.05, 0.02  # elbow out from hanging down
SHRUG_M_PER_N = 0.0008  # the shoulder rises with effort
POSTURE_TIME_S = 0.5
SHOULDER_SD_M = 0.01  # where a person stands differs a little from trial to trial


class ArmModel:
    """Hand position and force -> (hand, elbow, shoulder) markers (base frame, m), one person in
    one trial: `rest` is the shoulder at rest, `up` the vertical."""

    def __init__(self, rest: np.ndarray, up: np.ndarray, rng: np.random.Generator):
        self.rest = rest + rng.normal(0.0, SHOULDER_SD_M, 3)
        self.up = up
        self.swivel_rest = SWIVEL_REST_RAD + rng.normal(0.0, SWIVEL_SD_RAD)
        self.effort = None
        self._rest, self._up = [float(c) for c in self.rest], [float(c) for c in np.asarray(up, float)]

    def markers(self, hand: np.ndarray, force: np.ndarray, dt: float) -> np.ndarray:
        """(9,): hand, elbow, shoulder; `dt` is the time since the last call (the effort's low-pass).
        Float math: it runs inside a session's tick, where each numpy call on a 3-vector costs more
        than its arithmetic."""
        hand, (f0, f1, f2) = [float(c) for c in hand], [float(c) for c in force]
        magnitude = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        self.effort = magnitude if self.effort is None else \
            self.effort + (magnitude - self.effort) * min(1.0, dt / POSTURE_TIME_S)
        reach = UPPER_ARM_M + FOREARM_M
        up = self._up
        shoulder = [r + u * SHRUG_M_PER_N * self.effort for r, u in zip(self._rest, up)]
        to_hand = [h - c for h, c in zip(hand, shoulder)]
        d = _norm(to_hand)
        axis = [c / d for c in to_hand]
        if d > EASY_REACH * reach:  # lean in: the shoulder follows the hand
            shoulder = [c + a * (d - EASY_REACH * reach) for c, a in zip(shoulder, axis)]
            d = EASY_REACH * reach
        cos_a = (UPPER_ARM_M ** 2 + d ** 2 - FOREARM_M ** 2) / (2 * UPPER_ARM_M * d)
        a = math.acos(min(1.0, max(-1.0, cos_a)))
        along = -_dot(up, axis)  # of "down" (-up) along the arm's axis
        down = [-u - along * c for u, c in zip(up, axis)]
        length = _norm(down)
        down = [c / length for c in down]
        side = [axis[1] * down[2] - axis[2] * down[1], axis[2] * down[0] - axis[0] * down[2],
                axis[0] * down[1] - axis[1] * down[0]]
        swivel = self.swivel_rest + SWIVEL_PER_N * self.effort
        cs, sn, ca, sa = math.cos(swivel), math.sin(swivel), math.cos(a), math.sin(a)
        elbow = [c + UPPER_ARM_M * (ca * x + sa * (cs * w + sn * y)) for c, x, w, y in zip(shoulder, axis, down, side)]
        return np.array(hand + elbow + shoulder)


def _norm(v) -> float:
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _dot(u, v) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def rest_shoulder(scenario, up: np.ndarray, stance_base: np.ndarray, hand_start: np.ndarray) -> np.ndarray:
    """Where the shoulder rests (base frame). Facing a surface (painting): in front of the face's
    centre, half an arm's length out, a little above and to the side the person stands on. Any other
    task: from the hand's start, half an arm's length towards the stance (horizontally) and 0.15 m up."""
    face, outward = getattr(scenario, "face_pos", None), getattr(scenario, "normal", None)
    if face is not None and outward is not None:
        side = stance_base - face
        side = side - float(side @ outward) * outward - float(side @ up) * up
        side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-9 else np.zeros(3)
        return face + outward * 0.40 + up * 0.15 + side * 0.15
    towards = stance_base - hand_start
    towards = towards - float(towards @ up) * up
    norm = float(np.linalg.norm(towards))
    towards = towards / norm if norm > 1e-9 else np.zeros(3)
    return hand_start + towards * 0.5 * (UPPER_ARM_M + FOREARM_M) + up * 0.15


def session_geometry(session) -> tuple[np.ndarray, np.ndarray]:
    """(up, the shoulder's rest) for a session's primary scenario (base frame)."""
    up = session.base_rot.T @ np.array([0.0, 0.0, 1.0])
    stance = np.asarray(session.task.spec.patient.stance.pos, float)
    stance_base = session.base_rot.T @ (stance - session.base_pos)
    hand_start = np.asarray(session.primary.place.tool_start, float)
    return up, rest_shoulder(session.primary, up, stance_base, hand_start)
