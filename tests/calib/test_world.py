"""World frame: from floor boards, from one board, and the change of frame itself."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import Board
from calib.world import apply_world_frame, board_frame, floor_frame
from toolkit.camera import look_at

BOARD = Board("charuco", 6, 5, 0.1, 0.07, "DICT_4X4_50")


def T_of(R, t):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def floor_board(x, y, spin):
    c, s = np.cos(spin), np.sin(spin)
    ex = np.array([c, s, 0.0])
    ez = np.array([0.0, 0.0, -1.0])  # printed side up
    return T_of(np.stack([ex, np.cross(ez, ex), ez], axis=1), [x, y, 0.0])


def scene():
    cams = [look_at(f"c{i}", [4 * np.cos(a), 4 * np.sin(a), 2.0 + 0.3 * (i % 2)], [0, 0, 1], size=(640, 480), focal_px=500.0)
            for i, a in enumerate(np.radians([0, 90, 180, 270]))]
    cams_T = np.array([T_of(c.R, c.t) for c in cams])
    standing = T_of(cv2.Rodrigues(np.array([1.2, 0.3, 0.1]))[0], [0.2, 0.1, 1.1])
    boards = {0: floor_board(0.3, -0.2, 0.4), 1: standing, 2: floor_board(-0.5, 0.6, 2.0), 3: floor_board(0.1, 0.1, -1.0)}
    return cams, cams_T, boards


def scrambled(cams_T, boards):
    """The same scene in an arbitrary frame (as a calibration in camera 1's frame would be)."""
    G = T_of(cv2.Rodrigues(np.array([0.3, -0.7, 1.1]))[0], [1.0, -2.0, 0.5])  # true -> other
    Gi = np.linalg.inv(G)
    return np.array([T @ Gi for T in cams_T]), {f: G @ T for f, T in boards.items()}


def test_floor_frame_recovers_the_true_frame():
    cams, cams_T, boards = scene()
    c2, b2 = scrambled(cams_T, boards)
    wf = floor_frame(c2, b2, BOARD, reference=0)
    assert wf.floor_frames.tolist() == [0, 2, 3]
    assert "3 board(s) lying on the floor" in wf.description
    c3, b3 = apply_world_frame(wf, c2, b2)
    centres = np.array([-T[:3, :3].T @ T[:3, 3] for T in c3])
    true_c = np.array([c.centre for c in cams])
    np.testing.assert_allclose(centres[:, 2], true_c[:, 2], atol=1e-9)  # heights above the floor
    # origin below the centroid of the cameras (here the true origin), +X towards camera 0
    np.testing.assert_allclose(centres, true_c - [true_c[:, 0].mean(), true_c[:, 1].mean(), 0], atol=1e-9)
    for f in (0, 2, 3):
        pts = BOARD.corner_points() @ b3[f][:3, :3].T + b3[f][:3, 3]
        np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-9)


def test_floor_frame_without_floor_boards_uses_camera_up():
    cams, cams_T, boards = scene()
    wf = floor_frame(cams_T, {1: boards[1]}, BOARD)
    assert "no board lying on the floor" in wf.description and len(wf.floor_frames) == 0
    # the cameras look slightly down: their mean up is close to, not exactly, +Z
    assert wf.R[2] @ [0, 0, 1] > np.cos(np.radians(20))


def test_board_frame_hand_worked():
    T = floor_board(1.0, 2.0, np.pi / 2)  # board x along world +Y
    wf = board_frame({5: T}, 5)
    np.testing.assert_allclose(wf.R, [[0, 1, 0], [-1, 0, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(wf.origin, [1.0, 2.0, 0.0])
    with pytest.raises(ValueError, match="frame 4 has no board pose"):
        board_frame({5: T}, 4)


def test_apply_world_frame_keeps_projections():
    cams, cams_T, boards = scene()
    wf = board_frame(boards, 2)
    c2, b2 = apply_world_frame(wf, cams_T, boards)
    for f in boards:
        for c in range(len(cams)):
            np.testing.assert_allclose(c2[c] @ b2[f], cams_T[c] @ boards[f], atol=1e-12)  # board -> camera unchanged
