"""The virtual patient's arm: hand, elbow and shoulder from the hand's position and force.

The virtual patient (`studio.session.humans`) has a hand, not an arm. Its arm markers come from a
stated two-link arm model (`ArmModel`, thesis ch. 7's study uses it too): a shoulder at rest in
front of the task, leaning towards the hand when it is out of easy reach and rising with effort;
the elbow on the circle the upper arm (0.30 m) and forearm (0.28 m) allow, swivelled out from
hanging straight down by an amount that grows with the force the hand gives (0.5 s low-pass).
Posture thus follows the effort a task asks. Base frame, metres.
"""
from __future__ import annotations

import numpy as np

from studio.recording.exports.to_markers import MARKER_NAMES as MARKERS  # noqa: F401 (the stream's order)

from .body import FOREARM_M, SHOULDER_SD_M, SWIVEL_REST_RAD, SWIVEL_SD_RAD, UPPER_ARM_M


class ArmModel:
    """Hand position and force -> (hand, elbow, shoulder) markers (base frame, m), one person in
    one trial: `rest` is the shoulder at rest, `up` the vertical. `markers` is one compiled call
    (`studio.session._kernels.arm_markers`)."""

    def __init__(self, rest: np.ndarray, up: np.ndarray, rng: np.random.Generator):
        from . import _kernels

        self._kernel = _kernels.arm_markers
        self._p, self._s, self._out = np.zeros(7), np.zeros(2), np.zeros(9)  # rest, up, swivel; effort, has one
        self.rest = rest + rng.normal(0.0, SHOULDER_SD_M, 3)
        self.up = up
        self.swivel_rest = SWIVEL_REST_RAD + rng.normal(0.0, SWIVEL_SD_RAD)
        # compile (or load numba's disk cache) here, not on the first tick
        self._kernel(np.zeros(3), np.zeros(3), 0.05, self._p, self._s.copy(), self._out)

    @property
    def rest(self) -> np.ndarray:
        return self._rest

    @rest.setter
    def rest(self, rest) -> None:
        self._rest = rest
        self._p[0:3] = rest

    @property
    def up(self) -> np.ndarray:
        return self._up

    @up.setter
    def up(self, up) -> None:
        self._up = up
        self._p[3:6] = np.asarray(up, float)

    @property
    def swivel_rest(self) -> float:
        return float(self._p[6])

    @swivel_rest.setter
    def swivel_rest(self, value: float) -> None:
        self._p[6] = value

    @property
    def effort(self) -> float | None:
        """The force magnitude's low-pass (N), None before the first call."""
        return float(self._s[0]) if self._s[1] else None

    @effort.setter
    def effort(self, value: float | None) -> None:
        self._s[:] = (0.0, 0.0) if value is None else (float(value), 1.0)

    def markers(self, hand: np.ndarray, force: np.ndarray, dt: float) -> np.ndarray:
        """(9,): hand, elbow, shoulder; `dt` is the time since the last call (the effort's low-pass)."""
        try:
            self._kernel(hand, force, dt, self._p, self._s, self._out)
        except TypeError:  # not float64 vectors: as arrays (the kernel's signature takes nothing else)
            self._kernel(np.asarray(hand, float).reshape(-1), np.asarray(force, float).reshape(-1), float(dt),
                         self._p, self._s, self._out)
        return self._out.copy()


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
