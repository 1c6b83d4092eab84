"""Robust multi-view triangulation of 2D keypoints with a calibrated rig.

Part of the keypoint branch of the fit (issue 14; it feeds the initialization and the
keypoint term beside the silhouette energy of Sect. 6). Each keypoint seen by several
cameras is triangulated on its own:

1. every pair of cameras that sees it with enough confidence proposes a point (linear
   triangulation, DLT, on undistorted normalized coordinates);
2. the proposal with the largest summed confidence of cameras reprojecting within
   ``threshold_px`` wins (RANSAC over cameras; with the 4-12 cameras of a studio all
   pairs are tried, which is cheaper and deterministic compared with random sampling);
3. the point is re-estimated from the winner's inlier cameras by confidence-weighted
   DLT, reweighted twice by the inverse depth so that the residual it minimizes
   approaches the reprojection error in pixels (Hartley and Sturm's iterative linear
   method), and the inlier set is updated once more.

Inputs are arrays and :class:`toolkit.camera.Camera` objects only: ``uv (c, k, 2)``
pixel positions [px] (pixel (0, 0) is the centre of the top-left pixel) and
``confidence (c, k)`` in [0, 1] (0 = not detected), cameras in the same order.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations
from typing import Any, NamedTuple

import numpy as np

from ..camera import Camera, check_cameras
from ..checks import check_array, check_int, check_nonnegative, check_positive

__all__ = ["Triangulation", "camera_outlier_fraction", "estimate_frame_offsets", "estimate_image_offsets",
           "triangulate_keypoints", "reprojection_rms"]


class Triangulation(NamedTuple):
    """Result of :func:`triangulate_keypoints` for one frame.

    Attributes
    ----------
    points : (k, 3) float64
        World positions [m]; NaN rows where a keypoint could not be triangulated (fewer
        than ``min_views`` consistent cameras).
    confidence : (k,) float64
        Mean detection confidence of the inlier cameras (0 where not triangulated).
    inliers : (c, k) bool
        The cameras each point was triangulated from.
    reprojection_px : (c, k) float64
        Distance between the reprojected point and the detection [px], in every camera
        that detected the keypoint (inlier or not); NaN where either is missing.
    swapped : (c,) bool
        Cameras whose left and right keypoints were exchanged before the final solve
        (see ``mirror`` of :func:`triangulate_keypoints`); all False without ``mirror``.
    """

    points: np.ndarray
    confidence: np.ndarray
    inliers: np.ndarray
    reprojection_px: np.ndarray
    swapped: np.ndarray


def _projection_rows(P: np.ndarray, xy: np.ndarray, w: np.ndarray) -> np.ndarray:
    """DLT rows ``w * (x P3 - P1), w * (y P3 - P2)``: P (c, 3, 4), xy (c, k, 2), w (c, k) -> (k, 2c, 4)."""
    r1 = xy[:, :, 0, None] * P[:, None, 2] - P[:, None, 0]
    r2 = xy[:, :, 1, None] * P[:, None, 2] - P[:, None, 1]
    rows = np.stack([r1, r2], axis=1) * w[:, None, :, None]  # (c, 2, k, 4)
    return rows.transpose(2, 0, 1, 3).reshape(xy.shape[1], -1, 4)


def _dlt(P: np.ndarray, xy: np.ndarray, w: np.ndarray, *, iterations: int = 2) -> np.ndarray:
    """Weighted linear triangulation of k points; rows with weight 0 drop out. -> (k, 3), NaN if degenerate."""
    k = xy.shape[1]
    wi = w.copy()
    X = np.full((k, 3), np.nan)
    for it in range(iterations + 1):
        A = _projection_rows(P, xy, wi)
        # Normalize each row set so the smallest singular vector is well conditioned.
        _, _, Vt = np.linalg.svd(A)
        Xh = Vt[:, -1, :]
        ok = np.abs(Xh[:, 3]) > 1e-12
        X = np.full((k, 3), np.nan)
        X[ok] = Xh[ok, :3] / Xh[ok, 3:4]
        X[(w > 0).sum(axis=0) < 2] = np.nan
        if it == iterations:
            break
        # Inverse-depth reweighting: the algebraic residual of a row is depth x the
        # normalized-image residual, so dividing by the depth approximates the latter.
        depth = np.einsum("cj,kj->ck", P[:, 2, :3], np.where(ok[:, None], X, 0.0)) + P[:, 2, 3][:, None]
        depth = np.where(np.isfinite(depth) & (depth > 1e-6), depth, np.inf)
        wi = w / depth
        wi = wi / np.maximum(wi.max(axis=0, keepdims=True), 1e-300)
    return X


def _project_all(cameras: Sequence[Camera], X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (m, 3) points (NaN allowed) into every camera: uv (c, m, 2), depth (c, m)."""
    good = np.all(np.isfinite(X), axis=1)
    Xs = np.where(good[:, None], X, 0.0)
    both = [cam.project_with_depth(Xs) for cam in cameras]
    uv = np.stack([b[0] for b in both])
    depth = np.stack([b[1] for b in both])
    uv[:, ~good] = np.nan
    depth[:, ~good] = np.nan
    return uv, depth


