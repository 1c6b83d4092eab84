"""Board detection: exact corner positions on a drawn board, inverted prints, folders, summaries."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import Board
from calib.detect import (
    CameraDetections,
    Detection,
    detect_board,
    detect_cameras,
    detection_counts,
    list_camera_sources,
    require_detections,
)

P = 24  # px per square
M = 30  # margin [px]


def drawn(board: Board) -> np.ndarray:
    """The pattern pasted on white paper: inner corner (i, j) lies at pixel ((i+1) P - 0.5 + M, ...)."""
    pat = board.pattern_image(px_per_square=P)
    img = np.full((pat.shape[0] + 2 * M, pat.shape[1] + 2 * M), 255, np.uint8)
    img[M : M + pat.shape[0], M : M + pat.shape[1]] = pat
    return cv2.GaussianBlur(img, (0, 0), 0.7)


def expected(board: Board, ids: np.ndarray) -> np.ndarray:
    cols = ids % (board.squares_x - 1)
    rows = ids // (board.squares_x - 1)
    return np.stack([(cols + 1) * P - 0.5 + M, (rows + 1) * P - 0.5 + M], axis=1)


BOARDS = {
    "charuco": Board("charuco", 6, 5, 0.04, 0.03, "DICT_4X4_50"),
    "chessboard": Board("chessboard", 7, 5, 0.04),
}


@pytest.mark.parametrize("kind", ["charuco", "chessboard"])
@pytest.mark.parametrize("invert", [False, True])
def test_corners_exact_on_drawn_board(kind, invert):
    b = BOARDS[kind]
    img = drawn(b)
    if invert:
        img = 255 - img
    d = detect_board(img, b)
    assert d is not None
    assert d.inverted == invert
    assert len(d.ids) == b.n_corners
    assert np.all(np.diff(d.ids) > 0)
    np.testing.assert_allclose(d.corners, expected(b, d.ids), atol=0.1)


def test_rgb_input_same_as_grey():
    b = BOARDS["charuco"]
    g = drawn(b)
    d1 = detect_board(g, b)
    d2 = detect_board(np.repeat(g[:, :, None], 3, axis=2), b)
    np.testing.assert_array_equal(d1.ids, d2.ids)
    np.testing.assert_allclose(d1.corners, d2.corners)


def test_partial_charuco_view_is_used():
    b = BOARDS["charuco"]
    img = drawn(b)
    cut = img[:, : M + 3 * P + P // 2]  # the left half of the board only
    d = detect_board(cut, b)
    assert d is not None and 4 <= len(d.ids) < b.n_corners
    np.testing.assert_allclose(d.corners, expected(b, d.ids), atol=0.1)
    assert detect_board(img[:, : M + 3 * P + P // 2], BOARDS["charuco"], min_corners=b.n_corners) is None


@pytest.mark.parametrize("kind", ["charuco", "chessboard"])
def test_empty_image_finds_nothing(kind):
    assert detect_board(np.full((120, 160), 128, np.uint8), BOARDS[kind]) is None


def test_bad_input():
    b = BOARDS["charuco"]
    with pytest.raises(ValueError, match="image must be"):
        detect_board(np.zeros((4, 4, 2), np.uint8), b)
    with pytest.raises(TypeError, match="image must be uint8"):
        detect_board(np.zeros((40, 40)), b)
    with pytest.raises(TypeError, match="board must be a Board"):
        detect_board(np.zeros((40, 40), np.uint8), "charuco")
    with pytest.raises(ValueError, match="min_corners must be >= 4"):
        detect_board(np.zeros((40, 40), np.uint8), b, min_corners=3)


def write_cam(folder, images):
    folder.mkdir(parents=True)
    for i, img in enumerate(images):
        cv2.imwrite(str(folder / f"{i:06d}.png"), img)


def test_folder_detection_and_counts(tmp_path):
    b = BOARDS["charuco"]
    board_img = drawn(b)
    blank = np.full_like(board_img, 200)
    write_cam(tmp_path / "c10", [board_img, blank, board_img])
    write_cam(tmp_path / "c2", [blank, board_img, board_img])
    (tmp_path / "notes.txt").write_text("ignored")
    src = list_camera_sources(tmp_path)
    assert list(src) == ["c2", "c10"]  # natural order
    seen = []
    d1 = detect_cameras(src, b, workers=1, progress=lambda n, i, t: seen.append((n, i, t)))
    d2 = detect_cameras(src, b, workers=2)
    assert sorted(seen) == [("c10", 2, 2), ("c2", 1, 2)] or sorted(x[0] for x in seen) == ["c10", "c2"]
    assert detection_counts(d1) == {"c2": (2, 3), "c10": (2, 3)}
    assert [f is None for f in d1[0].frames] == [True, False, False]
    assert d1[0].image_size == (board_img.shape[1], board_img.shape[0])
    for a, c in zip(d1, d2):  # independent of the number of workers
        for x, y in zip(a.frames, c.frames):
            assert (x is None) == (y is None)
            if x is not None:
                np.testing.assert_array_equal(x.corners, y.corners)


def test_list_camera_sources_errors(tmp_path):
    with pytest.raises(ValueError, match="no such folder"):
        list_camera_sources(tmp_path / "absent")
    with pytest.raises(ValueError, match="holds no camera folders"):
        list_camera_sources(tmp_path)


def test_require_detections_message():
    det = Detection(np.arange(6), np.zeros((6, 2)), False)
    dets = [CameraDetections("c0", (10, 10), [det] * 4), CameraDetections("c1", (10, 10), [None] * 4)]
    with pytest.raises(ValueError, match=r"camera\(s\) c1 never saw the board.*c0 4/4, c1 0/4.*board.toml matches"):
        require_detections(dets, board=BOARDS["charuco"])
    dets[1] = CameraDetections("c1", (10, 10), [det, None, None, None])
    with pytest.raises(ValueError, match="fewer than 3 frames"):
        require_detections(dets)
    require_detections(dets, min_views=1)


def test_video_sources_are_read_frame_by_frame(tmp_path):
    from calib.detect import read_frames
    from calib.pipeline import frame_loader

    b = BOARDS["chessboard"]
    img = drawn(b)
    h, w = img.shape
    vw = cv2.VideoWriter(str(tmp_path / "c0.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 10, (w, h))
    if not vw.isOpened():
        pytest.skip("this OpenCV build cannot write mp4")
    for frame in (np.full_like(img, 200), img, img):
        vw.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    vw.release()
    src = list_camera_sources(tmp_path)
    assert list(src) == ["c0"] and src["c0"].suffix == ".mp4"
    frames = list(read_frames(src["c0"], grey=True))
    assert len(frames) == 3 and frames[0].shape == (h, w)
    dets = detect_cameras(src, b, workers=1)
    assert [d is None for d in dets[0].frames] == [True, False, False]
    assert frame_loader(src)("c0", 2).shape == (h, w, 3)
    with pytest.raises(ValueError, match="cannot read frame 7"):
        frame_loader(src)("c0", 7)


def test_charuco_seen_from_behind_is_found_mirrored():
    b = BOARDS["charuco"]
    img = drawn(b)
    back = np.ascontiguousarray(img[:, ::-1])  # the print seen through from behind
    d = detect_board(back, b)
    assert d is not None and d.mirrored
    assert len(d.ids) == b.n_corners
    # the same physical corners, at their pixels in the mirrored image
    exp = expected(b, d.ids)
    exp[:, 0] = (img.shape[1] - 1) - exp[:, 0]
    np.testing.assert_allclose(d.corners, exp, atol=0.1)
    assert not detect_board(img, b, mirrored_first=True).mirrored


def test_symmetric_chessboard_numbered_alike_in_every_frame():
    from calib.detect import consistent_numbering

    b = Board("chessboard", 7, 5, 0.04)
    assert b.symmetric and not Board("chessboard", 8, 5, 0.04).symmetric
    d = detect_board(drawn(b), b)
    flipped = d._replace(corners=d.corners[::-1].copy())
    out = consistent_numbering([d, None, flipped, d])
    assert out[1] is None
    for o in (out[2], out[3]):
        np.testing.assert_allclose(o.corners, d.corners)


def test_sector_detector_finds_a_blurred_low_contrast_chessboard(monkeypatch):
    import calib.detect as det

    b = BOARDS["chessboard"]
    img = drawn(b)
    # the classic detector is made to fail: the sector-based one must take over
    monkeypatch.setattr(det.cv2, "findChessboardCorners", lambda *a, **k: (False, None))
    d = detect_board(img, b)
    assert d is not None and len(d.ids) == b.n_corners
    np.testing.assert_allclose(d.corners, expected(b, d.ids), atol=0.3)
