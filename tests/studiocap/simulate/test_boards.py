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


def _facing_pose(board, centre, towards):
    """Board -> world of ``board`` centred at ``centre`` with its printed side (board -z) towards ``towards``."""
    ez = np.asarray(centre, float) - np.asarray(towards, float)
    ez /= np.linalg.norm(ez)
    ex = np.cross([0.0, 0.0, 1.0], ez)
    ex /= np.linalg.norm(ex)
    T = np.eye(4)
    T[:3, :3] = np.stack([ex, np.cross(ez, ex), ez], axis=1)
    w, h = board.extent_m
    T[:3, 3] = np.asarray(centre, float) - T[:3, :3] @ [w / 2, h / 2, 0.0]
    return T


def test_board_views_needs_the_printed_side_the_whole_pattern_and_large_enough_squares():
    from studiocap.simulate.boards import MIN_SQUARE_PX, board_views
    from toolkit.camera import Rig, look_at

    cam = look_at("c0", [0.0, -4.0, 1.0], [0.0, 0.0, 1.0], size=(640, 480), focal_px=400.0)
    b = default_board("chessboard", image_width=640)  # squares of 0.155 m
    at = lambda d: _facing_pose(b, [0.0, d - 4.0, 1.0], cam.centre)  # noqa: E731 - d metres from the camera
    near = at(3.0)  # squares 0.155 * 400 / 3 = 20.7 px: counted
    far = at(0.155 * 400 / (MIN_SQUARE_PX["chessboard"] - 1))  # squares 7 px: too small
    back = near.copy()
    back[:3, [0, 2]] *= -1  # turned round: the camera sees the back of the card
    aside = near.copy()
    aside[0, 3] += 2.4  # half the pattern beyond the image's edge: a chessboard is found whole or not at all
    views = board_views(Rig((cam,)), b, [near, far, back, aside])
    np.testing.assert_array_equal(views, [[True, False, False, False]])
    assert board_views(Rig((cam,)), b, np.empty((0, 4, 4))).shape == (1, 0)


def test_min_views_re_aims_frames_at_a_camera_that_sees_few_boards_and_nothing_else():
    from studiocap.simulate.boards import board_views

    rig = studio_rig(size=(512, 512))
    b = default_board(image_width=512)
    drawn, floor = board_poses(rig, b, 30, origin_board=True, rng=3)
    assert board_views(rig, b, drawn).sum(axis=1).min() < 4  # c1 sees the board in 3 frames
    gen = np.random.default_rng(3)
    poses, floor2 = board_poses(rig, b, 30, origin_board=True, min_views=4, rng=gen)
    assert board_views(rig, b, poses).sum(axis=1).min() >= 4
    np.testing.assert_array_equal(floor2, floor)
    moved = np.flatnonzero((poses != drawn).any(axis=(1, 2)))
    assert 1 <= len(moved) <= 3 and not floor[moved].any()  # a few frames, never a floor frame
    # the caller's stream goes on as without re-aiming (the chessboard of a session is drawn next)
    again = np.random.default_rng(3)
    board_poses(rig, b, 30, origin_board=True, rng=again)
    assert gen.integers(1 << 62) == again.integers(1 << 62)
    # where every camera sees the board in min_views frames, nothing changes
    ok, _ = board_poses(rig, b, 30, origin_board=True, rng=0)
    np.testing.assert_array_equal(board_poses(rig, b, 30, origin_board=True, min_views=4, rng=0)[0], ok)
    # too few frames to give every camera its views: as many as the frames allow, no error
    assert board_poses(rig, b, 2, origin_board=True, min_views=4, rng=0)[0].shape == (2, 4, 4)
    with pytest.raises(ValueError, match="min_views must be >= 0"):
        board_poses(rig, b, 10, min_views=-1)
