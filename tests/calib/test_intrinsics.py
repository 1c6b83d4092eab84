"""Intrinsics: recovery from exact projections, locking, outlier views, OpenCV's real chessboard photos."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import Board
from calib.detect import Detection, detect_board
from calib.intrinsics import calibrate_intrinsics
from toolkit.camera import look_at

BOARD = Board("charuco", 8, 6, 0.05, 0.035, "DICT_4X4_50")


def synthetic_views(cam, n, rng, noise_px=0.0):
    """Board views of ``cam``: exact projections (plus noise), partial where out of frame."""
    pts = BOARD.corner_points()
    dets = []
    for _ in range(n):
        R = cv2.Rodrigues(rng.uniform(-0.5, 0.5, 3))[0]
        t = np.array([rng.uniform(-0.15, 0.05), rng.uniform(-0.12, 0.02), rng.uniform(0.6, 1.0)])
        X = pts @ R.T + t
        uv = cv2.projectPoints(X, np.zeros(3), np.zeros(3), cam.K, cam.dist)[0].reshape(-1, 2)
        uv = uv + noise_px * rng.normal(size=uv.shape)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
        ids = np.flatnonzero(inside)
        dets.append(Detection(ids, uv[ids], False) if len(ids) >= 6 else None)
    return dets


CAM = look_at("c0", [0, -3, 1], [0, 0, 1], size=(640, 480), focal_px=600.0, dist=(-0.1, 0.03, 0.001, -0.0005, 0.0))


def test_exact_projections_recover_the_camera():
    dets = synthetic_views(CAM, 12, np.random.default_rng(0))
    r = calibrate_intrinsics(dets, BOARD, CAM.size, fix_k3=True)
    assert r.rms_px < 1e-3
    np.testing.assert_allclose(r.K, CAM.K, atol=0.05)
    np.testing.assert_allclose(r.dist, CAM.dist, atol=1e-4)
    assert len(r.frames) == sum(d is not None for d in dets) and len(r.rejected) == 0
    assert r.view_errors_px.shape == r.frames.shape and r.rvecs.shape == (len(r.frames), 3)


def test_noise_gives_rms_of_the_noise():
    dets = synthetic_views(CAM, 20, np.random.default_rng(1), noise_px=0.3)
    r = calibrate_intrinsics(dets, BOARD, CAM.size)
    # RMS of 2-D noise of sigma 0.3 per axis: 0.3 * sqrt(2), less the fitted degrees of freedom
    assert 0.3 < r.rms_px < 0.43
    assert abs(r.K[0, 0] - 600) / 600 < 0.01


def test_outlier_view_is_dropped():
    rng = np.random.default_rng(2)
    dets = synthetic_views(CAM, 12, rng, noise_px=0.1)
    bad = next(i for i, d in enumerate(dets) if d is not None)
    d = dets[bad]
    dets[bad] = d._replace(corners=d.corners + rng.normal(0, 15, d.corners.shape))
    r = calibrate_intrinsics(dets, BOARD, CAM.size, fix_k3=True)
    assert bad in r.rejected and bad not in r.frames
    assert r.rms_px < 0.2


def test_outlier_corners_are_left_out_of_the_fit_and_of_its_rms():
    rng = np.random.default_rng(4)
    dets = synthetic_views(CAM, 12, rng, noise_px=0.1)
    for i in (1, 4, 7):  # one corner of three views, 3 px off (the views stay below the view cut)
        d = dets[i]
        c = d.corners.copy()
        c[0] += 3.0
        dets[i] = d._replace(corners=c)
    r = calibrate_intrinsics(dets, BOARD, CAM.size, fix_k3=True)
    assert r.corners_left_out == 3 and len(r.rejected) == 0
    assert r.rms_px < 0.2  # the noise alone: the three corners are not in it
    np.testing.assert_allclose(r.K[0, 0], 600.0, rtol=5e-3)


def test_lock_keeps_the_given_intrinsics():
    dets = synthetic_views(CAM, 5, np.random.default_rng(3))
    r = calibrate_intrinsics(dets, BOARD, CAM.size, K=CAM.K, dist=CAM.dist, lock=True)
    np.testing.assert_array_equal(r.K, CAM.K)
    assert r.rms_px < 1e-4  # exact data, exact intrinsics: only the poses are solved


def test_bad_input():
    dets = synthetic_views(CAM, 5, np.random.default_rng(4))
    with pytest.raises(ValueError, match="at least 3 views"):
        calibrate_intrinsics([None, dets[0], None], BOARD, CAM.size)
    with pytest.raises(ValueError, match="lock=True needs both K and dist"):
        calibrate_intrinsics(dets, BOARD, CAM.size, lock=True)
    with pytest.raises(ValueError, match="K must have shape"):
        calibrate_intrinsics(dets, BOARD, CAM.size, K=np.eye(2))
    with pytest.raises(ValueError, match="image_size must be"):
        calibrate_intrinsics(dets, BOARD, (0, 480))
    with pytest.raises(TypeError, match="board must be a Board"):
        calibrate_intrinsics(dets, "board", CAM.size)


# OpenCV's reference (README of the data folder, from OpenCV's own test)
REF_K = np.array([532.80992189, 532.93346422, 342.4952186, 233.8879292])
REF_DIST = np.array([-0.281325576, 0.0291130406, 0.0012123433, -0.000140825372, 0.154865844])


def test_real_left_camera_matches_opencv_reference(opencv_chessboard_dir):
    board = Board("chessboard", 10, 7, 1.0)  # 9 x 6 inner corners, unit squares
    files = sorted(opencv_chessboard_dir.glob("left*.jpg"))
    dets = [detect_board(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE), board) for f in files]
    assert len(files) == 13 and all(d is not None for d in dets)
    r = calibrate_intrinsics(dets, board, (640, 480))
    assert len(r.frames) == 13
    assert abs(r.rms_px - 0.196334638034) < 0.01
    K = np.array([r.K[0, 0], r.K[1, 1], r.K[0, 2], r.K[1, 2]])
    assert np.abs(K - REF_K).sum() < 10
    assert np.abs(r.dist - REF_DIST).sum() < 0.05
