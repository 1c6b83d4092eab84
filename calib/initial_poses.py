"""Initial camera and board poses of a rig from single-camera board poses.

Along a maximum-weight spanning tree of the overlap graph (:mod:`calib.overlap`) from the
reference camera, the relative pose of each tree edge is the one, among the per-frame
estimates ``T_j,f @ inv(T_i,f)``, with the smallest median reprojection error over all
shared frames (robust to a bad view). These poses start the bundle adjustment
(:mod:`calib.bundle_adjustment`). Sect. 4 (calibration).

Poses are world -> camera, ``X_cam = R @ X + t`` (world = the reference camera here),
and board -> world ``X = R_b @ X_board + t_b``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from .boards import Board
from .detect import Detection
from .overlap import spanning_tree

__all__ = ["initial_poses"]


def _T(rvec: Any, tvec: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, float).reshape(3)
    return T


def _reproj(T_board_cam: np.ndarray, pts: np.ndarray, uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> float:
    rv = cv2.Rodrigues(T_board_cam[:3, :3])[0]
    proj, _ = cv2.projectPoints(pts, rv, T_board_cam[:3, 3], K, dist)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - uv) ** 2, axis=1))))


def initial_poses(
    board_in_camera: Sequence[dict[int, np.ndarray]],
    per_camera: Sequence[dict[int, Detection]],
    board: Board,
    Ks: Sequence[np.ndarray],
    dists: Sequence[np.ndarray],
    overlap: np.ndarray,
    *,
    reference: int = 0,
) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Camera poses in the reference camera's frame and board poses, from single-camera board poses.

    Parameters
    ----------
    board_in_camera : per camera, frame -> (4, 4) board -> camera transform
    per_camera : per camera, frame -> Detection
    board, Ks, dists : the board and each camera's intrinsics
    overlap : (n, n) int
    reference : int

    Returns
    -------
    cameras : (n, 4, 4) float64
        World (= reference camera) -> camera transforms.
    boards : dict frame -> (4, 4) float64
        Board -> world, from the camera that saw the most corners in that frame.
    """
    n = len(board_in_camera)
    pts3 = board.corner_points()
    cams = np.full((n, 4, 4), np.nan)
    cams[reference] = np.eye(4)
    for child, parent in spanning_tree(overlap, reference=reference):
        shared = sorted(set(board_in_camera[child]) & set(board_in_camera[parent]))
        best, best_err = None, np.inf
        cands = [board_in_camera[child][f] @ np.linalg.inv(board_in_camera[parent][f]) for f in shared]
        for T_cp in cands:
            errs = [
                _reproj(T_cp @ board_in_camera[parent][f], pts3[per_camera[child][f].ids], per_camera[child][f].corners,
                        Ks[child], dists[child])
                for f in shared
            ]
            e = float(np.median(errs))
            if e < best_err:
                best, best_err = T_cp, e
        cams[child] = best @ cams[parent]
    boards: dict[int, np.ndarray] = {}
    frames = sorted(set().union(*[set(b) for b in board_in_camera]))
    for f in frames:
        seen = [c for c in range(n) if f in board_in_camera[c] and np.all(np.isfinite(cams[c]))]
        if not seen:
            continue
        c = max(seen, key=lambda k: len(per_camera[k][f].ids))
        boards[f] = np.linalg.inv(cams[c]) @ board_in_camera[c][f]
    return cams, boards
