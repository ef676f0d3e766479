"""The one rotations module against independent implementations: scipy's Rotation (xyzw inside),
trimesh.transformations (what assets uses) and pinocchio."""
import numpy as np
import pinocchio as pin
import pytest
import trimesh.transformations as tt
from scipy.spatial.transform import Rotation

from haptics.robot.rotations import (axis_angle_matrix, matrix_to_quat, pose_matrix, quat_from_scipy, quat_to_matrix,
                                     rotation_rows, scipy_rotation)

RNG = np.random.default_rng(0)
# random rotations, plus the half turns and identity where quaternion extraction is most fragile
ROTATIONS = list(Rotation.random(200, random_state=1)) + [Rotation.from_rotvec(np.pi * np.array(a)) for a in
                                                          ([1, 0, 0], [0, 1, 0], [0, 0, 1], [0.6, 0.8, 0])] + [Rotation.identity()]


def wxyz(rotation):
    x, y, z, w = rotation.as_quat()
    return np.array([w, x, y, z])


@pytest.mark.parametrize("i", range(0, len(ROTATIONS), 7))
def test_matrix_and_quaternion_agree_with_scipy_and_pinocchio(i):
    rotation = ROTATIONS[i]
    q = wxyz(rotation)
    np.testing.assert_allclose(quat_to_matrix(q), rotation.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(3.7 * q), rotation.as_matrix(), atol=1e-12)  # normalised first
    np.testing.assert_allclose(np.array(rotation_rows(q)), rotation.as_matrix(), atol=1e-12)
    back = matrix_to_quat(rotation.as_matrix())
    assert back[0] >= 0 and abs(np.linalg.norm(back) - 1) < 1e-12
    np.testing.assert_allclose(abs(back @ q), 1.0, atol=1e-12)  # the same rotation (q and -q)
    np.testing.assert_allclose(pin.Quaternion(*back).toRotationMatrix(), rotation.as_matrix(), atol=1e-12)


def test_every_rotation_round_trips():
    for rotation in ROTATIONS:
        np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(rotation.as_matrix())), rotation.as_matrix(), atol=1e-12)


def test_pose_matrix_is_trimesh_s_and_axis_angle_is_rodrigues():
    for rotation in ROTATIONS[:20]:
        pos, q = RNG.normal(size=3), wxyz(rotation)
        np.testing.assert_allclose(pose_matrix(pos, q), tt.translation_matrix(pos) @ tt.quaternion_matrix(q), atol=1e-12)
        axis, angle = rotation.as_rotvec() / np.linalg.norm(rotation.as_rotvec()), np.linalg.norm(rotation.as_rotvec())
        np.testing.assert_allclose(axis_angle_matrix(axis, angle), rotation.as_matrix(), atol=1e-12)


def test_scipy_edge_converts_the_order_and_picks_one_sign():
    q = np.array([0.5, -0.5, 0.5, 0.5])
    assert quat_from_scipy(scipy_rotation(q)) == tuple(q)
    assert quat_from_scipy(scipy_rotation(-q)) == tuple(q)  # -q is the same rotation: one canonical sign


@pytest.mark.parametrize("bad", [[0, 0, 0, 0], [1, 0, 0], [np.nan, 0, 0, 1]])
def test_a_bad_quaternion_is_refused_by_name(bad):
    with pytest.raises(ValueError, match="quat_wxyz: must be 4 finite numbers"):
        quat_to_matrix(bad)
    assert np.all(np.isnan(rotation_rows([np.nan, 0, 0, 1])))  # the 1 kHz path never raises on NaN
