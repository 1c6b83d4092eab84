"""Intrinsics of one camera from its board views (``cv2.calibrateCamera``), outlier views rejected.

The camera model is OpenCV's pinhole with ``k1 k2 p1 p2 k3`` distortion (FORMATS.md).
A view whose RMS reprojection error is far above the others (a bad detection, motion
blur) is dropped and the calibration repeated. Known intrinsics can be locked: the
board poses are then found by ``cv2.solvePnP`` alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.checks import check_array, check_nonnegative

from .boards import Board
from .detect import Detection

__all__ = ["Intrinsics", "board_pose_pnp", "calibrate_intrinsics", "calibration_flags", "view_errors"]


class Intrinsics(NamedTuple):
    """The result of :func:`calibrate_intrinsics`.

    Attributes
    ----------
    K : (3, 3) float64
        Intrinsic matrix [px].
    dist : (5,) float64
        ``k1 k2 p1 p2 k3``.
    rms_px : float
        RMS reprojection error over the corners the calibration used: those of the kept
        views, without the outlier corners left out (``corners_left_out``) [px].
    frames : (n,) int64
        Frames of the kept views, increasing.
    view_errors_px : (n,) float64
        RMS reprojection error of each kept view [px].
    rvecs, tvecs : (n, 3) float64
        Board -> camera pose of each kept view (Rodrigues; [m]).
    rejected : (r,) int64
        Frames dropped as outliers.
    std : (9,) float64 or None
        Standard deviations of ``fx fy cx cy k1 k2 p1 p2 k3`` from the calibration's
        covariance (0 for held parameters; ``None`` when locked).
    corners_left_out : int
        Outlier corners of the kept views that the calibration left out (0 when none).
    """

    K: np.ndarray
    dist: np.ndarray
    rms_px: float
    frames: np.ndarray
    view_errors_px: np.ndarray
    rvecs: np.ndarray
    tvecs: np.ndarray
    rejected: np.ndarray
    std: np.ndarray | None = None
    corners_left_out: int = 0


def view_errors(
    obj: Sequence[np.ndarray], img: Sequence[np.ndarray], rvecs: Any, tvecs: Any, K: np.ndarray, dist: np.ndarray
) -> tuple[np.ndarray, float]:
    """Per-view RMS and overall RMS reprojection error [px] of board views."""
    sq = []
    per = np.empty(len(obj))
    for i, (o, p) in enumerate(zip(obj, img)):
        proj, _ = cv2.projectPoints(o, np.asarray(rvecs[i], float), np.asarray(tvecs[i], float), K, dist)
        d2 = np.sum((proj.reshape(-1, 2) - p.reshape(-1, 2)) ** 2, axis=1)
        per[i] = np.sqrt(d2.mean())
        sq.append(d2)
    total = float(np.sqrt(np.concatenate(sq).mean())) if sq else float("nan")
    return per, total


def board_pose_pnp(det: Detection, board: Board, K: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Board -> camera pose ``(rvec (3,), tvec (3,) [m])`` of one detection, by ``cv2.solvePnP``."""
    obj = board.corner_points()[det.ids]
    ok, rvec, tvec = cv2.solvePnP(obj, det.corners.reshape(-1, 1, 2), K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        ok, rvec, tvec = cv2.solvePnP(obj, det.corners.reshape(-1, 1, 2), K, dist)
    rvec, tvec = cv2.solvePnPRefineLM(obj, det.corners.reshape(-1, 1, 2), K, dist, rvec, tvec)
    return rvec.ravel(), tvec.ravel()


def calibration_flags(
    obj: Sequence[np.ndarray],
    img: Sequence[np.ndarray],
    image_size: tuple[int, int],
    *,
    K: np.ndarray | None = None,
    fix_k3: bool = False,
    zero_tangent: bool = False,
    fix_aspect: bool = False,
    fix_principal_point: bool = False,
) -> tuple[int, np.ndarray | None]:
    """``cv2.calibrateCamera`` flags and initial matrix for a camera model.

    Returns ``(flags, K0)``: ``K0`` is ``K``, or with ``fix_principal_point`` and no
    ``K`` OpenCV's closed-form focal from the views' homographies with the centre of the
    image and square pixels (the value the held centre keeps); ``None`` otherwise.
    """
    w, h = image_size
    flags = 0
    K0 = K
    if K0 is not None:
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS
    if fix_k3:
        flags |= cv2.CALIB_FIX_K3
    if zero_tangent:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST
    if fix_aspect:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    if fix_principal_point:
        flags |= cv2.CALIB_FIX_PRINCIPAL_POINT
    if K0 is None and fix_principal_point:
        Ki = cv2.initCameraMatrix2D(list(obj), list(img), (w, h), aspectRatio=1.0)
        f0 = float(np.sqrt(Ki[0, 0] * Ki[1, 1]))
        K0 = np.array([[f0, 0.0, (w - 1) / 2], [0.0, f0, (h - 1) / 2], [0.0, 0.0, 1.0]])
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS
    return flags, K0


def calibrate_intrinsics(
    detections: Sequence[Detection | None],
    board: Board,
    image_size: tuple[int, int],
    *,
    K: Any = None,
    dist: Any = None,
    lock: bool = False,
    fix_k3: bool = False,
    zero_tangent: bool = False,
    fix_aspect: bool = False,
    fix_principal_point: bool = False,
    reject_factor: float = 3.0,
    reject_floor_px: float = 1.0,
    reject_min_views: int = 8,
    reject_corner_factor: float | None = 3.0,
    max_views: int | None = None,
) -> Intrinsics:
    """Calibrate one camera from its board detections.

    Parameters
    ----------
    detections : sequence of Detection or None
        Index = frame; ``None`` for frames without the board.
    board : Board
    image_size : (width, height) [px]
    K : (3, 3) float, optional
        Initial (or, with ``lock``, known) intrinsic matrix.
    dist : (5,) float, optional
        Initial (or known) distortion.
    lock : bool, default False
        Keep ``K`` and ``dist`` as given: only the board poses are estimated.
    fix_k3 : bool, default False
        Hold ``k3`` at its initial value (0 unless ``dist`` is given).
    zero_tangent : bool, default False
        Hold ``p1 = p2 = 0`` (no decentering).
    fix_aspect : bool, default False
        Estimate one focal length for both axes (square pixels: ``fy / fx`` kept at
        its initial ratio, 1 without ``K``).
    fix_principal_point : bool, default False
        Hold the principal point at its initial value (the image centre without ``K``).
    reject_factor, reject_floor_px : float
        A view is an outlier when its RMS exceeds both ``reject_factor`` times the
        median view RMS and ``reject_floor_px``; outliers are dropped and the camera
        recalibrated (once).
    reject_min_views : int, default 8
        With fewer views nothing is rejected: the median of a handful of view errors
        is no yardstick (pose2sim's 7 photos of cam03: the view dropped at 1.8 px took
        the focal length from 0.1 % to 0.5 % off the Qualisys reference).
    reject_corner_factor : float or None, default 3.0
        Corners whose reprojection error exceeds both this factor times the robust
        spread of all corners' errors (1.4826 x their median) and ``reject_floor_px``
        are left out and the camera recalibrated (once), as long as every view keeps 4
        corners. A corner the lens model cannot follow at the very edge of the image,
        or a misplaced one, then no longer drags the focal length (pose2sim's cam04:
        8 of 168 corners at 6-10 px took its focal length from 1.06 % to 0.22 % of the
        Qualisys reference). None: off.
    max_views : int, optional
        Use at most this many views (evenly spaced over the frames) in
        ``cv2.calibrateCamera``; the others are posed by PnP with the result.

    Returns
    -------
    Intrinsics

    Raises
    ------
    ValueError
        Too few views (3 are needed, 1 with ``lock``), or bad ``K`` / ``dist``.
    """
    if not isinstance(board, Board):
        raise TypeError(f"board must be a Board, got {type(board).__name__}")
    w, h = (int(v) for v in image_size)
    if w <= 0 or h <= 0:
        raise ValueError(f"image_size must be (width, height) > 0, got {image_size!r}")
    check_nonnegative(reject_floor_px, name="reject_floor_px")
    frames = np.array([i for i, d in enumerate(detections) if d is not None], dtype=np.int64)
    need = 1 if lock else 3
    if len(frames) < need:
        raise ValueError(f"detections must hold at least {need} views of the board, got {len(frames)}")
    if lock and (K is None or dist is None):
        raise ValueError("lock=True needs both K and dist")
    K0 = None if K is None else check_array(K, name="K", shape=(3, 3))
    d0 = np.zeros(5) if dist is None else check_array(dist, name="dist", shape=(5,))
    pts3 = board.corner_points()
    obj = [pts3[detections[f].ids].astype(np.float32) for f in frames]  # type: ignore[union-attr]
    img = [detections[f].corners.astype(np.float32).reshape(-1, 1, 2) for f in frames]  # type: ignore[union-attr]

    def pnp_all(Km: np.ndarray, dm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        poses = [board_pose_pnp(detections[f], board, Km, dm) for f in frames]  # type: ignore[arg-type]
        return np.array([p[0] for p in poses]), np.array([p[1] for p in poses])

    if lock:
        Km, dm = K0, d0
        rv, tv = pnp_all(Km, dm)
        per, rms = view_errors(obj, img, rv, tv, Km, dm)
        return Intrinsics(Km, dm, rms, frames, per, rv, tv, np.zeros(0, dtype=np.int64))

    flags, K0 = calibration_flags(obj, img, (w, h), K=K0, fix_k3=fix_k3, zero_tangent=zero_tangent,
                                  fix_aspect=fix_aspect, fix_principal_point=fix_principal_point)
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)

    std = np.zeros(9)

    def run(sel: np.ndarray, objs: list[np.ndarray] = obj, imgs: list[np.ndarray] = img) -> tuple[np.ndarray, np.ndarray]:
        use = sel
        if max_views is not None and len(sel) > max_views:
            use = sel[np.linspace(0, len(sel) - 1, max_views).round().astype(int)]
        Kin = np.array(K0 if K0 is not None else np.eye(3), dtype=np.float64)
        din = d0.copy().reshape(1, 5)
        out = cv2.calibrateCameraExtended(
            [objs[i] for i in use], [imgs[i] for i in use], (w, h), Kin, din, flags=flags, criteria=criteria
        )
        Km, dm, sd = out[1], out[2], np.asarray(out[5], dtype=np.float64).ravel()
        # OpenCV orders fx fy cx cy k1 k2 p1 p2 k3 ...; p1 p2 come after k1 k2.
        std[:] = np.nan_to_num(np.concatenate([sd, np.zeros(9)])[:9], nan=0.0)
        return Km, dm.ravel()[:5]

    keep = np.arange(len(frames))
    used: dict[int, np.ndarray] = {}  # kept view -> its corners used, when outlier corners were left out
    Km, dm = run(keep)
    rv, tv = pnp_all(Km, dm)
    per, _ = view_errors(obj, img, rv, tv, Km, dm)
    thresh = max(reject_factor * float(np.median(per)), reject_floor_px)
    bad = per > thresh
    if bad.any() and (~bad).sum() >= 3 and len(frames) >= reject_min_views:
        keep = np.flatnonzero(~bad)
        Km, dm = run(keep)
    if reject_corner_factor is not None:
        rv, tv = pnp_all(Km, dm)
        res = []
        for i in keep:
            proj, _ = cv2.projectPoints(obj[i], rv[i], tv[i], Km, dm)
            res.append(np.linalg.norm(proj.reshape(-1, 2) - img[i].reshape(-1, 2), axis=1))
        every = np.concatenate(res)
        cut = max(check_nonnegative(reject_corner_factor, name="reject_corner_factor") * 1.4826 * float(np.median(every)),
                  reject_floor_px)
        ok = [r <= cut for r in res]
        if (every > cut).any() and all(m.sum() >= 4 for m in ok):
            used = dict(zip(keep.tolist(), ok))
            objs, imgs = list(obj), list(img)
            for i, m in zip(keep, ok):
                objs[i], imgs[i] = obj[i][m], img[i][m]
            Km, dm = run(keep, objs, imgs)
    rejected = frames[np.setdiff1d(np.arange(len(frames)), keep)]
    frames_k = frames[keep]
    # The poses and the error from the corners the calibration used.
    obj_k = [obj[i][used[i]] if used else obj[i] for i in keep]
    img_k = [img[i][used[i]] if used else img[i] for i in keep]
    views = [detections[f] for f in frames_k]
    if used:
        views = [v._replace(ids=v.ids[used[i]], corners=v.corners[used[i]])  # type: ignore[union-attr]
                 for v, i in zip(views, keep)]
    poses = [board_pose_pnp(v, board, Km, dm) for v in views]  # type: ignore[arg-type]
    rv = np.array([p[0] for p in poses])
    tv = np.array([p[1] for p in poses])
    per, rms = view_errors(obj_k, img_k, rv, tv, Km, dm)
    left_out = sum(int((~m).sum()) for m in used.values())
    return Intrinsics(Km, dm, rms, frames_k, per, rv, tv, rejected, std.copy(), left_out)
