"""Gray-code structured light and projector calibration: MuJoCo renders the patterns onto a known
non-planar scene seen by a virtual camera; the issue's goals are checked against the rig's truth."""

import json

import cv2
import numpy as np
import pytest

from studio.ar.calibration import CalibrationError, MIN_POINTS, calibrate_projector, correspondences
from studio.ar.graycode import decode_gray_code, gray_code_patterns, pattern_count
from studio.ar.setup import ArSetup, ArSetupError, load_calibration, save_calibration
from studio.ar.synthetic import calibration_rig

PROJ = (256, 160)
pytestmark = pytest.mark.xdist_group("ar_calibration")  # one worker builds the rendered rig once


def test_patterns_are_white_black_then_bit_pairs_and_decode_themselves():
    patterns = gray_code_patterns(37, 21)
    assert len(patterns) == pattern_count(37, 21) == 2 + 2 * (6 + 5)
    assert all(p.shape == (21, 37) and p.dtype == np.uint8 for p in patterns)
    assert patterns[0].min() == 255 and patterns[1].max() == 0
    assert all(np.array_equal(a, 255 - b) for a, b in zip(patterns[2::2], patterns[3::2]))
    x, y, valid = decode_gray_code(patterns, (37, 21))
    assert valid.all()
    assert np.array_equal(x, np.broadcast_to(np.arange(37), (21, 37)))
    assert np.array_equal(y, np.broadcast_to(np.arange(21)[:, None], (21, 37)))


def test_neighbouring_columns_differ_in_one_bit():
    patterns = gray_code_patterns(64, 8)
    bits = np.array([p[0] > 0 for p in patterns[2:2 + 2 * 6:2]])  # the column bits
    assert np.all(np.sum(bits[:, 1:] != bits[:, :-1], axis=0) == 1)


def test_a_magnified_view_decodes_each_projector_pixel_from_its_camera_block():
    patterns = gray_code_patterns(50, 30)
    captures = [cv2.resize(p, (150, 90), interpolation=cv2.INTER_NEAREST) for p in patterns]
    x, y, valid = decode_gray_code(captures, (50, 30))
    assert valid.all() and np.array_equal(x, np.repeat(np.arange(50), 3)[None].repeat(90, 0))
    assert np.array_equal(y[:, 0], np.repeat(np.arange(30), 3))


def test_unlit_pixels_are_invalid_and_bad_capture_sets_are_refused():
    patterns = gray_code_patterns(16, 16)
    dark = [np.where(np.arange(16)[None, :] < 8, p, 0).astype(np.uint8) for p in patterns]
    x, y, valid = decode_gray_code(dark, (16, 16))
    assert valid[:, :8].all() and not valid[:, 8:].any() and (x[:, 8:] == -1).all()
    with pytest.raises(ValueError, match="needs 18 images"):
        decode_gray_code(patterns[:-1], (16, 16))
    with pytest.raises(ValueError, match=r"captures\[3\]: shape"):
        decode_gray_code(patterns[:3] + [np.zeros((4, 4), np.uint8)] + patterns[4:], (16, 16))


@pytest.fixture(scope="module")
def decoded():
    rig = calibration_rig(PROJ)
    captures = [rig.capture(p) for p in gray_code_patterns(*PROJ)]
    return rig, captures, decode_gray_code(captures, PROJ)


@pytest.mark.slow
def test_decoding_meets_the_goals(decoded):
    rig, _, (x, y, valid) = decoded
    lit = rig.truth_lit
    truth = np.floor(rig.truth_xy + 0.5).astype(int)
    # where each projector pixel spans ≥ 2 camera pixels both ways: |d(projector)/d(camera)| ≤ 0.5
    grads = np.stack(np.gradient(rig.truth_xy[..., 0]) + np.gradient(rig.truth_xy[..., 1]), -1)
    dense = lit & valid & (np.max(np.abs(grads), axis=-1) <= 0.5)
    exact = (x == truth[..., 0]) & (y == truth[..., 1])
    near = (np.abs(x - truth[..., 0]) <= 1) & (np.abs(y - truth[..., 1]) <= 1)
    assert (valid & lit).sum() / lit.sum() >= 0.97
    assert dense.sum() > 0.5 * lit.sum()
    assert exact[dense].mean() >= 0.99
    assert near[dense].all()


