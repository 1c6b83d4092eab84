"""Board detection in images: chessboard and ChArUco corners, sub-pixel refined.

ChArUco boards go through OpenCV's ``cv2.aruco.CharucoDetector`` (partial views are
used: every interpolated corner counts) with ``detectInvertedMarker`` on, so boards
printed with inverted colours are found without a flag. A board seen from behind (a
print on glass or thin paper, seen through) shows the pattern mirrored: when nothing is
found the mirrored image is tried and the corners mapped back (as caliscope does).
Chessboards go through ``cv2.findChessboardCorners`` and ``cv2.cornerSubPix`` (window
5 x 5, as OpenCV's own calibration test), the inverted image, then the sector-based
``cv2.findChessboardCornersSB`` and finally the classic detector on the image upscaled
twice (small, distant boards). A chessboard must be seen whole.

A chessboard of odd x odd squares looks the same turned by half a turn, so the
detector may number its corners from either end; :func:`detect_cameras` gives them one
numbering across the frames of a camera (each view numbered like the previous one).

Detection of many cameras runs in threads (OpenCV releases the GIL), one task per
camera; the result does not depend on the number of workers.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.checks import check_camera_name, check_int
from toolkit.fileio import IMAGE_EXTENSIONS, align_footage, iter_video_frames, read_image, scan_footage

from .boards import Board

__all__ = [
    "IMAGE_EXTENSIONS",
    "CameraDetections",
    "Detection",
    "detect_board",
    "consistent_numbering",
    "detect_cameras",
    "detection_counts",
    "list_camera_sources",
    "read_frames",
    "require_detections",
]


#: Corner refinement of OpenCV's calibration test (README of the real chessboard data).
SUBPIX_WINDOW = (5, 5)
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.1)


class Detection(NamedTuple):
    """Board corners found in one image.

    Attributes
    ----------
    ids : (k,) int64
        Corner ids (see :mod:`calib.boards`), increasing.
    corners : (k, 2) float64
        Pixel positions [px], pixel (0, 0) the centre of the top-left pixel.
    inverted : bool
        Whether the board was found with inverted colours.
    mirrored : bool
        Whether the board was found in the mirrored image (seen from behind).
    """

    ids: np.ndarray
    corners: np.ndarray
    inverted: bool
    mirrored: bool = False


class CameraDetections(NamedTuple):
    """Detections of one camera over its frames.

    Attributes
    ----------
    name : str
        The camera's folder name.
    image_size : (int, int)
        ``(width, height)`` [px].
    frames : list of Detection or None
        Index = frame; ``None`` where no usable board was found.
    """

    name: str
    image_size: tuple[int, int]
    frames: list[Detection | None]

    @property
    def n_detected(self) -> int:
        return sum(d is not None for d in self.frames)


def _gray(image: Any) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if img.ndim == 2:
        return img
    raise ValueError(f"image must be (h, w) grey or (h, w, 3) RGB, got shape {img.shape}")


def _charuco_detector(board: Board) -> Any:
    params = cv2.aruco.DetectorParameters()
    params.detectInvertedMarker = True
    cparams = cv2.aruco.CharucoParameters()
    cparams.tryRefineMarkers = True
    return cv2.aruco.CharucoDetector(board.charuco_board(), cparams, params)


def _spans_plane(ids: np.ndarray, board: Board) -> bool:
    """Whether corners span two rows and two columns of the board (not collinear)."""
    cols = ids % (board.squares_x - 1)
    rows = ids // (board.squares_x - 1)
    return len(np.unique(cols)) >= 2 and len(np.unique(rows)) >= 2


def detect_board(
    image: Any,
    board: Board,
    *,
    min_corners: int = 6,
    detector: Any = None,
    mirrored_first: bool = False,
) -> Detection | None:
    """Find the board's corners in one image.

    Parameters
    ----------
    image : (h, w) uint8 grey or (h, w, 3) uint8 RGB
    board : Board
    min_corners : int, default 6
        Fewer corners (or corners on one line) count as not found.
    detector : cv2.aruco.CharucoDetector, optional
        A detector to reuse (built for ``board`` otherwise).
    mirrored_first : bool, default False
        ChArUco: look for the board seen from behind (mirrored) first, as a camera whose
        previous view was mirrored (:func:`detect_cameras` keeps this per camera).

    Returns
    -------
    Detection or None
        ``None`` when no usable board is in the image.
    """
    if not isinstance(board, Board):
        raise TypeError(f"board must be a Board, got {type(board).__name__}")
    m = check_int(min_corners, name="min_corners", minimum=4)
    gray = _gray(image)
    if gray.dtype != np.uint8:
        raise TypeError(f"image must be uint8, got {gray.dtype}")
    if board.type == "charuco":
        det = detector if detector is not None else _charuco_detector(board)
        for mirrored in ((True, False) if mirrored_first else (False, True)):
            found = _detect_charuco(gray, board, det, m, mirrored)
            if found is not None:
                return found
        return None
    return _detect_chessboard(gray, board)


def _detect_charuco(gray: np.ndarray, board: Board, det: Any, m: int, mirrored: bool) -> Detection | None:
    g = np.ascontiguousarray(gray[:, ::-1]) if mirrored else gray
    corners, ids, marker_corners, _ = det.detectBoard(g)
    if ids is None or len(ids) < m:
        return None
    ids = ids.ravel().astype(np.int64)
    order = np.argsort(ids)
    ids = ids[order]
    pts = corners.reshape(-1, 2).astype(np.float64)[order]
    if not _spans_plane(ids, board):
        return None
    inverted = False
    if marker_corners:
        # An inverted print shows white marker borders: the ring just outside a
        # marker is darker than its inside border cells in a normal print.
        c = np.asarray(marker_corners[0]).reshape(4, 2)
        centre = c.mean(axis=0)
        edge = (c[0] + c[1]) / 2
        inside = centre + 0.85 * (edge - centre)
        x, y = np.clip(np.round(inside).astype(int), 0, [g.shape[1] - 1, g.shape[0] - 1])
        inverted = bool(g[y, x] > 127)
    if mirrored:
        pts[:, 0] = (gray.shape[1] - 1) - pts[:, 0]
    return Detection(ids=ids, corners=pts, inverted=inverted, mirrored=mirrored)


#: Images whose longer side is below this are also searched upscaled twice [px].
UPSCALE_BELOW_PX = 1300
#: The sector-based detector searches images scaled to at most this longer side [px].
SB_MAX_SIDE_PX = 1280


def _detect_chessboard(gray: np.ndarray, board: Board) -> Detection | None:
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    ids = np.arange(board.n_corners, dtype=np.int64)
    for flipped in (False, True):
        g = 255 - gray if flipped else gray
        found, corners = cv2.findChessboardCorners(g, board.pattern_size, flags=flags)
        if found:
            corners = cv2.cornerSubPix(g, corners, SUBPIX_WINDOW, (-1, -1), SUBPIX_CRITERIA)
            pts, inverted = _orient_chessboard(gray, corners.reshape(-1, 2).astype(np.float64), board)
            return Detection(ids=ids, corners=pts, inverted=inverted)
    # The sector-based detector copes with blur, low contrast and perspective where the
    # classic one gives up; its corners are already sub-pixel accurate.
    # It finds either polarity; large images are searched at SB_MAX_SIDE_PX (its cost
    # grows with the pixels) and the corners refined at full resolution.
    sb_flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    scale = min(1.0, SB_MAX_SIDE_PX / max(gray.shape))
    small = gray if scale == 1.0 else cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    found, corners = cv2.findChessboardCornersSB(small, board.pattern_size, flags=sb_flags)
    if found:
        pts = corners.reshape(-1, 2).astype(np.float64)
        if scale != 1.0:
            pts = (pts + 0.5) / scale - 0.5
            pts = cv2.cornerSubPix(gray, pts.astype(np.float32).reshape(-1, 1, 2), SUBPIX_WINDOW, (-1, -1),
                                   SUBPIX_CRITERIA).reshape(-1, 2).astype(np.float64)
        pts, inverted = _orient_chessboard(gray, pts, board)
        return Detection(ids=ids, corners=pts, inverted=inverted)
    if max(gray.shape) < UPSCALE_BELOW_PX:
        big = cv2.resize(gray, None, fx=2, fy=2, interpolation=cv2.INTER_CUBIC)
        found, corners = cv2.findChessboardCorners(big, board.pattern_size, flags=flags)
        if found:
            # Pixel centres: x_big = 2 x + 0.5.
            corners = cv2.cornerSubPix(big, corners, (2 * SUBPIX_WINDOW[0], 2 * SUBPIX_WINDOW[1]), (-1, -1), SUBPIX_CRITERIA)
            pts = (corners.reshape(-1, 2).astype(np.float64) - 0.5) / 2
            pts, inverted = _orient_chessboard(gray, pts, board)
            return Detection(ids=ids, corners=pts, inverted=inverted)
    return None


def _orient_chessboard(gray: np.ndarray, pts: np.ndarray, board: Board) -> tuple[np.ndarray, bool]:
    """Order corners so that corner 0's outer square is black (square (0, 0) of the board).

    ``findChessboardCorners`` may start at either end of the grid. If neither end has a
    dark outer square the print is inverted. (A board whose pattern is symmetric under a
    half turn, odd x odd squares, stays ambiguous by nature; use ChArUco for rigs.)
    """
    cols, rows = board.pattern_size

    def outer(p: np.ndarray) -> float:
        g = p.reshape(rows, cols, 2)
        c = g[0, 0] - (g[0, 1] - g[0, 0]) / 2 - (g[1, 0] - g[0, 0]) / 2
        x, y = int(round(c[0])), int(round(c[1]))
        h, w = gray.shape
        if not (1 <= x < w - 1 and 1 <= y < h - 1):
            return 128.0
        return float(gray[y - 1 : y + 2, x - 1 : x + 2].mean())

    ref = 0.5 * (float(np.percentile(gray, 5)) + float(np.percentile(gray, 95)))
    if outer(pts) < ref:
        return pts, False
    if outer(pts[::-1]) < ref:
        return pts[::-1].copy(), False
    return pts, True


def list_camera_sources(images_dir: str | os.PathLike) -> dict[str, list[Path | None] | Path]:
    """The cameras of an IMAGES folder: ``IMAGES/<cam>/`` image files or ``IMAGES/<cam>.mp4``.

    Scanned by :func:`toolkit.fileio.scan_footage`: image frames are matched across the
    cameras by the number in their file names (``left07.jpg`` is frame 7), not by
    their position in a listing.

    Returns
    -------
    dict
        Camera name -> list of image paths, index ``i`` the file numbered ``first + i``
        (``first`` the smallest number of any camera) and None where a camera has no
        file of that number (a gap: a frame without a board); or the path of its video.
        Cameras sorted by name (natural order: c2 before c10).

    Raises
    ------
    ValueError
        If the folder does not exist or holds no camera.
    """
    root = Path(images_dir)
    found = scan_footage(root, what="calibration images")
    if not found:
        raise ValueError(f"{root}: holds no camera folders with images (expected {root}/<cam>/000000.png or {root}/<cam>.mp4)")
    for k in found:  # camera names become rig names and file names
        try:
            check_camera_name(k, name="camera folder name")
        except ValueError as exc:
            raise ValueError(f"{root / k}: {exc}") from None
    aligned = align_footage({k: v for k, v in found.items() if v.kind == "images"}, where=root)
    return {k: (aligned.frames[k] if v.kind == "images" else v.path) for k, v in found.items()}


def read_frames(source: list[Path | None] | Path, *, grey: bool = False) -> Any:
    """Iterate over a camera's frames as RGB ``(h, w, 3)`` (or grey ``(h, w)``) uint8.

    ``source`` is a list of image files (None for a gap, yielded as None) or a video
    file. An unreadable file raises ``ValueError`` naming it.
    """
    if isinstance(source, (list, tuple)):
        for path in source:
            yield None if path is None else read_image(path, grey=grey)
        return
    yield from iter_video_frames(source, grey=grey, reader="opencv")


def detect_cameras(
    sources: dict[str, Any],
    board: Board,
    *,
    min_corners: int = 6,
    workers: int | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> list[CameraDetections]:
    """Detect the board in every frame of every camera, cameras in parallel threads.

    Parameters
    ----------
    sources : dict
        Camera name -> list of image paths or a video path (:func:`list_camera_sources`).
    board : Board
    min_corners : int
    workers : int or None
        Threads (default ``min(2, os.cpu_count())``).
    progress : callable(camera, done, total), optional
        Called (from worker threads, serialized) after each camera finishes.

    Returns
    -------
    list of CameraDetections
        In the order of ``sources``.
    """
    if not isinstance(board, Board):
        raise TypeError(f"board must be a Board, got {type(board).__name__}")
    if not sources:
        raise ValueError("sources must name at least one camera")
    n_workers = workers if workers is not None else min(2, os.cpu_count() or 1)
    check_int(n_workers, name="workers", minimum=1)
    lock = threading.Lock()
    done = [0]

    def one(name: str) -> CameraDetections:
        detector = _charuco_detector(board) if board.type == "charuco" else None
        frames: list[Detection | None] = []
        size = (0, 0)
        mirrored = False
        for img in read_frames(sources[name], grey=True):
            if img is None:  # a gap in the camera's numbering: no board there
                frames.append(None)
                continue
            here = (img.shape[1], img.shape[0])
            if size != (0, 0) and here != size:
                src = sources[name]
                where = src[len(frames)] if isinstance(src, list) else f"{src} frame {len(frames)}"
                raise ValueError(f"{where}: {here[0]}x{here[1]} px, camera {name!r}'s other images are "
                                 f"{size[0]}x{size[1]} px")
            size = here
            d = detect_board(img, board, min_corners=min_corners, detector=detector, mirrored_first=mirrored)
            if d is not None:
                mirrored = d.mirrored
            frames.append(d)
        if board.symmetric:
            frames = consistent_numbering(frames)
        if progress is not None:
            with lock:
                done[0] += 1
                progress(name, done[0], len(sources))
        return CameraDetections(name=name, image_size=size, frames=frames)

    names = list(sources)
    threads_before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        if n_workers == 1:
            return [one(n) for n in names]
        with ThreadPoolExecutor(n_workers) as ex:
            return list(ex.map(one, names))
    finally:
        cv2.setNumThreads(threads_before)


def consistent_numbering(frames: Sequence[Detection | None]) -> list[Detection | None]:
    """One corner numbering for a symmetric chessboard over the frames of one camera.

    A chessboard of odd x odd squares is the same pattern turned by half a turn, so a
    detector numbers its corners from either end. Each view is numbered like the view
    before it: of its corners in order or reversed, the one closer (mean distance) to
    the previous view's corners. For a static camera this makes every view agree (a
    board lying on the floor gets the same numbering in all frames); a board moved
    between frames keeps the numbering of the frame before as long as it turns by less
    than a quarter turn between views.

    Parameters
    ----------
    frames : sequence of Detection or None
        Whole-board detections (all ``n_corners`` corners, ids ``0..n-1``).

    Returns
    -------
    list of Detection or None
    """
    out: list[Detection | None] = []
    prev: np.ndarray | None = None
    for d in frames:
        if d is None:
            out.append(None)
            continue
        if prev is not None and len(d.corners) == len(prev):
            flipped = d.corners[::-1]
            if np.linalg.norm(flipped - prev, axis=1).mean() < np.linalg.norm(d.corners - prev, axis=1).mean():
                d = d._replace(corners=flipped.copy())
        prev = d.corners
        out.append(d)
    return out


def detection_counts(detections: Sequence[CameraDetections]) -> dict[str, tuple[int, int]]:
    """Per camera ``(frames with the board, frames)``."""
    return {d.name: (d.n_detected, len(d.frames)) for d in detections}


def require_detections(detections: Sequence[CameraDetections], *, min_views: int = 3, board: Board | None = None) -> None:
    """Raise a ``ValueError`` naming every camera that saw the board in fewer than ``min_views`` frames.

    The message gives the per-camera counts and what to check.
    """
    counts = detection_counts(detections)
    bad = [n for n, (k, _) in counts.items() if k < min_views]
    if not bad:
        return
    table = ", ".join(f"{n} {k}/{t}" for n, (k, t) in counts.items())
    never = [n for n in bad if counts[n][0] == 0]
    what = "never saw the board" if len(never) == len(bad) else f"saw the board in fewer than {min_views} frames"
    desc = ""
    if board is not None:
        desc = f" ({board.type} {board.squares_x}x{board.squares_y} squares" + (
            f", {board.dictionary})" if board.type == "charuco" else ")"
        )
    raise ValueError(
        f"camera(s) {', '.join(bad)} {what}; boards detected per camera (frames with board/frames): {table}. "
        f"Check that these cameras' images show the board, that board.toml matches the printed board{desc}, "
        f"and the cameras' focus and exposure"
    )