def triangulate_keypoints(
    cameras: Sequence[Camera],
    uv: Any,
    confidence: Any,
    *,
    min_confidence: float = 0.3,
    threshold_px: float = 20.0,
    min_views: int = 2,
    mirror: Any = None,
) -> Triangulation:
    """Triangulate one frame's keypoints, rejecting cameras that disagree.

    Parameters
    ----------
    cameras : sequence of Camera, length c
        The calibrated rig (world -> camera, OpenCV distortion).
    uv : (c, k, 2) float
        Detected pixel positions [px]; NaN where a camera has no detection.
    confidence : (c, k) float
        Detection confidence in [0, 1]; a camera takes part in a keypoint only where it
        is at least ``min_confidence``. It weights the linear solve and the RANSAC score.
    min_confidence : float, default 0.3
        Detections below it are ignored.
    threshold_px : float, default 20
        Inlier threshold of the reprojection error [px].
    min_views : int, default 2
        Least number of inlier cameras for a point to be kept.
    mirror : (m, 2) int, optional
        Index pairs of left/right keypoints (``left_knee``, ``right_knee``). A detector
        looking at a person from behind often exchanges them in one camera; with
        ``mirror`` each camera's detections are compared against the points triangulated
        from all cameras, with and without the exchange, and a camera whose exchanged
        detections agree at least twice as well (median over the pairs) is exchanged
        before the final solve (at least 3 cameras and 2 pairs are needed to decide).

    Returns
    -------
    Triangulation
        Points ``(k, 3)`` [m] (NaN where not triangulated), their confidence, the inlier
        cameras and the reprojection error in every camera [px].

    Raises
    ------
    ValueError
        If the shapes disagree with each other or with the number of cameras, or an
        option is out of range.
    """
    cams = check_cameras(cameras)
    c = len(cams)
    uv = check_array(uv, name="uv", shape=(c, None, 2), finite=False)
    k = uv.shape[1]
    conf = check_array(confidence, name="confidence", shape=(c, k), finite=False)
    min_conf = check_nonnegative(min_confidence, name="min_confidence")
    thr = check_positive(threshold_px, name="threshold_px")
    min_views = check_int(min_views, name="min_views", minimum=2)
    pairs = None
    if mirror is not None:
        pairs = check_array(mirror, name="mirror", shape=(None, 2), dtype=np.int64)
        if pairs.size and (pairs.min() < 0 or pairs.max() >= k):
            raise ValueError(f"mirror indices must lie in 0..{k - 1}, got {pairs.min()}..{pairs.max()}")
    result = _triangulate(cams, uv, conf, min_conf, thr, min_views)
    if pairs is None or len(pairs) < 2 or c < 3:
        return Triangulation(*result[:5])
    swapped = np.zeros(c, dtype=bool)
    proj, _ = _project_all(cams, result.points)
    a, b = pairs[:, 0], pairs[:, 1]
    for i in range(c):
        both = np.isfinite(result.points[a, 0]) & np.isfinite(result.points[b, 0]) & result.seen[i, a] & result.seen[i, b]
        if both.sum() < 2:
            continue
        e_keep = np.linalg.norm(proj[i, a] - uv[i, a], axis=1) + np.linalg.norm(proj[i, b] - uv[i, b], axis=1)
        e_swap = np.linalg.norm(proj[i, a] - uv[i, b], axis=1) + np.linalg.norm(proj[i, b] - uv[i, a], axis=1)
        swapped[i] = np.median(e_swap[both]) < 0.5 * np.median(e_keep[both])
    if not swapped.any():
        return Triangulation(*result[:5])
    uv2, conf2 = uv.copy(), conf.copy()
    for i in np.flatnonzero(swapped).tolist():
        uv2[i, np.r_[a, b]] = uv[i, np.r_[b, a]]
        conf2[i, np.r_[a, b]] = conf[i, np.r_[b, a]]
    return Triangulation(*_triangulate(cams, uv2, conf2, min_conf, thr, min_views)[:4], swapped)


