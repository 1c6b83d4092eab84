"""Extrinsics: overlap matrix, connectivity errors, spanning tree, bundle adjustment on exact data."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from calib.boards import Board
from calib.detect import Detection
from calib.extrinsics import (
    Observations,
    bundle_adjust,
    format_overlap,
    initial_poses,
    overlap_matrix,
    require_connected,
    spanning_tree,
)
from toolkit.camera import look_at

BOARD = Board("charuco", 6, 5, 0.08, 0.06, "DICT_4X4_50")


def test_overlap_hand_worked():
    M = overlap_matrix([[0, 1, 2], [1, 2], [5]])
    np.testing.assert_array_equal(M, [[3, 2, 0], [2, 2, 0], [0, 0, 1]])
    assert np.array_equal(M, M.T)
    assert overlap_matrix([[], [0]]).tolist() == [[0, 0], [0, 1]]


def test_format_overlap_lists_all_cameras():
    text = format_overlap(np.array([[3, 2], [2, 4]]), ["a", "bb"])
    assert text.splitlines()[0].split() == ["a", "bb"]
    assert text.splitlines()[2].split() == ["bb", "2", "4"]


def test_disconnected_graph_names_the_cut_off_cameras():
    M = overlap_matrix([[0, 1], [1, 2], [5, 6], [6]])
    with pytest.raises(ValueError, match=r"camera\(s\) c2, c3 share no board view.*reference camera c0.*\{c0, c1\}; \{c2, c3\}"):
        require_connected(M, ["c0", "c1", "c2", "c3"])
    require_connected(M[:2, :2], ["c0", "c1"])
    with pytest.raises(ValueError, match="overlap must have shape"):
        require_connected(M, ["c0"])


def test_spanning_tree_prefers_strong_edges():
    M = np.array([[9, 5, 1], [5, 9, 4], [1, 4, 9]])
    assert spanning_tree(M, reference=0) == [(1, 0), (2, 1)]
    assert spanning_tree(M, reference=2) == [(1, 2), (0, 1)]
    assert spanning_tree(np.array([[3]])) == []


def make_scene(rng, n_frames=12):
    cams = [
        look_at(f"c{i}", [3 * np.cos(a), 3 * np.sin(a), 1.5], [0, 0, 1], size=(640, 480), focal_px=500.0,
                dist=(-0.05, 0.01, 0, 0, 0))
        for i, a in enumerate(np.radians([0, 40, 80]))
    ]
    pts = BOARD.corner_points()
    boards = {}
    per_cam = [dict() for _ in cams]
    for f in range(n_frames):
        a = np.radians(40 + rng.uniform(-15, 15))
        facing = np.array([np.cos(a), np.sin(a), rng.uniform(-0.2, 0.2)])
        ez = -facing / np.linalg.norm(facing)
        ex = np.cross([0, 0, 1], ez)
        ex /= np.linalg.norm(ex)
        R = np.stack([ex, np.cross(ez, ex), ez], axis=1)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = rng.uniform(-0.4, 0.4, 3) + [0, 0, 1] - R @ [0.24, 0.2, 0]
        boards[f] = T
        X = pts @ R.T + T[:3, 3]
        for c, cam in enumerate(cams):
            uv = cam.project(X)
            per_cam[c][f] = Detection(np.arange(len(pts)), uv, False)
    return cams, boards, per_cam


def cam_T(cam):
    T = np.eye(4)
    T[:3, :3] = cam.R
    T[:3, 3] = cam.t
    return T


def test_initial_poses_and_bundle_adjust_recover_exact_scene():
    rng = np.random.default_rng(0)
    cams, boards, per_cam = make_scene(rng)
    # single-camera board poses, exact: board -> camera = camera @ board
    in_cam = [{f: cam_T(c) @ T for f, T in boards.items()} for c in cams]
    M = overlap_matrix([list(d) for d in per_cam])
    Ks = [c.K for c in cams]
    ds = [c.dist for c in cams]
    init, b0 = initial_poses(in_cam, per_cam, BOARD, Ks, ds, M, reference=0)
    # world = camera 0's frame
    for c, cam in enumerate(cams):
        np.testing.assert_allclose(init[c], cam_T(cam) @ np.linalg.inv(cam_T(cams[0])), atol=1e-9)
    # perturb and adjust, intrinsics included
    noisy = init.copy()
    for c in (1, 2):
        noisy[c][:3, :3] = cv2.Rodrigues(rng.normal(0, 0.01, 3))[0] @ noisy[c][:3, :3]
        noisy[c][:3, 3] += rng.normal(0, 0.02, 3)
    Kn = [K * [[1.01], [1.0], [1]] for K in Ks]
    obs = Observations.from_detections(per_cam, BOARD)
    ba = bundle_adjust(obs, noisy, Kn, ds, b0, reference=0, fix_k3=True)
    assert ba.rms_px < 1e-3  # from about 5 px at the start
    for c, cam in enumerate(cams):
        np.testing.assert_allclose(ba.cameras[c], init[c], atol=2e-3)
        np.testing.assert_allclose(ba.Ks[c], cam.K, atol=0.5)  # from 5 px off; weakly constrained here
    np.testing.assert_allclose(ba.cameras[0], np.eye(4))  # the gauge
    assert ba.residuals.shape == (len(obs.camera), 2) and ba.camera_rms_px.shape == (3,)


def test_bundle_adjust_is_robust_to_a_bad_corner():
    rng = np.random.default_rng(1)
    cams, boards, per_cam = make_scene(rng)
    d = per_cam[1][3]
    corners = d.corners.copy()
    corners[5] += [25.0, -18.0]  # one wrong corner
    per_cam[1][3] = d._replace(corners=corners)
    init = np.array([cam_T(c) @ np.linalg.inv(cam_T(cams[0])) for c in cams])
    b0 = {f: cam_T(cams[0]) @ T for f, T in boards.items()}
    obs = Observations.from_detections(per_cam, BOARD)
    ba = bundle_adjust(obs, init, [c.K for c in cams], [c.dist for c in cams], b0, refine_intrinsics=False)
    res = np.linalg.norm(ba.residuals, axis=1)
    assert res.max() > 20  # the bad corner keeps its error...
    assert np.median(res) < 0.01  # ...and does not drag the rest
    for c in range(3):
        np.testing.assert_allclose(ba.cameras[c][:3, 3], init[c][:3, 3], atol=2e-3)


def test_bundle_adjust_bad_input():
    rng = np.random.default_rng(2)
    cams, boards, per_cam = make_scene(rng, n_frames=3)
    obs = Observations.from_detections(per_cam, BOARD)
    init = np.array([cam_T(c) for c in cams])
    with pytest.raises(ValueError, match="reference must be <= 2"):
        bundle_adjust(obs, init, [c.K for c in cams], [c.dist for c in cams], boards, reference=3)
    with pytest.raises(ValueError, match="refine_intrinsics must have one flag per camera"):
        bundle_adjust(obs, init, [c.K for c in cams], [c.dist for c in cams], boards, refine_intrinsics=[True])
    with pytest.raises(ValueError, match="needs observations"):
        bundle_adjust(obs, init, [c.K for c in cams], [c.dist for c in cams], {})
