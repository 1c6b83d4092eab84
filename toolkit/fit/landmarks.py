"""A detector's landmarks to the 13 joints of FORMATS.md that keypoints observe.

Part of the keypoint branch of the fit (issue 14), beside the silhouette energy of Sect. 6.
:func:`landmark_joint_weights` / :func:`joints_from_landmarks` map a detector's landmarks
(by name: MediaPipe, BODY_25 or COCO, 2D or 3D) to the 13 joints
(:data:`KEYPOINT_JOINTS`) as fixed affine combinations, so that the same map serves
pixels and metres. The head centre is the midpoint of the ears. A detector's *hip*
landmark is not the femoral head (the joint centre of the body model): annotators
place it on the body's contour, often higher and further out, so each hip joint is
moved towards the other hip by ``hip_inset`` of the hip-to-hip vector and down along
the trunk by ``hip_drop`` of the hip-to-shoulder distance (both 0 by default: on the
simulated studio MediaPipe's hip landmark already lies within 14-16 mm of the model's
hip joint, see :data:`HIP_INSET`).

The rest of the branch builds on these joints: :mod:`.keypoint_start` (the pose from
3D keypoints), :mod:`.keypoint_term` (the energy term), :mod:`.keypoint_checks`,
:mod:`.keypoint_markers` and :mod:`.keypoints3d_file` (``keypoints3d.json``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..body.skeleton import JOINT_NAMES, JOINT_PARENTS, SEGMENT_JOINT
from ..checks import check_array

__all__ = [
    "KEYPOINT_JOINTS",
    "HIP_INSET",
    "HIP_DROP",
    "landmark_joint_weights",
    "joints_from_landmarks",
    "mirror_pairs",
    "KEYPOINT_SEGMENTS",
]

KEYPOINT_JOINTS: tuple[str, ...] = (
    "head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
    "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
)  # fmt: skip
"""The 13 joints of FORMATS.md that keypoints observe, in this order."""

HIP_INSET = 0.0
"""Default fraction of the hip-to-hip vector by which a detector's hip landmark moves
inwards to the femoral head. 0: on the simulated studio MediaPipe's hip landmarks lie
within 14-16 mm of the body model's hip joints, and the best-fitting correction is
-0.02..-0.04 (bench/bench_keypoints.py --part sim); set it for a detector or subjects
whose hip landmark sits on the pelvis contour (0.1-0.2)."""
HIP_DROP = 0.0
"""Default fraction of the mid-hip to mid-shoulder distance by which a detector's hip
landmark moves down (along the trunk) to the femoral head (measured best fit on the
simulated studio: 0.02, i.e. about 1 cm; left at 0)."""

_J = {n: JOINT_NAMES.index(n) for n in JOINT_NAMES}
_KJ = np.array([_J[n] for n in KEYPOINT_JOINTS])
_K = {n: i for i, n in enumerate(KEYPOINT_JOINTS)}

KEYPOINT_SEGMENTS: tuple[int, ...] = tuple(SEGMENT_JOINT.index(JOINT_PARENTS[_J[n]]) for n in KEYPOINT_JOINTS)
"""The segment (:data:`~toolkit.body.skeleton.SEGMENT_NAMES` index) each of
:data:`KEYPOINT_JOINTS` is attached to as a virtual marker: the segment ending at the
joint (the one its parent joint drives), e.g. the thigh for the knee, the pelvis for the
hips, the thorax for the shoulders, the head for the head."""

# Direct landmark for each joint (the head and hips are combinations, below).
_DIRECT = {
    "shoulder_l": "left_shoulder", "shoulder_r": "right_shoulder",
    "elbow_l": "left_elbow", "elbow_r": "right_elbow",
    "wrist_l": "left_wrist", "wrist_r": "right_wrist",
    "knee_l": "left_knee", "knee_r": "right_knee",
    "ankle_l": "left_ankle", "ankle_r": "right_ankle",
}  # fmt: skip



def _norm_name(n: str) -> str:
    """``LShoulder`` / ``left_shoulder`` / ``left shoulder`` -> ``left_shoulder``."""
    s = str(n).strip()
    if s[:1] in "LR" and s[1:2].isupper():
        s = ("left_" if s[0] == "L" else "right_") + s[1:]
    out = []
    for i, ch in enumerate(s):
        if ch.isupper() and i and s[i - 1] not in "_ ":
            out.append("_")
        out.append(ch.lower())
    return "".join(out).replace(" ", "_").replace("__", "_")



def landmark_joint_weights(names: Sequence[str], *, hip_inset: float = HIP_INSET, hip_drop: float = HIP_DROP) -> np.ndarray:
    """The affine map from a detector's landmarks to :data:`KEYPOINT_JOINTS`.

    Parameters
    ----------
    names : sequence of str, length L
        The detector's landmark names (snake_case ``left_shoulder`` or OpenPose's
        ``LShoulder``); must include shoulders, elbows, wrists, hips, knees, ankles and
        both ears (for the head).
    hip_inset, hip_drop : float
        The hip correction (module docstring), fractions of the hip-to-hip vector and of
        the mid-hip to mid-shoulder vector.

    Returns
    -------
    (13, L) float64
        Each row sums to 1: ``joints = W @ landmarks`` for 2D or 3D landmarks.

    Raises
    ------
    ValueError
        If a landmark the map needs is missing from ``names``.
    """
    idx = {_norm_name(n): i for i, n in enumerate(names)}
    need = set(_DIRECT.values()) | {"left_hip", "right_hip", "left_ear", "right_ear"}
    missing = sorted(need - set(idx))
    if missing:
        raise ValueError(f"names lack the landmark(s) {', '.join(missing)} needed for the 13 joints")
    a = float(hip_inset)
    b = float(hip_drop)
    W = np.zeros((len(KEYPOINT_JOINTS), len(names)))
    for j, lm in _DIRECT.items():
        W[_K[j], idx[lm]] = 1.0
    W[_K["head"], idx["left_ear"]] = W[_K["head"], idx["right_ear"]] = 0.5
    for side, this, other in (("l", "left", "right"), ("r", "right", "left")):
        row = W[_K[f"hip_{side}"]]
        row[idx[f"{this}_hip"]] += 1.0 - a
        row[idx[f"{other}_hip"]] += a
        # down along the trunk: - b * (mid_shoulder - mid_hip)
        for n in ("left_shoulder", "right_shoulder"):
            row[idx[n]] -= 0.5 * b
        for n in ("left_hip", "right_hip"):
            row[idx[n]] += 0.5 * b
    return W


def mirror_pairs(names: Sequence[str]) -> np.ndarray:
    """Index pairs of the left and right landmarks among ``names`` (``left_knee`` with
    ``right_knee``; OpenPose's ``LKnee`` / ``RKnee`` too): the ``mirror`` argument of
    :func:`toolkit.fit.triangulate.triangulate_keypoints`.

    Returns
    -------
    (m, 2) int64
        ``[left, right]`` per pair, in the order of the left names.
    """
    idx = {_norm_name(n): i for i, n in enumerate(names)}
    out = [(i, idx["right" + n[4:]]) for n, i in idx.items() if n.startswith("left") and "right" + n[4:] in idx]
    # MediaPipe's mouth corners are ``mouth_left`` / ``mouth_right``
    out += [(i, idx[n[:-4] + "right"]) for n, i in idx.items() if n.endswith("_left") and n[:-4] + "right" in idx]
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def joints_from_landmarks(points: Any, confidence: Any, names: Sequence[str], *, hip_inset: float = HIP_INSET,
                          hip_drop: float = HIP_DROP) -> tuple[np.ndarray, np.ndarray]:
    """The 13 joints from a detector's landmarks (2D [px] or 3D [m]).

    Parameters
    ----------
    points : (..., L, d) float
        Landmark positions; NaN where missing.
    confidence : (..., L) float
        Landmark confidences in [0, 1].
    names : sequence of str, length L
    hip_inset, hip_drop : float
        See :func:`landmark_joint_weights`.

    Returns
    -------
    joints : (..., 13, d) float64
        NaN where a contributing landmark is missing.
    confidence : (..., 13) float64
        The smallest confidence of the contributing landmarks (0 where missing).
    """
    P = check_array(points, name="points", finite=False)
    C = check_array(confidence, name="confidence", finite=False)
    if P.ndim < 2 or P.shape[-2] != len(names) or C.shape != P.shape[:-1]:
        raise ValueError(f"points must be (..., {len(names)}, d) and confidence (..., {len(names)}), "
                         f"got {P.shape} and {C.shape}")
    W = landmark_joint_weights(names, hip_inset=hip_inset, hip_drop=hip_drop)
    used = W != 0
    bad = ~np.all(np.isfinite(P), axis=-1) | ~np.isfinite(C) | (C <= 0)
    J = np.einsum("jl,...ld->...jd", W, np.where(bad[..., None], 0.0, P))
    Cj = np.where(used, np.where(bad, 0.0, C)[..., None, :], np.inf).min(axis=-1)
    missing = (bad[..., None, :] & used).any(axis=-1)
    J[missing] = np.nan
    Cj[missing] = 0.0
    return J, Cj


def _check_joints(joints: Any, confidence: Any) -> tuple[np.ndarray, np.ndarray]:
    J = check_array(joints, name="joints", finite=False)
    if J.shape[-2:] != (len(KEYPOINT_JOINTS), 3):
        raise ValueError(f"joints must have shape (..., {len(KEYPOINT_JOINTS)}, 3), got {J.shape}")
    if confidence is None:
        C = np.where(np.all(np.isfinite(J), axis=-1), 1.0, 0.0)
    else:
        C = check_array(confidence, name="confidence", shape=J.shape[:-1], finite=False)
        C = np.where(np.all(np.isfinite(J), axis=-1) & np.isfinite(C), np.clip(C, 0.0, 1.0), 0.0)
    return J, C


def _mid(J: np.ndarray, a: str, b: str) -> np.ndarray:
    return 0.5 * (J[..., _K[a], :] + J[..., _K[b], :])