class _Core(NamedTuple):
    points: np.ndarray
    confidence: np.ndarray
    inliers: np.ndarray
    reprojection_px: np.ndarray
    swapped: np.ndarray
    seen: np.ndarray


def _triangulate(cams: tuple[Camera, ...], uv: np.ndarray, conf: np.ndarray, min_conf: float, thr: float,
                 min_views: int) -> _Core:
    c, k = conf.shape
    seen = np.isfinite(conf) & (conf >= min_conf) & np.all(np.isfinite(uv), axis=2)
    conf = np.where(seen, np.clip(np.nan_to_num(conf), 0.0, 1.0), 0.0)
    # Confidence exactly 0 (allowed when min_confidence = 0) still takes part with a tiny weight.
    w = np.where(seen, np.maximum(conf, 1e-3), 0.0)

    # Undistorted normalized coordinates and normalized projection matrices [R | t].
    xy = np.zeros((c, k, 2))
    for i, cam in enumerate(cams):
        if seen[i].any():
            xy[i, seen[i]] = cam.normalized_rays(uv[i, seen[i]])[:, :2]
    P = np.stack([np.hstack([cam.R, cam.t[:, None]]) for cam in cams])

    points = np.full((k, 3), np.nan)
    inliers = np.zeros((c, k), dtype=bool)
    n_seen = seen.sum(axis=0)
    todo = n_seen >= min_views
    if c >= 2 and todo.any():
        # RANSAC over cameras: every pair proposes a point for every keypoint it sees.
        best_score = np.full(k, -np.inf)
        best_in = np.zeros((c, k), dtype=bool)
        for a, b in combinations(range(c), 2):
            both = seen[a] & seen[b] & todo
            if not both.any():
                continue
            wp = np.zeros((c, k))
            wp[[a, b]] = w[[a, b]]
            X = _dlt(P, xy, wp, iterations=0)
            X[~both] = np.nan
            proj, depth = _project_all(cams, X)
            err = np.linalg.norm(proj - uv, axis=2)
            inl = seen & (err < thr) & (depth > 0)
            inl[:, ~both] = False
            # Score: summed confidence of the agreeing cameras, ties to the smaller error.
            score = np.where(inl, conf, 0.0).sum(axis=0) - 1e-6 * np.where(inl, err, 0.0).sum(axis=0) / thr
            better = (inl.sum(axis=0) >= 2) & (score > best_score)
            best_score[better] = score[better]
            best_in[:, better] = inl[:, better]
        for _ in range(2):  # refit on the inliers, then update the inlier set once
            ok = best_in.sum(axis=0) >= 2
            X = _dlt(P, xy, np.where(best_in, w, 0.0), iterations=2)
            X[~ok] = np.nan
            proj, depth = _project_all(cams, X)
            err = np.linalg.norm(proj - uv, axis=2)
            new_in = seen & (err < thr) & (depth > 0) & ok[None]
            keep = new_in.sum(axis=0) >= 2
            best_in[:, keep] = new_in[:, keep]
        final = best_in.sum(axis=0) >= min_views
        X = _dlt(P, xy, np.where(best_in, w, 0.0), iterations=2)
        points[final] = X[final]
        inliers[:, final] = best_in[:, final]

    proj, _ = _project_all(cams, points)
    reproj = np.linalg.norm(proj - uv, axis=2)
    reproj[~seen] = np.nan
    n_in = inliers.sum(axis=0)
    pconf = np.divide(np.where(inliers, conf, 0.0).sum(axis=0), n_in, out=np.zeros(k), where=n_in > 0)
    return _Core(points, pconf, inliers, reproj, np.zeros(c, dtype=bool), seen)


