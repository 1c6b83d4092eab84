"""Intrinsics that a camera's views can support: view checks and the camera model chosen by held-out error.

A few board poses from a limited range of distances (webcams filming a hand-held board)
do not determine all of OpenCV's nine intrinsic parameters: the principal point and the
higher distortion terms then drift far from the truth while the fit error stays small.
This module

1. checks each camera's views (:func:`assess_views`): how many, how many corners, how
   much of the image they cover, how far they tilt from the image plane and whether they
   are distinct poses at all. A degenerate set (a single static view, all views
   fronto-parallel, too few corners) is refused with a ``ValueError`` naming the camera;
   a weak one gives warnings;
2. chooses the camera model (:func:`select_intrinsics`) among nested candidates, from
   "square pixels, centre at the image centre, k1 k2" to OpenCV's full model, by the
   reprojection error of held-out views (k-fold over the views, each held-out view posed
   by PnP with the candidate's intrinsics): the simplest model within 3 % of the best
   held-out error wins. What is not estimated is held at the image centre, ``fy = fx``
   or 0 and reported with the reason.

The chosen model's free parameters and their standard deviations then bound what the
bundle adjustment may change (:func:`calib.bundle_adjustment.bundle_adjust`,
``free_intrinsics`` and ``priors``). Sect. 4 (calibration).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import cv2
import numpy as np

from .boards import Board
from .detect import Detection
from .intrinsics import Intrinsics, board_pose_pnp, calibrate_intrinsics, calibration_flags

__all__ = ["MODELS", "ModelChoice", "ViewSupport", "assess_views", "select_intrinsics"]


class _Model(NamedTuple):
    name: str
    free: tuple[str, ...]
    fix_aspect: bool
    fix_principal_point: bool
    zero_tangent: bool
    fix_k3: bool


#: Candidate camera models, simplest first (names of the parameters each estimates).
MODELS: tuple[_Model, ...] = (
    _Model("f k1 k2", ("fx", "k1", "k2"), True, True, True, True),
    _Model("f c k1 k2", ("fx", "cx", "cy", "k1", "k2"), True, False, True, True),
    _Model("fx fy c k1 k2", ("fx", "fy", "cx", "cy", "k1", "k2"), False, False, True, True),
    _Model("full", ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"), False, False, False, False),
)

_HELD_VALUE = {"fy": "fy = fx (square pixels)", "cx": "principal point at the image centre", "cy": "",
               "p1": "no tangential distortion (p1 = p2 = 0)", "p2": "", "k3": "k3 = 0"}


class ViewSupport(NamedTuple):
    """What a camera's board views can determine (:func:`assess_views`).

    Attributes
    ----------
    n_views : int
        Views with the board.
    n_distinct : int
        Views whose board pose differs from every other kept view (by more than 5 degrees
        or 2 % of the distance).
    median_corners : float
        Corners per view (median).
    coverage : float
        Fraction of an 8 x 6 grid of image cells with at least one corner.
    max_tilt_deg : float
        Largest angle between the board's normal and the optical axis [deg].
    problems : tuple of str
        Why the views cannot support intrinsics at all (empty when they can).
    warnings : tuple of str
        What is weak about them.
    """

    n_views: int
    n_distinct: int
    median_corners: float
    coverage: float
    max_tilt_deg: float
    problems: tuple[str, ...]
    warnings: tuple[str, ...]


def _views(detections: Sequence[Detection | None]) -> list[Detection]:
    return [d for d in detections if d is not None]


def assess_views(
    detections: Sequence[Detection | None],
    board: Board,
    image_size: tuple[int, int],
    *,
    min_views: int = 3,
    min_corners: int = 6,
) -> ViewSupport:
    """Check whether a camera's board views can determine its intrinsics.

    The board poses are found by PnP with a rough camera (focal from the views'
    homographies, centre at the image centre, no distortion): accurate enough to tell
    tilted from fronto-parallel views and a static board from a moving one.

    Parameters
    ----------
    detections : sequence of Detection or None
        Index = frame.
    board : Board
    image_size : (width, height) [px]
    min_views : int
        Fewest distinct views to estimate intrinsics.
    min_corners : int
        Fewest corners (median per view).

    Returns
    -------
    ViewSupport
    """
    w, h = (int(v) for v in image_size)
    views = _views(detections)
    if not views:
        return ViewSupport(0, 0, 0.0, 0.0, 0.0, ("no view of the board",), ())
    pts3 = board.corner_points()
    obj = [pts3[d.ids].astype(np.float32) for d in views]
    img = [d.corners.astype(np.float32).reshape(-1, 1, 2) for d in views]
    n_corners = float(np.median([len(d.ids) for d in views]))
    cells = np.zeros((6, 8), dtype=bool)
    for d in views:
        gx = np.clip((d.corners[:, 0] / w * 8).astype(int), 0, 7)
        gy = np.clip((d.corners[:, 1] / h * 6).astype(int), 0, 5)
        cells[gy, gx] = True
    try:
        K = cv2.initCameraMatrix2D(obj, img, (w, h), aspectRatio=1.0)
        f = float(np.sqrt(K[0, 0] * K[1, 1]))
        if not np.isfinite(f) or f <= 0:
            raise cv2.error
    except cv2.error:
        f = float(max(w, h))
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    poses = [board_pose_pnp(d, board, K, np.zeros(5)) for d in views]
    tilts = []
    for rv, _ in poses:
        n = cv2.Rodrigues(rv)[0][:, 2]
        tilts.append(float(np.degrees(np.arccos(min(1.0, abs(n[2]))))))
    distinct: list[int] = []
    for i, (rv, tv) in enumerate(poses):
        Ri = cv2.Rodrigues(rv)[0]
        same = False
        for j in distinct:
            Rj = cv2.Rodrigues(poses[j][0])[0]
            ang = np.degrees(np.arccos(np.clip((np.trace(Ri.T @ Rj) - 1) / 2, -1, 1)))
            if ang < 5.0 and np.linalg.norm(tv - poses[j][1]) < 0.02 * np.linalg.norm(tv):
                same = True
                break
        if not same:
            distinct.append(i)
    problems: list[str] = []
    warns: list[str] = []
    if len(distinct) < min_views:
        what = "one static view" if len(distinct) == 1 else f"{len(distinct)} distinct views"
        problems.append(f"{what} of the board ({len(views)} frames): intrinsics need at least {min_views} "
                        "board poses at different angles")
    if n_corners < min_corners:
        problems.append(f"too few corners per view (median {n_corners:.0f}, need {min_corners})")
    if max(tilts) < 10.0:
        problems.append(f"all views nearly fronto-parallel (largest tilt {max(tilts):.1f} deg): the focal length "
                        "is not determined; tilt the board by 20-45 degrees in some views")
    elif max(tilts) < 20.0:
        warns.append(f"little tilt in the views (largest {max(tilts):.1f} deg)")
    coverage = float(cells.mean())
    if coverage < 0.25:
        warns.append(f"corners cover {100 * coverage:.0f} % of the image: distortion far from the covered part is extrapolated")
    return ViewSupport(len(views), len(distinct), n_corners, coverage, float(max(tilts)), tuple(problems), tuple(warns))


class ModelChoice(NamedTuple):
    """The result of :func:`select_intrinsics`.

    Attributes
    ----------
    intrinsics : Intrinsics
        The calibration with the chosen model, on all views.
    model : str
        Name of the chosen model (:data:`MODELS`).
    free : tuple of str
        Parameters estimated.
    held : tuple of str
        What was held, in words.
    reason : str
        Why this model (held-out errors).
    heldout_px : dict str -> float
        Held-out RMS reprojection error of each candidate [px].
    support : ViewSupport
    """

    intrinsics: Intrinsics
    model: str
    free: tuple[str, ...]
    held: tuple[str, ...]
    reason: str
    heldout_px: dict[str, float]
    support: ViewSupport


def _held_words(free: tuple[str, ...]) -> tuple[str, ...]:
    out = []
    for k, words in _HELD_VALUE.items():
        if k not in free and words:
            out.append(words)
    return tuple(out)


#: Iterations of the cross-validation fits (the ranking of models settles long before the last digits).
_CV_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-9)


def _heldout_rms(
    views: list[Detection], board: Board, size: tuple[int, int], m: _Model, folds: int, max_views: int | None
) -> float:
    pts3 = board.corner_points()
    idx = np.arange(len(views))
    sq: list[np.ndarray] = []
    for k in range(folds):
        test = idx[k::folds]
        train = np.setdiff1d(idx, test)
        if len(train) < 3:
            return float("inf")
        if max_views is not None and len(train) > max_views:
            train = train[np.linspace(0, len(train) - 1, max_views).round().astype(int)]
        obj = [pts3[views[i].ids].astype(np.float32) for i in train]
        img = [views[i].corners.astype(np.float32).reshape(-1, 1, 2) for i in train]
        try:
            flags, K0 = calibration_flags(obj, img, size, fix_k3=m.fix_k3, zero_tangent=m.zero_tangent,
                                          fix_aspect=m.fix_aspect, fix_principal_point=m.fix_principal_point)
            Kin = np.array(K0 if K0 is not None else np.eye(3), dtype=np.float64)
            _, K, dist, _, _ = cv2.calibrateCamera(obj, img, size, Kin, np.zeros((1, 5)), flags=flags, criteria=_CV_CRITERIA)
        except cv2.error:
            return float("inf")
        r = Intrinsics(K, dist.ravel()[:5], 0.0, train, np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int64))
        for i in test:
            d = views[i]
            rv, tv = board_pose_pnp(d, board, r.K, r.dist)
            proj, _ = cv2.projectPoints(pts3[d.ids], rv, tv, r.K, r.dist)
            sq.append(np.sum((proj.reshape(-1, 2) - d.corners) ** 2, axis=1))
    return float(np.sqrt(np.concatenate(sq).mean())) if sq else float("inf")


def select_intrinsics(
    detections: Sequence[Detection | None],
    board: Board,
    image_size: tuple[int, int],
    *,
    fix_k3: bool = False,
    zero_tangent: bool = False,
    fix_aspect: bool = False,
    folds: int = 3,
    tolerance: float = 0.03,
    max_views: int | None = 40,
    cv_views: int | None = 20,
    support: ViewSupport | None = None,
) -> ModelChoice:
    """Calibrate one camera with the simplest model its views support.

    Parameters
    ----------
    detections : sequence of Detection or None
        Index = frame.
    board : Board
    image_size : (width, height) [px]
    fix_k3, zero_tangent, fix_aspect : bool
        Leave out the candidates that estimate ``k3``, ``p1 p2`` or ``fy`` separately.
    folds : int
        Folds of the cross-validation over the views.
    tolerance : float
        The simplest candidate whose held-out error is within this fraction of the best wins.
    max_views : int or None
        Views in the final ``cv2.calibrateCamera`` call (evenly spaced), for speed.
    cv_views : int or None
        Training views per fold of the cross-validation (evenly spaced), for speed.
    support : ViewSupport, optional
        :func:`assess_views` already run.

    Returns
    -------
    ModelChoice

    Raises
    ------
    ValueError
        The views cannot support intrinsics (the problems of :func:`assess_views`).
    """
    sup = support if support is not None else assess_views(detections, board, image_size)
    if sup.problems:
        raise ValueError("; ".join(sup.problems))
    cands = [m for m in MODELS if not ((fix_k3 and "k3" in m.free) or (zero_tangent and "p1" in m.free)
                                       or (fix_aspect and "fy" in m.free))]
    views = _views(detections)
    heldout = {m.name: _heldout_rms(views, board, image_size, m, folds, cv_views) for m in cands}
    best = min(heldout.values())
    chosen = next(m for m in cands if heldout[m.name] <= best * (1 + tolerance))
    r = calibrate_intrinsics(detections, board, image_size, fix_aspect=chosen.fix_aspect,
                             fix_principal_point=chosen.fix_principal_point, zero_tangent=chosen.zero_tangent,
                             fix_k3=chosen.fix_k3, max_views=max_views)
    fuller = [m.name for m in cands if len(m.free) > len(chosen.free)]
    if not np.isfinite(best):  # every fold lacked the 3 training views a calibration needs
        reason = (f"too few views ({len(views)}) to compare the models on held-out views: "
                  f"the simplest, '{chosen.name}', kept")
        return ModelChoice(r, chosen.name, chosen.free, _held_words(chosen.free), reason, heldout, sup)
    reason = f"held-out RMS {heldout[chosen.name]:.3f} px"
    if fuller:
        reason += " (" + ", ".join(f"'{nm}' {heldout[nm]:.3f}" for nm in fuller) + " px: no better on unseen views)"
    if heldout[chosen.name] > best:
        reason += f", within {100 * tolerance:.0f} % of the best"
    return ModelChoice(r, chosen.name, chosen.free, _held_words(chosen.free), reason, heldout, sup)