@pytest.mark.slow
def test_calibration_recovers_the_projector_within_the_goals(decoded):
    rig, _, (x, y, valid) = decoded
    obj, img = correspondences(x, y, valid, rig.points_camera, PROJ)
    result = calibrate_projector(obj, img, PROJ, rig.camera.world_from_camera)
    K_true = rig.projector.K
    assert result.rms_px <= 0.3
    assert abs(result.K[0, 0] / K_true[0, 0] - 1) <= 0.005 and abs(result.K[1, 1] / K_true[1, 1] - 1) <= 0.005
    assert np.linalg.norm(result.K[:2, 2] - K_true[:2, 2]) <= 2.0
    true = np.linalg.inv(rig.projector.world_from_projector) @ rig.camera.world_from_camera
    assert np.linalg.norm(result.projector_from_camera[:3, 3] - true[:3, 3]) <= 0.002
    R = result.projector_from_camera[:3, :3].T @ true[:3, :3]
    assert np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))) <= 0.2
    assert np.allclose(result.world_from_projector, rig.projector.world_from_projector, atol=0.003)


def test_a_flat_scene_and_too_few_points_are_refused():
    rng = np.random.default_rng(0)
    flat = np.c_[rng.uniform(-0.5, 0.5, (500, 2)), np.full(500, 1.5)]
    img = rng.uniform(0, 200, (500, 2))
    with pytest.raises(CalibrationError, match="flat"):
        calibrate_projector(flat, img, PROJ)
    with pytest.raises(CalibrationError, match=f"12 decoded points, needs at least {MIN_POINTS}"):
        calibrate_projector(flat[:12], img[:12], PROJ)


@pytest.mark.slow
def test_the_calibrate_command_writes_the_file_the_task_names(decoded, tmp_path):
    import tasks
    from tasks.templates import make

    from studio.cli import main

    rig, captures, _ = decoded
    folder = tmp_path / "captures"
    folder.mkdir()
    for i, image in enumerate(captures):
        cv2.imwrite(str(folder / f"{i:03d}.png"), image)
    np.save(folder / "depth.npy", rig.depth)
    (folder / "camera.json").write_text(json.dumps({"K": rig.camera.K.tolist(),
                                                    "world_from_camera": rig.camera.world_from_camera.tolist()}))
    task = make("painting_wall")
    data = task.to_json()
    data["ar"]["projector"]["resolution"] = list(PROJ)
    data["ar"]["calibration_file"] = "projector.json"
    path = tmp_path / "task.json"
    tasks.save(tasks.Task.from_json(data), path)
    assert main(["calibrate", str(path), "--images", str(folder)]) == 0
    saved = load_calibration(tmp_path / "projector.json")
    assert np.allclose(saved["K"], rig.projector.K, rtol=0.005, atol=2.0)
    setup = ArSetup.from_task(tasks.load(path), path)  # the task now projects with the calibration
    assert np.allclose(setup.projector.K, saved["K"])
    assert np.allclose(setup.projector.world_from_projector, rig.projector.world_from_projector, atol=0.003)
    # bad input: one image short, an unreadable image
    (folder / f"{len(captures) - 1:03d}.png").unlink()
    assert main(["calibrate", str(path), "--images", str(folder)]) == 2
    (folder / "zzz.png").write_bytes(b"not an image")
    assert main(["calibrate", str(path), "--images", str(folder)]) == 2


def test_calibration_files_round_trip_and_bad_ones_name_the_problem(tmp_path):
    from studio.ar.calibration import ProjectorCalibration

    result = ProjectorCalibration(np.array([[300.0, 0, 128], [0, 300, 80], [0, 0, 1]]), np.zeros(5), np.eye(4),
                                  0.1, PROJ, 1000, np.eye(4))
    path = save_calibration(tmp_path / "c.json", result)
    assert np.allclose(load_calibration(path)["K"], result.K)
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(ArSetupError, match="not a projector calibration"):
        load_calibration(tmp_path / "bad.json")
    (tmp_path / "nan.json").write_text(json.dumps({"format": "rehab-studio/projector-calibration", "K": [[1]],
                                                   "dist": [0], "projector_size": [2, 2]}))
    with pytest.raises(ArSetupError, match="K: missing or malformed"):
        load_calibration(tmp_path / "nan.json")