def reprojection_rms(result: Triangulation, *, inliers_only: bool = True) -> np.ndarray:
    """Root-mean-square reprojection error per camera [px].

    Parameters
    ----------
    result : Triangulation
        A result of :func:`triangulate_keypoints`.
    inliers_only : bool, default True
        Average only over the keypoints each camera took part in; with False, over every
        triangulated keypoint the camera detected (outliers included: a camera whose
        calibration or detections disagree with the others stands out).

    Returns
    -------
    (c,) float64
        NaN for a camera with no keypoint to average.
    """
    if not isinstance(result, Triangulation):
        raise TypeError(f"result must be a Triangulation, got {type(result).__name__}")
    e = result.reprojection_px
    use = result.inliers if inliers_only else np.isfinite(e)
    sq = np.where(use, np.nan_to_num(e) ** 2, 0.0).sum(axis=1)
    n = use.sum(axis=1)
    return np.sqrt(np.divide(sq, n, out=np.full(len(n), np.nan), where=n > 0))


def camera_outlier_fraction(results: Sequence[Triangulation]) -> tuple[np.ndarray, np.ndarray]:
    """How often each camera's detections disagree with the other cameras.

    Parameters
    ----------
    results : sequence of Triangulation
        One per frame, same cameras.

    Returns
    -------
    fraction : (c,) float64
        Over every detection of a triangulated keypoint, the share the camera was
        rejected for (an outlier of the RANSAC over cameras); NaN without detections.
        A camera far above the others points at its calibration (or its sync).
    detections : (c,) int64
        The number of such detections.
    """
    if not results:
        raise ValueError("results must hold at least one Triangulation")
    for i, r in enumerate(results):
        if not isinstance(r, Triangulation):
            raise TypeError(f"results[{i}] must be a Triangulation, got {type(r).__name__}")
    seen = np.stack([np.isfinite(r.reprojection_px) for r in results])
    out = np.stack([np.isfinite(r.reprojection_px) & ~r.inliers for r in results])
    n = seen.sum(axis=(0, 2))
    frac = np.divide(out.sum(axis=(0, 2)), n, out=np.full(len(n), np.nan), where=n > 0)
    return frac, n.astype(np.int64)


def _check_sequence(cameras: Sequence[Camera], uv: Any, confidence: Any,
                    what: str) -> tuple[tuple[Camera, ...], np.ndarray, np.ndarray]:
    """The cameras (at least 3) and the ``(f, c, k, 2)`` / ``(f, c, k)`` detections of a sequence."""
    cams = check_cameras(cameras)
    c = len(cams)
    if c < 3:
        raise ValueError(f"cameras must hold at least 3 cameras to estimate {what}, got {c}")
    U = check_array(uv, name="uv", shape=(None, c, None, 2), finite=False)
    return cams, U, check_array(confidence, name="confidence", shape=U.shape[:3], finite=False)


def _leave_one_out(cams: Sequence[Camera], uv: np.ndarray, conf: np.ndarray, j: int, min_confidence: float,
                   threshold_px: float) -> np.ndarray:
    """Points of every frame triangulated without camera ``j``: (f, k, 3), NaN where too few views."""
    f, c, k = conf.shape
    c2 = conf.copy()
    c2[:, j] = 0.0
    # Every keypoint is triangulated on its own: all frames in one call, as (c, f * k) keypoints.
    U = uv.transpose(1, 0, 2, 3).reshape(c, f * k, 2)
    C = c2.transpose(1, 0, 2).reshape(c, f * k)
    tri = triangulate_keypoints(cams, U, C, min_confidence=min_confidence, threshold_px=threshold_px)
    return tri.points.reshape(f, k, 3)


