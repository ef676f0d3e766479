"""Snapping: grid, angle steps, and dropping onto the highest support surface under the origin."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from assets.base import Affordance
from studio.editor.snapping import (FLOOR, SnapSettings, Surface, drop_height, snap_angles, snap_pose,
                                    snap_to_grid, surfaces_of, yaw_of)


def _wxyz_from_euler(*deg):
    x, y, z, w = Rotation.from_euler("xyz", deg, degrees=True).as_quat()
    return (w, x, y, z)


def test_grid_rounds_xy_only():
    assert snap_to_grid((0.123, -0.376, 0.8), 0.05) == pytest.approx((0.10, -0.40, 0.8))
    assert snap_to_grid((0.123, 0.2, 0.1), 0.0) == (0.123, 0.2, 0.1)


def test_angles_round_to_steps():
    quat = snap_angles(_wxyz_from_euler(0, 0, 37.0), 15.0)
    assert math.degrees(yaw_of(quat)) == pytest.approx(30.0)
    # A rotation already on the step grid is unchanged (as a rotation).
    q = _wxyz_from_euler(90, 0, -45)
    snapped = snap_angles(q, 15.0)
    assert abs(np.dot(q, snapped)) == pytest.approx(1.0)


def test_surface_containment_follows_its_yaw():
    # A 1 m x 0.2 m strip turned 90 deg covers (0, 0.4) but not (0.4, 0).
    strip = Surface("s", (0.0, 0.0, 0.75), math.pi / 2, (1.0, 0.2))
    assert strip.contains_xy((0.0, 0.4)) and not strip.contains_xy((0.4, 0.0))


def test_support_affordance_to_world():
    top = Affordance("support", "top", pos=(0.5, 0.0, 0.75), size=(1.2, 0.6))
    yaw90 = _wxyz_from_euler(0, 0, 90)
    (surface,) = surfaces_of((1.0, 2.0, 0.0), yaw90, [top, Affordance("grasp", "handle")])
    assert surface.center == pytest.approx((1.0, 2.5, 0.75))
    assert surface.yaw_rad == pytest.approx(math.pi / 2)
    assert surface.contains_xy((1.25, 2.5)) and not surface.contains_xy((1.5, 2.5))


def test_drop_picks_highest_surface_under_origin():
    table = Surface("table/top", (0.0, 0.0, 0.75), 0.0, (1.2, 0.6))
    shelf = Surface("shelf/level_1", (0.0, 0.0, 1.10), 0.0, (0.8, 0.3))
    assert drop_height((0.0, 0.0, 1.2), [table, shelf]) == (1.10, "shelf/level_1")
    assert drop_height((0.0, 0.0, 0.9), [table, shelf]) == (0.75, "table/top")
    assert drop_height((0.5, 0.25, 0.9), [table, shelf]) == (0.75, "table/top")  # off the shelf
    assert drop_height((2.0, 0.0, 0.9), [table, shelf]) == (0.0, FLOOR.name)
    assert drop_height((0.0, 0.0, 0.3), [table]) == (0.0, FLOOR.name)  # under the table


def test_snap_pose_combines_all():
    table = Surface("table/top", (0.0, 0.0, 0.75), 0.0, (1.2, 0.6))
    pos, quat, on = snap_pose((0.12, 0.03, 0.95), _wxyz_from_euler(0, 0, 6), [table], SnapSettings())
    assert pos == pytest.approx((0.10, 0.05, 0.75)) and on == "table/top"
    assert quat == pytest.approx((1.0, 0.0, 0.0, 0.0))
    pos, _, on = snap_pose((0.12, 0.03, 0.95), (1, 0, 0, 0), [table], SnapSettings(0, 0, False))
    assert pos == (0.12, 0.03, 0.95) and on is None
