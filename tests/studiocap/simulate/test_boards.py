"""Simulated calibration footage: files, exact geometry of the rendered board, poses, options."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import read_board
from calib.detect import detect_board
from studiocap.simulate.boards import (
    board_poses,
    default_board,
    write_calibration_footage,
)
from studiocap.simulate.rig import studio_rig


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    rig = studio_rig(n_cameras=3, size=(320, 320))
    out = tmp_path_factory.mktemp("footage")
    fo = write_calibration_footage(out, rig, n_frames=12, noise_sigma=0.0, blur_sigma=0.0, workers=1, rng=3)
    return rig, out, fo


def test_files_and_board(small):
    rig, out, fo = small
    assert read_board(out / "board.toml") == fo.board
    for cam in rig:
        files = sorted((out / cam.name).glob("*.png"))
        assert [f.name for f in files] == [f"{i:06d}.png" for i in range(12)]
        img = cv2.imread(str(files[0]))
        assert img.shape == (320, 320, 3)
    assert fo.poses.shape == (12, 4, 4) and fo.visible.shape == (3, 12)
    assert fo.cameras == rig.names


def test_rendered_corners_are_where_the_camera_projects_them(small):
    rig, out, fo = small
    pts = fo.board.corner_points()
    errs = []
    for c, cam in enumerate(rig):
        for f in range(12):
            img = cv2.imread(str(out / cam.name / f"{f:06d}.png"), cv2.IMREAD_GRAYSCALE)
            d = detect_board(img, fo.board)
            if d is None:
                continue
            X = pts[d.ids] @ fo.poses[f][:3, :3].T + fo.poses[f][:3, 3]
            errs.append(d.corners - cam.project(X))
    e = np.concatenate(errs)
    assert len(e) > 30
    assert np.abs(e.mean(axis=0)).max() < 0.1  # no bias: pixel centres and texture lookup agree
    assert np.sqrt(np.mean(np.sum(e**2, axis=1))) < 0.5


def test_floor_poses_lie_on_the_floor():
    rig = studio_rig()
    b = default_board()
    poses, on_floor = board_poses(rig, b, 40, rng=0)
    assert on_floor.sum() == 6
    for T in poses[on_floor]:
        X = b.corner_points() @ T[:3, :3].T + T[:3, 3]
        np.testing.assert_allclose(X[:, 2], 0, atol=1e-12)
        np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)  # printed side up
    for T in poses:
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.linalg.det(T[:3, :3]) > 0
    p2, _ = board_poses(rig, b, 40, rng=0)
    np.testing.assert_array_equal(poses, p2)  # seeded


def test_color_response_and_inversion(tmp_path):
    rig = studio_rig(n_cameras=1, size=(200, 200))
    A = np.array([[[0.5, 0, 0, 10.0], [0, 1, 0, 0], [0, 0, 1, 0]]])
    a = write_calibration_footage(tmp_path / "a", rig, n_frames=1, noise_sigma=0, blur_sigma=0, rng=0)
    b = write_calibration_footage(tmp_path / "b", rig, n_frames=1, color_responses=A, noise_sigma=0, blur_sigma=0, rng=0)
    write_calibration_footage(tmp_path / "c", rig, n_frames=1, noise_sigma=0, blur_sigma=0, inverted=True, rng=0)
    ia = cv2.imread(str(tmp_path / "a/c0/000000.png"))[:, :, ::-1].astype(float)
    ib = cv2.imread(str(tmp_path / "b/c0/000000.png"))[:, :, ::-1].astype(float)
    ic = cv2.imread(str(tmp_path / "c/c0/000000.png"))[:, :, ::-1].astype(float)
    assert np.abs(ib[:, :, 0] - (0.5 * ia[:, :, 0] + 10)).max() <= 1.0  # rounding of both
    np.testing.assert_array_equal(ib[:, :, 1:], ia[:, :, 1:])
    np.testing.assert_array_equal(ic, 255 - ia)
    assert a.board == b.board


def test_noise_is_seeded(tmp_path):
    rig = studio_rig(n_cameras=2, size=(160, 160))
    write_calibration_footage(tmp_path / "a", rig, n_frames=2, rng=5, workers=1)
    write_calibration_footage(tmp_path / "b", rig, n_frames=2, rng=5, workers=2)
    for cam in ("c0", "c1"):
        x = cv2.imread(str(tmp_path / "a" / cam / "000001.png"))
        y = cv2.imread(str(tmp_path / "b" / cam / "000001.png"))
        np.testing.assert_array_equal(x, y)  # the same whatever the number of workers


def test_bad_input(tmp_path):
    rig = studio_rig(n_cameras=2, size=(160, 160))
    with pytest.raises(TypeError, match="rig must be a Rig"):
        write_calibration_footage(tmp_path, [1, 2])
    with pytest.raises(ValueError, match="n_frames must be >= 1"):
        write_calibration_footage(tmp_path, rig, n_frames=0)
    with pytest.raises(ValueError, match="board must be one of"):
        write_calibration_footage(tmp_path, rig, board="circles")
    with pytest.raises(ValueError, match=r"color_responses must have shape \(2, 3, 4\)"):
        write_calibration_footage(tmp_path, rig, color_responses=np.zeros((3, 3, 4)))
    with pytest.raises(ValueError, match="noise_sigma must be >= 0"):
        write_calibration_footage(tmp_path, rig, noise_sigma=-1)
    with pytest.raises(ValueError, match="floor_fraction \\+ close_fraction must be <= 1"):
        board_poses(rig, default_board(), 10, floor_fraction=0.7, close_fraction=0.5)


def test_inverted_print_is_detected_without_a_flag(tmp_path):
    rig = studio_rig(size=(400, 400)).subset(["c0"])
    fo = write_calibration_footage(tmp_path, rig, n_frames=8, inverted=True, workers=1, rng=4)
    found = []
    for f in range(8):
        d = detect_board(cv2.imread(str(tmp_path / "c0" / f"{f:06d}.png"), cv2.IMREAD_GRAYSCALE), fo.board)
        if d is not None:
            found.append(d.inverted)
    assert found and all(found)


def test_origin_board_lies_on_the_floor_at_the_world_origin():
    from studiocap.simulate.boards import board_poses, default_board
    from studiocap.simulate.rig import studio_rig

    rig = studio_rig(size=(200, 200))
    poses, on_floor = board_poses(rig, default_board(), 10, origin_board=True, rng=0)
    assert on_floor[0]
    np.testing.assert_allclose(poses[0], np.diag([1.0, -1.0, -1.0, 1.0]))
    other, _ = board_poses(rig, default_board(), 10, origin_board=False, rng=0)
    assert not np.allclose(other[0], poses[0])


def test_default_chessboard_is_not_symmetric_under_a_half_turn():
    from studiocap.simulate.boards import default_board

    b = default_board("chessboard")
    # odd x odd squares look the same turned by 180 deg: corner 0 would be ambiguous
    assert (b.squares_x * b.squares_y) % 2 == 0
