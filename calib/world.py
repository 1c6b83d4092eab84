"""The world frame of a calibrated rig: +Z up, metres, floor at z = 0 (FORMATS.md).

Two definitions:

- ``"floor"`` (default), from the floor plane of the board poses. The rough up
  direction is minus the mean of the cameras' image-y axes (studio cameras stand
  upright). Boards lying flat (printed side within 20 deg of up) at the lowest height
  (within 5 cm) are the floor boards; a plane fitted to all their corners is the floor
  (z = 0) and its normal +Z. The origin is the floor point below the centroid of the
  camera centres and +X points from there towards the reference camera. Without any
  floor board, up stays the cameras' mean up and z = 0 goes through the lowest board
  corner seen (said so in the returned description).
- ``("board", frame)``: the board lying on the floor at ``frame`` defines the frame:
  origin at the board's origin corner, +X along the board's x axis, +Z out of the
  printed side (= minus the board's z), +Y = Z x X.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .boards import Board

__all__ = ["WorldFrame", "apply_world_frame", "board_frame", "floor_frame"]


class WorldFrame(NamedTuple):
    """A change of world frame: ``X_new = R @ (X_old - origin)``.

    Attributes
    ----------
    R : (3, 3) float64
    origin : (3,) float64
        The new origin in old coordinates [m].
    floor_frames : (k,) int64
        Frames whose board was taken to lie on the floor.
    description : str
        How the frame was defined (written to the rig's metadata).
    """

    R: np.ndarray
    origin: np.ndarray
    floor_frames: np.ndarray
    description: str


def _camera_up(cameras: np.ndarray) -> np.ndarray:
    up = -np.sum(cameras[:, 1, :3], axis=0)  # rows of R: camera y axis in the world
    return up / np.linalg.norm(up)


def _frame_from(up: np.ndarray, origin: np.ndarray, x_hint: np.ndarray) -> np.ndarray:
    z = up / np.linalg.norm(up)
    x = x_hint - (x_hint @ z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def floor_frame(
    cameras: np.ndarray,
    boards: dict[int, np.ndarray],
    board: Board,
    *,
    reference: int = 0,
    max_tilt_deg: float = 20.0,
    height_tol_m: float = 0.05,
) -> WorldFrame:
    """World frame from the floor plane of the board poses (see the module docstring).

    Parameters
    ----------
    cameras : (n, 4, 4) float
        World -> camera transforms in the current frame.
    boards : dict frame -> (4, 4) float
        Board -> world transforms.
    board : Board
    reference : int
        The camera +X points to.
    """
    cameras = np.asarray(cameras, dtype=float)
    centres = np.array([-T[:3, :3].T @ T[:3, 3] for T in cameras])
    up = _camera_up(cameras)
    pts = board.corner_points()
    cand, heights = [], []
    for f, T in boards.items():
        facing = -T[:3, 2]
        if facing @ up > np.cos(np.radians(max_tilt_deg)):
            cand.append(f)
            heights.append(float((T[:3, :3] @ pts.mean(axis=0) + T[:3, 3]) @ up))
    if cand:
        h0 = min(heights)
        floor = np.array(sorted(f for f, h in zip(cand, heights) if h - h0 < height_tol_m), dtype=np.int64)
        P = np.concatenate([pts @ boards[int(f)][:3, :3].T + boards[int(f)][:3, 3] for f in floor])
        c = P.mean(axis=0)
        normal = np.linalg.svd(P - c)[2][2]
        if normal @ up < 0:
            normal = -normal
        up = normal
        desc = f"floor: plane of the {len(floor)} board(s) lying on the floor (frames {floor.tolist()}), +Z up"
        below = c
    else:
        floor = np.zeros(0, dtype=np.int64)
        allp = np.concatenate([pts @ T[:3, :3].T + T[:3, 3] for T in boards.values()]) if boards else centres
        below = allp[np.argmin(allp @ up)]
        desc = "floor: no board lying on the floor was seen; +Z from the cameras' mean up, z = 0 at the lowest board corner"
    mid = centres.mean(axis=0)
    origin = mid - ((mid - below) @ up) * up
    R = _frame_from(up, origin, centres[reference] - origin)
    return WorldFrame(R=R, origin=origin, floor_frames=floor, description=desc + "; origin below the cameras' centroid, +X towards the reference camera")


def board_frame(boards: dict[int, np.ndarray], frame: int) -> WorldFrame:
    """World frame of the board lying on the floor at ``frame`` (see the module docstring)."""
    if frame not in boards:
        raise ValueError(f"frame {frame} has no board pose (the board was not seen then); frames with a pose: {sorted(boards)[:20]}...")
    T = boards[frame]
    ex, ez = T[:3, 0], -T[:3, 2]
    R = np.stack([ex, np.cross(ez, ex), ez])
    return WorldFrame(R=R, origin=T[:3, 3].copy(), floor_frames=np.array([frame], dtype=np.int64),
                      description=f"board: the board of frame {frame} lies on the floor; origin at its origin corner, +X along its x, +Z out of its printed side")


def apply_world_frame(frame: WorldFrame, cameras: np.ndarray, boards: dict[int, np.ndarray]) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Express camera (world -> camera) and board (board -> world) transforms in the new frame."""
    W = np.eye(4)
    W[:3, :3] = frame.R
    W[:3, 3] = -frame.R @ frame.origin  # old -> new
    Winv = np.linalg.inv(W)
    cams = np.array([T @ Winv for T in np.asarray(cameras, dtype=float)])
    return cams, {f: W @ T for f, T in boards.items()}

