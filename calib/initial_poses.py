"""Initial camera and board poses of a rig from single-camera board poses.

Along a maximum-weight spanning tree of the overlap graph (:mod:`calib.overlap`) from the
reference camera, the relative pose of each tree edge is the one, among the per-frame
estimates ``T_j,f @ inv(T_i,f)``, with the smallest median reprojection error over all
shared frames (robust to a bad view). These poses start the bundle adjustment
(:mod:`calib.bundle_adjustment`). Sect. 4 (calibration).

Poses are world -> camera, ``X_cam = R @ X + t`` (world = the reference camera here),
and board -> world ``X = R_b @ X_board + t_b``.

A chessboard of odd x odd squares looks the same after a half turn, so two cameras may
number its corners from opposite ends. :func:`align_symmetric_numbering` gives every
camera the numbering of its parent in the spanning tree: of the two numberings of the
child (as detected, or reversed = the board turned by half a turn in its plane), the one
whose per-frame relative poses agree over the shared views. Views of a board that did
not move between the shared frames cannot tell the two apart; such pairs are reported.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from typing import NamedTuple

from .boards import Board
from .detect import Detection
from .overlap import spanning_tree

__all__ = ["initial_poses", "half_turn", "align_symmetric_numbering", "NumberingChoice"]


def _T(rvec: Any, tvec: Any) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0]
    T[:3, 3] = np.asarray(tvec, float).reshape(3)
    return T


def _reproj(T_board_cam: np.ndarray, pts: np.ndarray, uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> float:
    rv = cv2.Rodrigues(T_board_cam[:3, :3])[0]
    proj, _ = cv2.projectPoints(pts, rv, T_board_cam[:3, 3], K, dist)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - uv) ** 2, axis=1))))


def half_turn(board: Board) -> np.ndarray:
    """The board -> board transform ``(4, 4)`` that maps corner ``i`` to corner ``n - 1 - i``.

    Half a turn about the board's normal through the centre of its corner grid.
    """
    pts = board.corner_points()
    c = pts.mean(axis=0)
    F = np.diag([-1.0, -1.0, 1.0, 1.0])
    F[:2, 3] = 2 * c[:2]
    return F


class NumberingChoice(NamedTuple):
    """What :func:`align_symmetric_numbering` did.

    Attributes
    ----------
    board_in_camera, per_camera
        The inputs with the reversed cameras' numbering reversed.
    reversed : list of int
        Cameras whose numbering was reversed.
    ambiguous : list of (int, int)
        ``(child, parent)`` pairs whose shared views could not tell the numberings apart.
    """

    board_in_camera: list[dict[int, np.ndarray]]
    per_camera: list[dict[int, Detection]]
    reversed: list[int]
    ambiguous: list[tuple[int, int]]


def _best_relative(child_T: dict[int, np.ndarray], child_d: dict[int, Detection], parent_T: dict[int, np.ndarray],
                   shared: list[int], pts3: np.ndarray, K: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, float]:
    """Among the per-frame relative poses ``T_child,f @ inv(T_parent,f)``, the one with the
    smallest median reprojection error [px] in the child over all shared frames, and that error."""
    best, best_err = np.eye(4), np.inf
    for f0 in shared:
        T_cp = child_T[f0] @ np.linalg.inv(parent_T[f0])
        e = float(np.median([_reproj(T_cp @ parent_T[f], pts3[child_d[f].ids], child_d[f].corners, K, dist)
                             for f in shared]))
        if e < best_err:
            best, best_err = T_cp, e
    return best, best_err


def align_symmetric_numbering(
    board_in_camera: Sequence[dict[int, np.ndarray]],
    per_camera: Sequence[dict[int, Detection]],
    board: Board,
    Ks: Sequence[np.ndarray],
    dists: Sequence[np.ndarray],
    overlap: np.ndarray,
    *,
    reference: int = 0,
    margin: float = 0.5,
) -> NumberingChoice:
    """One corner numbering of a half-turn-symmetric board across cameras.

    Parameters
    ----------
    board_in_camera, per_camera, board, Ks, dists, overlap, reference
        As :func:`initial_poses`; each camera's own frames numbered consistently already
        (:func:`calib.detect.consistent_numbering`).
    margin : float
        The reversed numbering is taken when its error is below ``margin`` times the
        detected one's; a pair whose two errors are within a factor ``1 / margin`` and
        both small (< 2 px) is ambiguous.

    Returns
    -------
    NumberingChoice
    """
    in_cam = [dict(b) for b in board_in_camera]
    dets = [dict(d) for d in per_camera]
    pts3 = board.corner_points()
    F = half_turn(board)
    rev: list[int] = []
    amb: list[tuple[int, int]] = []
    for child, parent in spanning_tree(overlap, reference=reference):
        shared = sorted(set(in_cam[child]) & set(in_cam[parent]))
        if not shared:
            continue
        if not all(len(d.ids) == len(pts3) for d in dets[child].values()):
            continue  # a partial chessboard detection has no reversed counterpart
        flipped_T = {f: T @ F for f, T in in_cam[child].items()}
        flipped_d = {f: d._replace(corners=d.corners[::-1].copy()) for f, d in dets[child].items()}
        e_as = _best_relative(in_cam[child], dets[child], in_cam[parent], shared, pts3, Ks[child], dists[child])[1]
        e_rev = _best_relative(flipped_T, flipped_d, in_cam[parent], shared, pts3, Ks[child], dists[child])[1]
        if e_rev < margin * e_as:
            in_cam[child], dets[child] = flipped_T, flipped_d
            rev.append(child)
        elif not e_as < margin * e_rev and max(e_as, e_rev) < 2.0:
            amb.append((child, parent))
    return NumberingChoice(board_in_camera=in_cam, per_camera=dets, reversed=rev, ambiguous=amb)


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
        best, _ = _best_relative(board_in_camera[child], per_camera[child], board_in_camera[parent], shared, pts3,
                                 Ks[child], dists[child])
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
