"""Goal feedback drawn into the projected view: the ch. 7 paint fill indicator, the drawer's and the
crate's progress, and a tracking-lost notice."""

from __future__ import annotations

import numpy as np

LOST_NOTICE_AFTER_S = 0.5
LABELS = {"paint_coverage": "painted", "drawer_open": "drawer", "crate_transfer": "crates",
          "bar_hold": "hold", "gait_steps": "steps"}


def draw_feedback(image: np.ndarray, progress: dict[str, tuple[str, float]], lost_for_s: float = 0.0,
                  region: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Draw in place on an RGB image and return it. `progress`: {goal id: (goal type, fraction 0–1)}.
    A paint goal is the fill indicator (a vertical gauge at the right edge); the others are bars.
    `region` (x0, y0, x1, y1): the part of the image that lands on the screen (default: all)."""
    import cv2

    if region is not None:
        x0, y0, x1, y1 = region
        draw_feedback(image[y0:y1, x0:x1], progress, lost_for_s)
        return image
    h, w = image.shape[:2]
    scale = max(h / 800, 0.3)
    y = int(30 * scale)
    for goal_id, (kind, fraction) in progress.items():
        f = float(np.clip(fraction if np.isfinite(fraction) else 0.0, 0, 1))
        if kind == "paint_coverage":
            x0, x1, top, bottom = w - int(50 * scale), w - int(20 * scale), int(60 * scale), h - int(60 * scale)
            cv2.rectangle(image, (x0, top), (x1, bottom), (255, 255, 255), max(1, int(2 * scale)))
            level = int(bottom - f * (bottom - top))
            cv2.rectangle(image, (x0 + 2, level), (x1 - 2, bottom - 2), (60, 200, 90), -1)
            cv2.putText(image, f"{f:.0%}", (x0 - int(40 * scale), top - int(10 * scale)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.7 * scale, (255, 255, 255), max(1, int(2 * scale)))
        else:
            x0, x1 = int(20 * scale), int(320 * scale)
            cv2.rectangle(image, (x0, y), (x1, y + int(20 * scale)), (255, 255, 255), max(1, int(2 * scale)))
            cv2.rectangle(image, (x0 + 2, y + 2), (x0 + int(f * (x1 - x0)) - 2, y + int(20 * scale) - 2),
                          (60, 160, 230), -1)
            cv2.putText(image, f"{LABELS.get(kind, goal_id)} {f:.0%}", (x1 + int(10 * scale), y + int(17 * scale)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (255, 255, 255), max(1, int(2 * scale)))
            y += int(35 * scale)
    if lost_for_s >= LOST_NOTICE_AFTER_S:
        cv2.putText(image, f"tracking lost ({lost_for_s:.1f} s): holding the last view", (int(20 * scale), h - int(25 * scale)),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.8 * scale, (255, 80, 80), max(1, int(2 * scale)))
    return image
