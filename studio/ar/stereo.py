"""Stereo: one off-axis view per eye, and the two ways a 3-D projector takes them.

Side-by-side: each eye rendered at half the width (the projector stretches it back), left in the
left half. Frame-sequential: whole frames alternating left, right (DLP-Link glasses sync to them).
"""

from __future__ import annotations

import numpy as np

from studio.ar.projection import OffAxis, off_axis, screen_basis

STEREO_MODES = ("off", "sbs", "sequential")


def eye_positions(head: np.ndarray, corners: np.ndarray, ipd_m: float,
                  head_right: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Left and right eye (3,) each, `ipd_m` apart along the head's right axis (the screen's right
    axis when the head's orientation is not known), centred on `head`."""
    if not (np.isfinite(ipd_m) and 0 <= ipd_m <= 0.1):
        raise ValueError(f"ar.viewer.ipd_m: must be within 0 and 0.1 m, got {ipd_m}")
    right = screen_basis(corners)[0] if head_right is None else np.asarray(head_right, float)
    right = right / np.linalg.norm(right)
    head = np.asarray(head, float)
    return head - 0.5 * ipd_m * right, head + 0.5 * ipd_m * right


def stereo_views(head: np.ndarray, corners: np.ndarray, ipd_m: float, near: float, far: float,
                 head_right: np.ndarray | None = None) -> tuple[OffAxis, OffAxis]:
    left, right = eye_positions(head, corners, ipd_m, head_right)
    return off_axis(corners, left, near, far), off_axis(corners, right, near, far)


def side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """One frame from two half-width eye images."""
    if left.shape != right.shape:
        raise ValueError(f"side_by_side: eye images differ in shape ({left.shape} and {right.shape})")
    return np.concatenate([left, right], axis=1)


def eye_size(mode: str, width: int, height: int) -> tuple[int, int]:
    """The render size of one eye for an output frame of `width` × `height`."""
    if mode not in STEREO_MODES:
        raise ValueError(f"--stereo: must be one of {', '.join(STEREO_MODES)}, got {mode!r}")
    return (width // 2, height) if mode == "sbs" else (width, height)


def sequential_eye(frame_index: int) -> int:
    """0 (left) on even frames, 1 (right) on odd ones."""
    return frame_index % 2