def estimate_frame_offsets(cameras: Sequence[Camera], uv: Any, confidence: Any, *, max_offset: int = 5,
                           min_confidence: float = 0.3, threshold_px: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Per-camera sync offsets [frames] from keypoint motion.

    For each camera, the points triangulated from the *other* cameras at instant ``t``
    are projected into it and compared with its detections at frame ``t + d`` for
    ``|d| <= max_offset``; the ``d`` of the smallest median distance is the camera's
    offset (its frame ``t + d`` shows the instant the others show at ``t``). The camera
    that stands out most is shifted and the estimate repeated, since a late camera also
    pulls the points the others are compared with. A moving person is needed: a still
    one gives every ``d`` the same cost.

    Parameters
    ----------
    cameras : sequence of Camera, length c (at least 3)
    uv : (f, c, k, 2) float
        Detections per frame [px]; NaN where missing.
    confidence : (f, c, k) float
    max_offset : int, default 5
    min_confidence, threshold_px : float
        As :func:`triangulate_keypoints`.

    Returns
    -------
    offsets : (c,) int64
        Relative to the median camera's (the median offset is removed).
    cost : (c, 2 * max_offset + 1) float64
        Median distance [px] for each candidate ``d = -max_offset .. max_offset``, after
        the offsets found are applied (each camera's minimum then at ``d = 0``).
    """
    cams, U, C = _check_sequence(cameras, uv, confidence, "sync offsets")
    c = len(cams)
    m = check_int(max_offset, name="max_offset", minimum=0)
    f = len(U)
    if f <= 2 * m:
        raise ValueError(f"uv must hold more than 2 * max_offset = {2 * m} frames, got {f}")
    thr = check_nonnegative(min_confidence, name="min_confidence")
    # A late camera pulls the points the others are compared with: fix the camera that
    # stands out most, shift its frames, and estimate again (at most once per camera).
    total = np.zeros(c, dtype=np.int64)
    U, C = U.copy(), np.where(np.isfinite(C), C, 0.0)
    cost = np.full((c, 2 * m + 1), np.nan)
    for _ in range(c):
        cost = _offset_costs(cams, U, C, m, thr, threshold_px)
        best = np.array([int(np.nanargmin(row)) - m if np.isfinite(row).any() else 0 for row in cost], dtype=np.int64)
        rel = best - int(np.round(np.median(best)))
        if not rel.any():
            break
        j = int(np.argmax(np.abs(rel)))
        d = int(best[j])
        total[j] += d
        U[:, j], C[:, j] = _shift(U[:, j], d, np.nan), _shift(C[:, j], d, 0.0)
    return total - int(np.round(np.median(total))), cost


def _shift(a: np.ndarray, d: int, fill: float) -> np.ndarray:
    """``out[t] = a[t + d]`` (``fill`` outside)."""
    out = np.full_like(a, fill)
    f = len(a)
    if d >= 0:
        out[: f - d] = a[d:]
    else:
        out[-d:] = a[: f + d]
    return out


def _offset_costs(cams: Sequence[Camera], U: np.ndarray, C: np.ndarray, m: int, thr: float,
                  threshold_px: float) -> np.ndarray:
    """Median distance [px] of each camera's detections at ``t + d`` to the others' points at ``t``: (c, 2m + 1)."""
    c, f = len(cams), len(U)
    cost = np.full((c, 2 * m + 1), np.nan)
    for j in range(c):
        X = _leave_one_out(cams, U, C, j, thr, threshold_px)
        for di, d in enumerate(range(-m, m + 1)):
            t = np.arange(max(0, -d), min(f, f - d))
            P = X[t].reshape(-1, 3)
            ok = np.all(np.isfinite(P), axis=1)
            det = U[t + d, j].reshape(-1, 2)
            w = C[t + d, j].reshape(-1) >= thr
            use = ok & w & np.all(np.isfinite(det), axis=1)
            if use.sum() < 5:
                continue
            cost[j, di] = float(np.median(np.linalg.norm(cams[j].project(P[use]) - det[use], axis=1)))
    return cost


def estimate_image_offsets(cameras: Sequence[Camera], uv: Any, confidence: Any, *, min_confidence: float = 0.3,
                           threshold_px: float = 20.0) -> np.ndarray:
    """Per-camera constant image offsets [px] between the detections and the other cameras' points.

    For each camera, the median over frames and keypoints of ``detection - projection``
    of the points triangulated from the other cameras. A camera whose offset stands out
    (several pixels where the others have one or two) has a principal point, a crop or an
    image window that disagrees with its calibration; adding the offset to its
    principal point (``K[0, 2], K[1, 2]``) removes it.

    Parameters
    ----------
    cameras, uv, confidence, min_confidence, threshold_px
        As :func:`estimate_frame_offsets`.

    Returns
    -------
    (c, 2) float64
        ``(du, dv)`` per camera; NaN where nothing could be compared.
    """
    cams, U, C = _check_sequence(cameras, uv, confidence, "image offsets")
    c = len(cams)
    thr = check_nonnegative(min_confidence, name="min_confidence")
    out = np.full((c, 2), np.nan)
    for j in range(c):
        X = _leave_one_out(cams, U, C, j, thr, threshold_px).reshape(-1, 3)
        det = U[:, j].reshape(-1, 2)
        use = np.all(np.isfinite(X), axis=1) & (C[:, j].reshape(-1) >= thr) & np.all(np.isfinite(det), axis=1)
        if use.sum() < 5:
            continue
        r = det[use] - cams[j].project(X[use])
        r = r[np.linalg.norm(r, axis=1) < threshold_px]
        if len(r) >= 5:
            out[j] = np.median(r, axis=0)
    return out
