"""Virtual markers: where a keypoint detector's joints sit on one actor's bones.

A detector's joints are not the body model's joint centres: on the independent
simulated actor MediaPipe's hips lie about 3 cm inward and 3 cm up of the rig's femoral
heads, its ankles 3-4 cm inward and up, its shoulders inward and down (docs/EXPERIMENTS.md,
issue 14), while on another body they lie within 1.5 cm. Marker-based motion capture
meets the same problem with skin markers and registers each marker to the skeleton as a
point rigidly attached to its bone, with an offset per marker and subject. This module
does that for the keypoints (:data:`~toolkit.fit.landmarks.KEYPOINT_JOINTS`): the
offset of each keypoint from its joint, in the frame of its bone
(:data:`~toolkit.fit.landmarks.KEYPOINT_SEGMENTS`), estimated on frames whose poses
the silhouettes fix (after the skeleton adaptation of Sect. 6.1), as a robust,
confidence-weighted mean of the keypoint-minus-joint vectors expressed in bone
coordinates, shrunk towards zero and capped. The keypoint term then compares each
keypoint with its marker (:class:`~toolkit.fit.keypoint_term.KeypointTerm`,
``offsets=``).

A bone's frame is the world frame at the rest pose, carried by the bone: +X the actor's
right, +Y forward, +Z up at rest (:mod:`toolkit.body.skeleton`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..body.skeleton import JOINT_NAMES, SEGMENT_NAMES
from ..checks import check_array, check_nonnegative, check_positive
from .landmarks import KEYPOINT_JOINTS, KEYPOINT_SEGMENTS

__all__ = ["MarkerOffsets", "estimate_marker_offsets"]

_KJ = np.array([JOINT_NAMES.index(n) for n in KEYPOINT_JOINTS])
_KS = np.array(KEYPOINT_SEGMENTS)
# Left <-> right keypoint of each keypoint (itself for the head).
_MIRROR = np.array([KEYPOINT_JOINTS.index(n[:-1] + {"l": "r", "r": "l"}[n[-1]]) if n[-2:] in ("_l", "_r") else i
                    for i, n in enumerate(KEYPOINT_JOINTS)])
# The mirror image in a bone's frame: the actor's right (+X) becomes the left.
_FLIP = np.array([-1.0, 1.0, 1.0])


class MarkerOffsets(NamedTuple):
    """Result of :func:`estimate_marker_offsets`.

    Attributes
    ----------
    offsets : (13, 3) float64
        Each keypoint's offset from its joint in its bone's frame [m]
        (:data:`~toolkit.fit.landmarks.KEYPOINT_JOINTS` order; zeros where too few
        observations).
    n_observations : (13,) int64
        Observations (frames with the keypoint triangulated) behind each offset; with
        ``symmetric`` both sides' count for each.
    spread_m : (13,) float64
        Median distance of those observations from the robust mean [m] (NaN: none): how
        rigidly the keypoint rides on its bone.
    """

    offsets: np.ndarray
    n_observations: np.ndarray
    spread_m: np.ndarray


def estimate_marker_offsets(points: Any, confidence: Any, positions: Any, rotations: Any, *,
                            prior_frames: float = 1.0, max_offset_m: float = 0.08, scale_m: float = 0.02,
                            min_confidence: float = 0.3, symmetric: bool = True) -> MarkerOffsets:
    """Each keypoint's virtual-marker offset from fitted poses and triangulated keypoints.

    For every frame ``i`` and keypoint ``k`` the observation is the keypoint-minus-joint
    vector in bone coordinates, ``d_ik = Q_i[s_k]^T (X_ik - P_i[j_k])``. The offset is
    their robust mean (iteratively reweighted, Huber weights of scale ``scale_m`` times
    the confidence, from the coordinate-wise median), shrunk towards zero as if
    ``prior_frames`` more frames had observed a zero offset, then capped at
    ``max_offset_m``:  ``o_k = sum_i w_ik d_ik / (sum_i w_ik + prior_frames)``.

    Parameters
    ----------
    points : (n, 13, 3) float
        Triangulated keypoints per frame [m] (NaN where missing).
    confidence : (n, 13) float
        Their confidences (0-1); below ``min_confidence`` a keypoint is not used.
    positions : (n, 17, 3) float
        The fitted skeleton's joints in the same frames [m]
        (:data:`~toolkit.body.skeleton.JOINT_NAMES` order).
    rotations : (n, 16, 3, 3) float
        The fitted segments' world rotations (``PosedBody.segment_transforms[:, :3, :3]``).
    prior_frames : float, default 1
        Strength of the prior towards a zero offset, in frames (0: none).
    max_offset_m : float, default 0.08
        Cap on each offset's length [m] (a longer one is scaled down to it).
    scale_m : float, default 0.02
        Huber scale of the robust mean [m].
    min_confidence : float, default 0.3
    symmetric : bool, default True
        Pool each left keypoint with the mirror image of its right one (one offset per
        pair, mirrored: the detector and the body are taken to be left-right symmetric).

    Returns
    -------
    MarkerOffsets

    Raises
    ------
    ValueError
        If the shapes disagree or an option is out of range.
    """
    X = check_array(points, name="points", shape=(None, len(KEYPOINT_JOINTS), 3), finite=False)
    n = len(X)
    conf = check_array(confidence, name="confidence", shape=(n, len(KEYPOINT_JOINTS)), finite=False)
    P = check_array(positions, name="positions", shape=(n, len(JOINT_NAMES), 3))
    Q = check_array(rotations, name="rotations", shape=(n, len(SEGMENT_NAMES), 3, 3))
    prior = check_nonnegative(prior_frames, name="prior_frames")
    cap = check_positive(max_offset_m, name="max_offset_m")
    scale = check_positive(scale_m, name="scale_m")
    thr = check_nonnegative(min_confidence, name="min_confidence")

    # d[i, k] = Q[i, s_k]^T (X[i, k] - P[i, j_k])
    d = np.einsum("nkji,nkj->nki", Q[:, _KS], X - P[:, _KJ])
    w0 = np.where(np.isfinite(conf) & (conf >= thr) & np.isfinite(d).all(axis=2), np.clip(np.nan_to_num(conf), 0, 1), 0.0)
    d = np.nan_to_num(d)
    if symmetric:  # each keypoint's own observations plus its mirror's, mirrored
        d = np.concatenate([d, d[:, _MIRROR] * _FLIP], axis=0)
        w0 = np.concatenate([w0, w0[:, _MIRROR]], axis=0)

    offsets = np.zeros((len(KEYPOINT_JOINTS), 3))
    spread = np.full(len(KEYPOINT_JOINTS), np.nan)
    counts = np.count_nonzero(w0, axis=0)
    for k in range(len(KEYPOINT_JOINTS)):
        used = w0[:, k] > 0
        if not used.any():
            continue
        dk, wk = d[used, k], w0[used, k]
        m = np.median(dk, axis=0)
        for _ in range(10):  # IRLS with Huber weights; converges in a few steps
            r = np.linalg.norm(dk - m, axis=1)
            w = wk * np.minimum(1.0, scale / np.maximum(r, 1e-12))
            m_new = (w[:, None] * dk).sum(axis=0) / w.sum()
            if np.linalg.norm(m_new - m) < 1e-5:
                m = m_new
                break
            m = m_new
        spread[k] = float(np.median(np.linalg.norm(dk - m, axis=1)))
        o = m * w.sum() / (w.sum() + prior)
        length = float(np.linalg.norm(o))
        offsets[k] = o if length <= cap else o * (cap / length)
    return MarkerOffsets(offsets, counts.astype(np.int64), spread)
