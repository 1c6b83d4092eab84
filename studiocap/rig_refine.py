"""Principal points refined from the person's keypoints (``studiocap rig refine``, issues 14, 15).

An imported rig (a Qualisys, OptiTrack or lab calibration) can disagree with the footage
by a constant image offset per camera: a principal point off by a few pixels, a video
window cropped differently from the calibration window. The person filmed by every camera
shows it: the 2D keypoints of one camera sit at a constant offset from the points
triangulated from the *other* cameras
(:func:`toolkit.fit.triangulate.estimate_image_offsets`). :func:`refine_principal_points`
estimates that offset per camera on some frames, moves the principal point of the camera
that stands out most by it and estimates again until no camera is off by more than a
pixel, and scores the rig before and after on other frames (held out), so that the
refinement is judged on frames it was not fitted to. This is the keypoint-based rig
refinement that anipose and EasyMocap offer, cut to the two parameters per camera a
person's keypoints determine robustly; the extrinsics are kept.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from toolkit.camera import Rig
from toolkit.fit.triangulate import estimate_image_offsets

from .take_keypoints import gather_keypoints, triangulate_take_keypoints

__all__ = ["RigRefinement", "refine_principal_points"]


class RigRefinement(NamedTuple):
    """Result of :func:`refine_principal_points`.

    Attributes
    ----------
    rig : toolkit.camera.Rig
        The rig with the principal points moved (``metadata['principal_point_shift_px']``
        records the shift per camera).
    shift_px : dict of str to (float, float)
        Per camera, ``(du, dv)`` added to ``(cx, cy)`` [px] (0, 0 where it could not be
        estimated).
    rms_before_px, rms_after_px : dict of str to float
        Per camera, RMS reprojection error of the keypoints over ``check_frames`` [px],
        through the rig as given and the refined one.
    fit_frames, check_frames : list of int
    """

    rig: Rig
    shift_px: dict[str, tuple[float, float]]
    rms_before_px: dict[str, float]
    rms_after_px: dict[str, float]
    fit_frames: list[int]
    check_frames: list[int]


def refine_principal_points(take: Any, source: Any, *, fit_frames: Sequence[int] | None = None,
                            check_frames: Sequence[int] | None = None, threshold_px: float = 20.0,
                            min_shift_px: float = 1.0) -> RigRefinement:
    """Move every camera's principal point by its keypoints' constant offset.

    Parameters
    ----------
    take : ingest.take.Take
        Its rig is refined; its cameras must be synchronized (``studiocap keypoints``
        says when they are not; ``studiocap ingest --frame-offsets`` fixes it).
    source : ingest.keypoints.KeypointSource
        The take's 2D keypoints (e.g. :class:`ingest.keypoints.OpenPoseFolder`).
    fit_frames : sequence of int, optional
        Frames the offsets are estimated on. Default: the first half of the take.
    check_frames : sequence of int, optional
        Frames the rig is scored on before and after. Default: the other half
        (all frames when the take has fewer than 2).
    threshold_px : float, default 20
        Inlier threshold of the triangulation [px].
    min_shift_px : float, default 1
        Offsets smaller than this are left alone (within a detector's noise).

    Returns
    -------
    RigRefinement

    Raises
    ------
    ValueError
        Fewer than 3 cameras (an offset can then not be told from the other camera's), or
        frames outside the take.
    """
    rig = take.rig
    if len(rig) < 3:
        raise ValueError(f"{take.path}: refining principal points needs 3 or more cameras, the rig has {len(rig)}")
    n = int(take.frames)
    half = max(1, n // 2)
    fit = list(range(half)) if fit_frames is None else [int(f) for f in fit_frames]
    check = (list(range(half, n)) or fit) if check_frames is None else [int(f) for f in check_frames]
    bad = [f for f in (*fit, *check) if not 0 <= f < n]
    if bad or not fit or not check:
        raise ValueError(f"{take.path}: fit and check frames must be non-empty and within the take's {n} frames, "
                         f"got {bad[:5] or 'an empty list'}")
    kf = gather_keypoints(take, source, fit, threshold_px=threshold_px)
    seen = np.isfinite(kf.detected_uv).all(axis=-1).any(axis=(0, 2))  # (f, c, 13, 2) -> per camera
    if int(np.count_nonzero(seen)) < 2:
        raise ValueError(f"{getattr(source, 'folder', 'the keypoints')}: keypoints in {int(np.count_nonzero(seen))} of the take's "
                         f"cameras {rig.names}; refining the rig needs detections in at least two (keypoints of "
                         "another take?)")
    # An offset camera also pulls the points the others are compared with: move the camera
    # that stands out most, estimate again (at most twice per camera), until none is off
    # by more than min_shift_px.
    cams = list(rig)
    off = np.zeros((len(cams), 2))
    for _ in range(2 * len(cams)):
        est = estimate_image_offsets(cams, kf.detected_uv, kf.detected_conf, threshold_px=threshold_px)
        norm = np.where(np.isfinite(est[:, 0]), np.hypot(est[:, 0], est[:, 1]), 0.0)
        j = int(np.argmax(norm))
        if norm[j] < min_shift_px:
            break
        off[j] += est[j]
        K = cams[j].K.copy()
        K[:2, 2] += est[j]
        cams[j] = replace(cams[j], K=K)
    shift = {c.name: (round(float(du), 3), round(float(dv), 3)) for c, (du, dv) in zip(rig, off)}
    meta = dict(rig.metadata)
    meta["principal_point_shift_px"] = {k: list(v) for k, v in shift.items()}
    new = Rig(tuple(cams), error_px=rig.error_px, metadata=meta)
    kc = gather_keypoints(take, source, check, threshold_px=threshold_px)  # the detections read once
    before = kc.camera_rms()
    after = triangulate_take_keypoints(list(new), check, kc.detected_uv, kc.detected_conf,
                                       threshold_px=threshold_px).camera_rms()
    names = rig.names
    lost = [n for n, v in zip(names, before.tolist()) if not np.isfinite(v)]
    if lost:
        raise ValueError(f"{getattr(source, 'folder', 'the keypoints')}: no keypoint of camera(s) {lost} triangulates through "
                         f"the rig in the check frames (keypoints of another take or rig?); no rig written")
    return RigRefinement(new, shift, dict(zip(names, before.tolist())), dict(zip(names, after.tolist())), fit, check)

