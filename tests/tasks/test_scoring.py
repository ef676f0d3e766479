"""Goal scoring against hand-computed cases."""

import numpy as np
import pytest

from tasks import scoring


def test_coverage_grid_counts_cells_under_the_footprint():
    # a 1 m x 1 m face, 0.1 m cells (centres at +-0.05, +-0.15, ...): a 0.3 x 0.1 footprint at the centre
    # holds u in [-0.15, 0.15] -> 4 columns (edges count) and v in [-0.05, 0.05] -> 2 rows
    grid = scoring.CoverageGrid((1.0, 1.0), (0.3, 0.1), cell_m=0.1)
    grid.add([[0.0, 0.0]], [5.0], min_force_n=2.0)
    assert grid.painted.sum() == 8
    assert grid.fraction == pytest.approx(0.08)
    painted_rows, painted_cols = np.nonzero(grid.painted)
    assert set(painted_rows) == {4, 5} and set(painted_cols) == {3, 4, 5, 6}


def test_light_touches_do_not_paint_and_repeats_do_not_double_count():
    grid = scoring.CoverageGrid((1.0, 1.0), (0.2, 0.2), cell_m=0.1)
    grid.add([[0.25, 0.25], [0.25, 0.25], [-0.25, -0.25]], [3.0, 3.0, 1.9], min_force_n=2.0)
    # one 0.2 x 0.2 footprint centred between cell centres 0.15..0.35 -> 3 x 3 cells; the light one none
    assert grid.painted.sum() == 9


def test_full_raster_covers_the_face():
    w, h, fw = 0.56, 0.85, 0.18
    us = np.arange(-w / 2 + fw / 2, w / 2, fw * 0.8)
    us = np.append(us, w / 2 - fw / 2)
    vs = np.linspace(-h / 2, h / 2, 200)
    points = np.array([[u, v] for u in us for v in vs])
    score = scoring.paint_coverage(points, np.full(len(points), 5.0), (w, h), (fw, 0.02), 2.0, 0.9)
    assert score.details["coverage"] == 1.0 and score.done and score.progress == 1.0
    half = scoring.paint_coverage(points[points[:, 0] < 0], np.full((points[:, 0] < 0).sum(), 5.0),
                                  (w, h), (fw, 0.02), 2.0, 0.9)
    assert 0.4 < half.details["coverage"] < 0.65 and not half.done


def test_coverage_input_errors():
    grid = scoring.CoverageGrid((1.0, 1.0), (0.1, 0.1))
    with pytest.raises(ValueError, match="points_uv"):
        grid.add([1.0, 2.0, 3.0], [1.0], 1.0)
    with pytest.raises(ValueError, match="one value per point"):
        grid.add([[0.0, 0.0]], [1.0, 2.0], 1.0)


def test_drawer_opening():
    score = scoring.drawer_open([0.0, 0.1, 0.25, 0.2], 0.28)
    assert score.progress == pytest.approx(0.25 / 0.28) and not score.done
    assert score.details["max_opening_m"] == 0.25 and score.details["final_opening_m"] == 0.2
    assert scoring.drawer_open([0.0, 0.3], 0.28).done


def test_crate_transfers_with_hysteresis_and_dwell():
    t = np.arange(0, 12, 0.1)
    # rest on the floor, lift to 0.75 (table), rest, jitter near the band edge, back down, up again
    h = np.piecewise(t, [t < 2, (t >= 2) & (t < 3), (t >= 3) & (t < 5), (t >= 5) & (t < 6), (t >= 6) & (t < 8),
                         (t >= 8) & (t < 9), t >= 9],
                     [0.0, lambda x: 0.75 * (x - 2), 0.75, lambda x: 0.75 - 0.75 * (x - 5), 0.0,
                      lambda x: 0.75 * (x - 8), 0.76])
    h[(t > 3.5) & (t < 3.8)] = 0.70  # a wobble off the table's band: the level is kept (hysteresis)
    score = scoring.crate_transfers(t, h, 0.0, 0.75, repetitions=2)
    assert score.details["transfers"] == 2 and score.done
    assert scoring.level_sequence(t, h, {"floor": 0.0, "table": 0.75}) == ["floor", "table", "floor", "table"]
    # carried past the table height without resting there: no transfer
    passing = np.concatenate([np.zeros(30), np.linspace(0, 1.2, 10), np.full(30, 1.2)])
    assert scoring.crate_transfers(np.arange(70) * 0.1, passing, 0.0, 0.75, 1).details["transfers"] == 0


def test_bar_hold_longest_stretch():
    t = np.arange(0, 10, 0.5)
    angle = np.where((t >= 2) & (t <= 6), 0.02, 0.5)
    score = scoring.bar_hold(t, angle, 0.0, 0.05, seconds=3.0)
    assert score.details["longest_hold_s"] == pytest.approx(4.0) and score.done
    assert scoring.bar_hold(t, angle, 0.0, 0.05, seconds=8.0).progress == pytest.approx(0.5)


def test_gait_steps_count_swings_with_clearance():
    t = np.linspace(0, 6, 6001)
    period = 1.5
    phase = (t / period) % 1
    bump = np.where(phase < 0.4, np.sin(np.pi * phase / 0.4), 0.0)
    peaks = np.where((t // period) % 2 == 0, 0.08, 0.03)  # alternate good and poor strides
    toe = bump * peaks
    score = scoring.gait_steps(toe, steps=2, min_toe_clearance_m=0.05)
    assert score.details["steps"] == 4 and score.details["steps_with_clearance"] == 2 and score.done
    both = scoring.gait_steps(np.column_stack([toe, toe]), steps=10, min_toe_clearance_m=0.05)
    assert both.details["steps"] == 8 and both.progress == pytest.approx(0.4)
    assert scoring.swings(toe)[:2] == pytest.approx([0.08, 0.03], abs=1e-4)


def test_face_coordinates_of_a_turned_face():
    # a face whose x axis is world +y and y axis world +z (normal -x), centred at (1, 2, 3)
    frame = np.eye(4)
    frame[:3, :3] = np.array([[0, 0, -1], [1, 0, 0], [0, 1, 0]], float)
    frame[:3, 3] = [1, 2, 3]
    uv = scoring.face_coordinates([[1.0, 2.5, 2.0]], frame)
    assert uv == pytest.approx(np.array([[0.5, -1.0]]))
