"""Body-model initialization from 3D keypoints, the keypoint energy term and ``keypoints3d.json``.

The keypoint branch of the fit (issue 14), beside the silhouette energy of Sect. 6:

- :func:`landmark_joint_weights` / :func:`joints_from_landmarks`: a detector's landmarks
  (by name: MediaPipe, BODY_25 or COCO, 2D or 3D) to the 13 joints of FORMATS.md
  (:data:`KEYPOINT_JOINTS`) as fixed affine combinations, so that the same map serves
  pixels and metres. The head centre is the midpoint of the ears. A detector's *hip*
  landmark is not the femoral head (the joint centre of the body model): annotators
  place it on the body's contour, often higher and further out, so each hip joint is
  moved towards the other hip by ``hip_inset`` of the hip-to-hip vector and down along
  the trunk by ``hip_drop`` of the hip-to-shoulder distance (both 0 by default: on the
  simulated studio MediaPipe's hip landmark already lies within 14-16 mm of the model's
  hip joint, see :data:`HIP_INSET`).
- :func:`bone_scales_from_keypoints`: bone lengths to a first set of bone scales
  (Sect. 5's per-segment scales), medians over frames.
- :func:`pose_from_keypoints`: the actor's position, facing and all 35 pose parameters
  in any frame. The root is placed from the pelvis frame (the hip line gives the
  right-left axis, the trunk the up axis), then bounded least squares over the pose
  matches the model's bone *directions* to the observed ones (bone lengths being the
  scales' business) plus the joint positions, with a weak prior towards the rest pose
  for the twists the directions cannot see. It is solved block by block down the tree
  (the trunk, then each arm and leg given the trunk; a few parameters each, so a few
  hundred kinematics evaluations), then over all parameters for a few steps.
- :class:`KeypointTerm` / :func:`keypoint_energy`: the robust, confidence-weighted
  reprojection error of the model's joints against 2D keypoints (Huber or
  Geman-McClure), a term the pose fit can add to the XOR energy. With ``offsets`` the
  term compares each keypoint with a *virtual marker* instead of the joint centre: a
  point rigidly attached to the keypoint's bone (:data:`KEYPOINT_SEGMENTS`,
  :func:`marker_positions`), the way marker-based motion capture registers markers to
  a skeleton; :mod:`.keypoint_markers` estimates the offsets per actor.
- :func:`write_keypoints3d` / :func:`read_keypoints3d`: ``OUT/keypoints3d.json``
  (``studiocap-keypoints3d/1``, FORMATS.md).
- :func:`check_init_pose`: whether a frame's 3D keypoints show the init pose of
  Sect. 6.1 (the protocol is detected, not assumed); :func:`diverse_frames`: frames
  for the skeleton adaptation when the take has no init-pose frames.
- :func:`hip_line_turn_deg`: how far a fitted skeleton's hip line is turned from the
  keypoints' (tracking's check that a pose has not drifted from its frame's keypoints).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..body.skeleton import (
    JOINT_NAMES,
    JOINT_PARENTS,
    PARAM_BOUNDS,
    PARAM_NAMES,
    SEGMENT_JOINT,
    SEGMENT_NAMES,
    Skeleton,
    check_bone_scales,
    forward_kinematics,
)
from ..camera import Camera, check_cameras
from ..checks import check_array, check_choice, check_int, check_nonnegative, check_positive
from ..fileio import read_json, write_json

__all__ = [
    "KEYPOINT_JOINTS",
    "KEYPOINTS3D_FORMAT",
    "HIP_INSET",
    "HIP_DROP",
    "landmark_joint_weights",
    "joints_from_landmarks",
    "mirror_pairs",
    "bone_scales_from_keypoints",
    "KeypointPose",
    "pose_from_keypoints",
    "KEYPOINT_SEGMENTS",
    "hip_line_turn_deg",
    "marker_positions",
    "marker_displacements",
    "KeypointTerm",
    "keypoint_energy",
    "robust_loss",
    "Keypoints3DFrame",
    "Keypoints3D",
    "write_keypoints3d",
    "read_keypoints3d",
    "InitPoseCheck",
    "check_init_pose",
    "diverse_frames",
]

KEYPOINT_JOINTS: tuple[str, ...] = (
    "head", "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r",
    "hip_l", "hip_r", "knee_l", "knee_r", "ankle_l", "ankle_r",
)  # fmt: skip
"""The 13 joints of FORMATS.md that keypoints observe, in this order."""

KEYPOINTS3D_FORMAT = "studiocap-keypoints3d/1"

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
_KS = np.array(KEYPOINT_SEGMENTS)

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


# Bone lengths measurable from the 13 joints, and the segment whose scale they give.
_LIMBS = {
    "upper_arm": ("shoulder", "elbow"), "forearm": ("elbow", "wrist"),
    "thigh": ("hip", "knee"), "shank": ("knee", "ankle"),
}  # fmt: skip


def _mid(J: np.ndarray, a: str, b: str) -> np.ndarray:
    return 0.5 * (J[..., _K[a], :] + J[..., _K[b], :])


def bone_scales_from_keypoints(skeleton: Skeleton, joints: Any, confidence: Any = None, *,
                               min_confidence: float = 0.5, symmetric: bool = True) -> np.ndarray:
    """A first set of bone scales from the observed bone lengths.

    Limb segments take the ratio of their observed length to the rest length; the
    pelvis takes the hip width, the thorax the shoulder width, the abdomen and the head
    the trunk (mid-hip to mid-shoulder) and the neck (mid-shoulder to head) lengths;
    hands and feet follow the arm and the leg. Each ratio is the median over the frames
    where both ends are confidently seen; left and right are averaged with
    ``symmetric``. Scales are clipped to [0.5, 2].

    Parameters
    ----------
    skeleton : Skeleton
        Rest geometry (its joint positions give the rest lengths).
    joints : (f, 13, 3) or (13, 3) float
        :data:`KEYPOINT_JOINTS` positions [m]; NaN where missing.
    confidence : (f, 13) or (13,) float, optional
        Joint confidences; default 1 where finite.
    min_confidence : float, default 0.5
    symmetric : bool, default True

    Returns
    -------
    (16,) float64
        Scales in :data:`~toolkit.body.skeleton.SEGMENT_NAMES` order; 1 where nothing
        could be measured.
    """
    if not isinstance(skeleton, Skeleton):
        raise TypeError(f"skeleton must be a Skeleton, got {type(skeleton).__name__}")
    J, C = _check_joints(joints, confidence)
    if J.ndim == 2:
        J, C = J[None], C[None]
    thr = check_nonnegative(min_confidence, name="min_confidence")
    ok = C >= thr
    R = skeleton.joints
    rest = {n: R[_J[n]] for n in JOINT_NAMES}

    def ratio(a: str, b: str, pa: np.ndarray, pb: np.ndarray, ra: np.ndarray, rb: np.ndarray, mask: np.ndarray) -> float:
        d = np.linalg.norm(pa - pb, axis=-1)[mask]
        d = d[np.isfinite(d)]
        return float(np.median(d) / np.linalg.norm(ra - rb)) if len(d) else math.nan

    def jr(a: str, b: str) -> float:
        return ratio(a, b, J[:, _K[a]], J[:, _K[b]], rest[a], rest[b], ok[:, _K[a]] & ok[:, _K[b]])

    s = {n: math.nan for n in SEGMENT_NAMES}
    for seg, (a, b) in _LIMBS.items():
        vals = {side: jr(f"{a}_{side}", f"{b}_{side}") for side in ("l", "r")}
        if symmetric:
            v = float(np.nanmean([vals["l"], vals["r"]])) if np.isfinite(list(vals.values())).any() else math.nan
            vals = {"l": v, "r": v}
        for side in ("l", "r"):
            s[f"{seg}_{side}"] = vals[side]
    s["pelvis"] = jr("hip_l", "hip_r")
    s["thorax"] = jr("shoulder_l", "shoulder_r")
    trunk_ok = ok[:, _K["hip_l"]] & ok[:, _K["hip_r"]] & ok[:, _K["shoulder_l"]] & ok[:, _K["shoulder_r"]]
    mh, ms = _mid(J, "hip_l", "hip_r"), _mid(J, "shoulder_l", "shoulder_r")
    rmh, rms = 0.5 * (rest["hip_l"] + rest["hip_r"]), 0.5 * (rest["shoulder_l"] + rest["shoulder_r"])
    s["abdomen"] = ratio("", "", mh, ms, rmh, rms, trunk_ok)
    head_ok = ok[:, _K["head"]] & ok[:, _K["shoulder_l"]] & ok[:, _K["shoulder_r"]]
    s["head"] = ratio("", "", J[:, _K["head"]], ms, rest["head"], rms, head_ok)
    for side in ("l", "r"):
        s[f"hand_{side}"] = float(np.nanmean([s[f"forearm_{side}"], s[f"upper_arm_{side}"]]))
        s[f"foot_{side}"] = float(np.nanmean([s[f"shank_{side}"], s[f"thigh_{side}"]]))
    out = np.array([s[n] for n in SEGMENT_NAMES], dtype=np.float64)
    known = np.isfinite(out)
    fill = float(np.median(out[known])) if known.any() else 1.0
    return np.clip(np.where(known, out, fill), 0.5, 2.0)


class KeypointPose(NamedTuple):
    """Result of :func:`pose_from_keypoints`.

    Attributes
    ----------
    pose : (35,) float64
        Pose parameters (:data:`~toolkit.body.skeleton.PARAM_NAMES`), within the limits.
    bone_scales : (16,) float64
        The bone scales used.
    positions : (17, 3) float64
        The posed skeleton's joints [m].
    joint_error_m : (13,) float64
        Distance of each fitted joint to its keypoint [m] (NaN where unobserved).
    heading_rad : float
        Facing: the angle about +Z from the world +Y to the actor's forward direction
        (the root's ``rz`` when upright) [rad].
    facing_agreement : float
        Cosine between the forward directions from the hip line and from the shoulder
        line (1: agree; near 0 or negative: a doubtful facing, e.g. left and right
        keypoints swapped in some cameras). NaN if one line is not observed.
    """

    pose: np.ndarray
    bone_scales: np.ndarray
    positions: np.ndarray
    joint_error_m: np.ndarray
    heading_rad: float
    facing_agreement: float


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def _forward(right: np.ndarray, up: np.ndarray) -> np.ndarray:
    # At rest right = +X, up = +Z and the actor faces +Y = up x right.
    f = np.cross(up, right)
    f[2] = 0.0
    return _unit(f)


# Bones whose directions the fit matches: (parent point, child point) over KEYPOINT_JOINTS.
_BONES = (
    ("shoulder_l", "elbow_l"), ("elbow_l", "wrist_l"), ("shoulder_r", "elbow_r"), ("elbow_r", "wrist_r"),
    ("hip_l", "knee_l"), ("knee_l", "ankle_l"), ("hip_r", "knee_r"), ("knee_r", "ankle_r"),
    ("hip_l", "hip_r"), ("shoulder_l", "shoulder_r"),
)  # fmt: skip
_BA = np.array([_K[a] for a, _ in _BONES])
_BB = np.array([_K[b] for _, b in _BONES])
# The wrists and ankles move none of the 13 joints: they stay where they start.
_FREE = np.array([i for i, n in enumerate(PARAM_NAMES) if not n.startswith(("wrist", "ankle"))])


def _block(params: Sequence[str], joints: Sequence[str], bones: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    free = np.array([i for i, n in enumerate(PARAM_NAMES) if n.startswith(tuple(params))])
    return free, np.array([_K[j] for j in joints]), np.array(bones, dtype=int)


_BLOCKS = (
    _block(("root", "spine", "chest", "neck"), ("head", "shoulder_l", "shoulder_r", "hip_l", "hip_r"), (8, 9)),
    _block(("shoulder_l", "elbow_l"), ("elbow_l", "wrist_l"), (0, 1)),
    _block(("shoulder_r", "elbow_r"), ("elbow_r", "wrist_r"), (2, 3)),
    _block(("hip_l", "knee_l"), ("knee_l", "ankle_l"), (4, 5)),
    _block(("hip_r", "knee_r"), ("knee_r", "ankle_r"), (6, 7)),
)
# Prior weights per angle: twists and the wrists (unseen by 13 points) are held harder.
_PRIOR = np.array([0.3 if n.endswith("_rz") else 0.05 for n in PARAM_NAMES[6:]])


def _trunk_points(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _mid(J, "hip_l", "hip_r"), _mid(J, "shoulder_l", "shoulder_r")


def pose_from_keypoints(skeleton: Skeleton, joints: Any, confidence: Any = None, *, bone_scales: Any = None,
                        min_confidence: float = 0.3, direction_weight: float = 0.3, prior_weight: float = 1.0,
                        initial_pose: Any = None) -> KeypointPose:
    """The actor's position, facing and full pose from one frame's 3D keypoints.

    Parameters
    ----------
    skeleton : Skeleton
        Rest geometry.
    joints : (13, 3) float
        :data:`KEYPOINT_JOINTS` positions [m], world frame (+Z up); NaN where missing.
        Both hips and at least one shoulder are needed to place the root.
    confidence : (13,) float, optional
        Joint confidences (default 1 where finite); they weight the residuals.
    bone_scales : (16,) float, optional
        Default: :func:`bone_scales_from_keypoints` of this frame.
    min_confidence : float, default 0.3
        Joints below it are ignored.
    direction_weight : float, default 0.3
        Weight of the unit bone-direction residuals relative to the joint positions
        (a length [m]: a 1 rad direction error costs like ``direction_weight`` m).
    prior_weight : float, default 1
        Multiplies the weak pull of the angles towards the rest pose (twists most).
    initial_pose : (35,) float, optional
        Start of the least squares (e.g. the previous frame's pose); by default the root
        is placed from the pelvis frame with every joint angle zero.

    Returns
    -------
    KeypointPose

    Raises
    ------
    ValueError
        If the hips or both shoulders are missing (no root can be placed).
    """
    if not isinstance(skeleton, Skeleton):
        raise TypeError(f"skeleton must be a Skeleton, got {type(skeleton).__name__}")
    J, C = _check_joints(joints, confidence)
    if J.shape != (len(KEYPOINT_JOINTS), 3):
        raise ValueError(f"joints must have shape ({len(KEYPOINT_JOINTS)}, 3), got {J.shape}")
    thr = check_nonnegative(min_confidence, name="min_confidence")
    wdir = check_nonnegative(direction_weight, name="direction_weight")
    wprior = check_nonnegative(prior_weight, name="prior_weight")
    C = np.where(C >= thr, C, 0.0)
    if C[_K["hip_l"]] == 0 or C[_K["hip_r"]] == 0 or (C[_K["shoulder_l"]] == 0 and C[_K["shoulder_r"]] == 0):
        raise ValueError("joints must include both hips and a shoulder to place the actor")
    scales = bone_scales_from_keypoints(skeleton, J, C) if bone_scales is None else check_bone_scales(bone_scales)
    Jz = np.where(C[:, None] > 0, J, 0.0)

    # Facing from the hip line and from the shoulder line (where both shoulders are seen).
    mid_hip = _mid(Jz, "hip_l", "hip_r")
    sh = [s for s in ("shoulder_l", "shoulder_r") if C[_K[s]] > 0]
    mid_sh = np.mean([Jz[_K[s]] for s in sh], axis=0)
    up = _unit(mid_sh - mid_hip)
    right_hip = _unit(Jz[_K["hip_r"]] - Jz[_K["hip_l"]])
    f_hip = _forward(right_hip, up)
    agreement = math.nan
    right = right_hip
    if len(sh) == 2:
        right_sh = _unit(Jz[_K["shoulder_r"]] - Jz[_K["shoulder_l"]])
        f_sh = _forward(right_sh, up)
        agreement = float(np.dot(f_hip, f_sh))
        # Lines that disagree (swapped labels somewhere): trust the hips alone.
        right = _unit(right_hip + right_sh) if agreement > 0 else right_hip

    if initial_pose is None:
        x_axis = _unit(right - np.dot(right, up) * up)
        y_axis = np.cross(up, x_axis)
        Rroot = np.column_stack([x_axis, y_axis, up])
        rz, ry, rx = Rotation.from_matrix(Rroot).as_euler("ZYX")
        x0 = np.zeros(len(PARAM_NAMES))
        x0[3:6] = rx, ry, rz
        # Root translation: put the model's mid-hip on the observed one.
        kin = forward_kinematics(skeleton, x0, bone_scales=scales)
        x0[0:3] = mid_hip - 0.5 * (kin.positions[_J["hip_l"]] + kin.positions[_J["hip_r"]])
    else:
        x0 = check_array(initial_pose, name="initial_pose", shape=(len(PARAM_NAMES),))
    lo, hi = PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1]
    # Away from the bounds: trf makes no progress from a start on one (a straight elbow at 0).
    margin = np.minimum(0.05, 0.05 * (hi - lo))
    x0 = np.clip(x0, lo + margin, hi - margin)

    w = np.sqrt(C)
    bw = np.sqrt(np.minimum(C[_BA], C[_BB])) * wdir
    obs_dir = _unit(Jz[_BB] - Jz[_BA])
    prior = _PRIOR * wprior * 0.1

    prior_all = np.concatenate([np.zeros(6), prior])

    def solve(x: np.ndarray, free: np.ndarray, joints: np.ndarray, bones: np.ndarray, nfev: int) -> np.ndarray:
        """Least squares over the parameters ``free`` on the given joints and bones only."""
        full = x.copy()

        def residuals(xf: np.ndarray) -> np.ndarray:
            full[free] = xf
            P = forward_kinematics(skeleton, full, bone_scales=scales).positions[_KJ]
            rp = ((P[joints] - Jz[joints]) * w[joints, None]).ravel()
            rd = ((_unit(P[_BB[bones]] - P[_BA[bones]]) - obs_dir[bones]) * bw[bones, None]).ravel()
            return np.concatenate([rp, rd, prior_all[free] * xf])

        sol = least_squares(residuals, x[free], bounds=(lo[free], hi[free]), method="trf", xtol=1e-6, ftol=1e-7,
                            max_nfev=nfev)
        out = x.copy()
        out[free] = sol.x
        return out

    # Block by block down the tree (the trunk, then each limb given the trunk: few
    # parameters each, so few kinematics evaluations), then all free parameters together.
    pose = x0
    for free, joints, bones in _BLOCKS:
        pose = solve(pose, free, joints, bones, 40)
    pose = solve(pose, _FREE, np.arange(len(KEYPOINT_JOINTS)), np.arange(len(_BONES)), 8)
    kin = forward_kinematics(skeleton, pose, bone_scales=scales)
    err = np.linalg.norm(kin.positions[_KJ] - J, axis=1)
    err[C == 0] = np.nan
    fwd = kin.rotations[0] @ np.array([0.0, 1.0, 0.0])
    heading = float(math.atan2(-fwd[0], fwd[1]))
    return KeypointPose(pose=pose, bone_scales=scales, positions=kin.positions, joint_error_m=err,
                        heading_rad=heading, facing_agreement=agreement)


# -- the keypoint reprojection term ---------------------------------------------------------


def robust_loss(r: Any, *, loss: str = "geman_mcclure", scale: float = 10.0) -> np.ndarray:
    """A robust penalty of residual lengths.

    Parameters
    ----------
    r : (...) float
        Residual lengths (>= 0) [px].
    loss : {'geman_mcclure', 'huber', 'l2'}
        ``geman_mcclure``: ``s^2 r^2 / (r^2 + s^2)`` (saturates at ``s^2``: an outlier
        costs at most that); ``huber``: ``r^2 / 2`` up to ``s``, then ``s (r - s / 2)``;
        ``l2``: ``r^2``.
    scale : float, default 10
        ``s`` [px].

    Returns
    -------
    (...) float64
        Penalties [px^2]; all three behave as ``r^2`` (Huber ``r^2 / 2``) near zero.
    """
    r = np.abs(np.asarray(r, dtype=np.float64))
    loss = check_choice(loss, ("geman_mcclure", "huber", "l2"), name="loss")
    s = check_positive(scale, name="scale")
    if loss == "l2":
        return r * r
    if loss == "huber":
        return np.where(r <= s, 0.5 * r * r, s * (r - 0.5 * s))
    return s * s * r * r / (r * r + s * s)


def marker_positions(positions: Any, rotations: Any, offsets: Any) -> np.ndarray:
    """Where the virtual markers of :data:`KEYPOINT_JOINTS` are on a posed skeleton.

    Marker ``k`` is the joint plus its offset carried rigidly by its bone
    (:data:`KEYPOINT_SEGMENTS`): ``X_k = P[joint_k] + Q[segment_k] @ offsets[k]``.

    Parameters
    ----------
    positions : (17, 3) float
        The posed skeleton's joints [m] (:data:`~toolkit.body.skeleton.JOINT_NAMES` order).
    rotations : (16, 3, 3) float
        Each segment's world rotation relative to its rest orientation
        (:data:`~toolkit.body.skeleton.SEGMENT_NAMES` order; ``PosedBody.segment_transforms[:, :3, :3]``,
        or ``Kinematics.rotations[SEGMENT_JOINT]``).
    offsets : (13, 3) float
        Each marker's offset from its joint in its bone's frame [m]: the world axes at the
        rest pose (+X the actor's right, +Y forward, +Z up).

    Returns
    -------
    (13, 3) float64
        The markers' world positions [m].
    """
    P = check_array(positions, name="positions", shape=(len(JOINT_NAMES), 3))
    return P[_KJ] + marker_displacements(rotations, offsets)


def marker_displacements(rotations: Any, offsets: Any) -> np.ndarray:
    """Each virtual marker's displacement from its joint on a posed skeleton, ``Q[segment_k] @ offsets[k]``.

    Parameters
    ----------
    rotations : (16, 3, 3) float
        Each segment's world rotation relative to its rest orientation (as :func:`marker_positions`).
    offsets : (13, 3) float
        The markers' offsets in their bones' frames [m].

    Returns
    -------
    (13, 3) float64
        World displacements [m]: :func:`marker_positions` minus the joints.
    """
    Q = check_array(rotations, name="rotations", shape=(len(SEGMENT_NAMES), 3, 3))
    o = check_array(offsets, name="offsets", shape=(len(KEYPOINT_JOINTS), 3))
    return np.einsum("kij,kj->ki", Q[_KS], o)


class KeypointTerm:
    """The keypoint reprojection energy of one frame, for the pose fit.

    ``E(joints) = sum_c sum_k w_ck rho(|pi_c(X_k) - u_ck|) / sum w_ck`` over the
    :data:`KEYPOINT_JOINTS` seen by each camera, ``w`` the detection confidence and
    ``rho`` :func:`robust_loss`; a mean penalty [px^2], so its weight against the XOR
    energy does not depend on the number of cameras or keypoints. ``X_k`` is the joint,
    or with ``offsets`` the joint's virtual marker (:func:`marker_positions`).

    Parameters
    ----------
    cameras : sequence of Camera, length c
    uv : (c, 13, 2) float
        2D joints [px] (e.g. :func:`joints_from_landmarks` of each camera's landmarks);
        NaN where missing.
    confidence : (c, 13) float
    loss : {'geman_mcclure', 'huber', 'l2'}, default 'geman_mcclure'
    scale_px : float, default 10
    min_confidence : float, default 0.3
    offsets : (13, 3) float, optional
        Virtual-marker offsets [m] in the bones' frames (:func:`marker_positions`;
        estimated by :func:`toolkit.fit.keypoint_markers.estimate_marker_offsets`).
        Default: none (every keypoint compared with its joint centre).
    """

    def __init__(self, cameras: Sequence[Camera], uv: Any, confidence: Any, *, loss: str = "geman_mcclure",
                 scale_px: float = 10.0, min_confidence: float = 0.3, offsets: Any = None) -> None:
        self.cameras = check_cameras(cameras)
        c, k = len(self.cameras), len(KEYPOINT_JOINTS)
        self.uv = check_array(uv, name="uv", shape=(c, k, 2), finite=False)
        conf = check_array(confidence, name="confidence", shape=(c, k), finite=False)
        thr = check_nonnegative(min_confidence, name="min_confidence")
        ok = np.isfinite(conf) & (conf >= thr) & np.all(np.isfinite(self.uv), axis=2)
        self.weights = np.where(ok, np.clip(np.nan_to_num(conf), 0.0, 1.0), 0.0)
        self.loss = check_choice(loss, ("geman_mcclure", "huber", "l2"), name="loss")
        self.scale_px = check_positive(scale_px, name="scale_px")
        o = None if offsets is None else check_array(offsets, name="offsets", shape=(k, 3))
        self.offsets: np.ndarray | None = None if o is None or not o.any() else o
        self._total = float(self.weights.sum())

    @property
    def n_observed(self) -> int:
        """Number of (camera, joint) detections that count."""
        return int(np.count_nonzero(self.weights))

    def residuals_px(self, joints: Any) -> np.ndarray:
        """Reprojection distance [px] of ``joints (13, 3)`` [m] in every camera: (c, 13), NaN where unseen."""
        X = check_array(joints, name="joints", shape=(len(KEYPOINT_JOINTS), 3))
        d = np.stack([np.linalg.norm(cam.project(X) - uv, axis=1) for cam, uv in zip(self.cameras, self.uv)])
        return np.where(self.weights > 0, d, np.nan)

    def __call__(self, joints: Any) -> float:
        """The energy [px^2] of 13 points ``(13, 3)`` [m] compared as they are (0 if nothing is seen)."""
        if self._total == 0:
            return 0.0
        d = np.nan_to_num(self.residuals_px(joints))
        return float((self.weights * robust_loss(d, loss=self.loss, scale=self.scale_px)).sum() / self._total)

    def points(self, positions: Any, *, rotations: Any = None) -> np.ndarray:
        """The 13 points the keypoints are compared with on a skeleton ``(17, 3)`` [m]: its
        joints, or with ``offsets`` its markers (then ``rotations (16, 3, 3)``, the
        segments' rotations, are required; :func:`marker_positions`)."""
        P = check_array(positions, name="positions", shape=(len(JOINT_NAMES), 3))
        if self.offsets is None:
            return P[_KJ]
        if rotations is None:
            raise ValueError("rotations are required: this keypoint term compares the keypoints with virtual "
                             "markers (offsets), which turn with their bones")
        return marker_positions(P, rotations, self.offsets)

    def of_positions(self, positions: Any, *, rotations: Any = None) -> float:
        """The energy of a full skeleton ``(17, 3)`` (:data:`~toolkit.body.skeleton.JOINT_NAMES`
        order); ``rotations (16, 3, 3)`` as :meth:`points` (required with ``offsets``)."""
        return self(self.points(positions, rotations=rotations))


def keypoint_energy(joints: Any, cameras: Sequence[Camera], uv: Any, confidence: Any, *,
                    loss: str = "geman_mcclure", scale_px: float = 10.0, min_confidence: float = 0.3) -> float:
    """One-shot :class:`KeypointTerm`: the robust keypoint reprojection energy [px^2].

    Parameters
    ----------
    joints : (13, 3) float
        Model joint positions [m] in :data:`KEYPOINT_JOINTS` order.
    cameras, uv, confidence, loss, scale_px, min_confidence
        As :class:`KeypointTerm`.
    """
    return KeypointTerm(cameras, uv, confidence, loss=loss, scale_px=scale_px, min_confidence=min_confidence)(joints)


# -- OUT/keypoints3d.json ----------------------------------------------------------------


class Keypoints3DFrame(NamedTuple):
    """One frame of ``keypoints3d.json``.

    Attributes
    ----------
    frame : int
    points : (k, 3) float64
        World positions [m]; NaN rows for points that could not be triangulated.
    confidence : (k,) float64
    reprojection_px : dict of str to float
        RMS reprojection error per camera [px] (cameras without a value are absent).
    """

    frame: int
    points: np.ndarray
    confidence: np.ndarray
    reprojection_px: dict[str, float]


class Keypoints3D(NamedTuple):
    """Contents of ``keypoints3d.json``: the point names and the frames."""

    names: tuple[str, ...]
    frames: list[Keypoints3DFrame]


def write_keypoints3d(path: str | os.PathLike, names: Sequence[str], frames: Sequence[Keypoints3DFrame]) -> Path:
    """Write ``keypoints3d.json`` (``studiocap-keypoints3d/1``, FORMATS.md): strict JSON.

    Parameters
    ----------
    path : path
        The file; written to a temporary name and renamed into place.
    names : sequence of str, length k
    frames : sequence of Keypoints3DFrame
        Each with ``points (k, 3)``; NaN points are written ``null``.

    Returns
    -------
    Path
    """
    names = [str(n) for n in names]
    k = len(names)
    out = []
    for i, fr in enumerate(frames):
        P = check_array(fr.points, name=f"frames[{i}].points", shape=(k, 3), finite=False)
        c = check_array(fr.confidence, name=f"frames[{i}].confidence", shape=(k,), finite=False)
        pts: list[Any] = []
        for p, ci in zip(P, c):
            if np.all(np.isfinite(p)):
                pts.append([round(float(v), 6) for v in p] + [round(float(np.clip(np.nan_to_num(ci), 0, 1)), 4)])
            else:
                pts.append(None)
        rep = {str(cam): round(float(v), 3) for cam, v in dict(fr.reprojection_px).items() if np.isfinite(v)}
        out.append({"frame": int(fr.frame), "points": pts, "reprojection_px": rep})
    doc = {"format": KEYPOINTS3D_FORMAT, "names": names, "frames": out}
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return write_json(p, doc)


def read_keypoints3d(path: str | os.PathLike) -> Keypoints3D:
    """Read ``keypoints3d.json``.

    Raises
    ------
    ValueError
        Naming the file: not JSON, an unknown format tag, or a malformed frame.
    """
    p = Path(path)
    doc = read_json(p, missing="no such keypoints3d file")  # strict: regular file, UTF-8, no NaN
    fmt = doc.get("format") if isinstance(doc, dict) else None
    if not isinstance(fmt, str) or fmt.rsplit("/", 1)[0] != KEYPOINTS3D_FORMAT.rsplit("/", 1)[0]:
        raise ValueError(f"{p}: not a keypoints3d file (format {fmt!r}, expected {KEYPOINTS3D_FORMAT!r})")
    if fmt.rsplit("/", 1)[-1] != "1":
        raise ValueError(f"{p}: unknown version {fmt!r} (this version reads {KEYPOINTS3D_FORMAT!r})")
    names = doc.get("names")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{p}: names must be a list of strings")
    rows = doc.get("frames", [])
    if not isinstance(rows, list):
        raise ValueError(f"{p}: frames must be a list")
    frames = []
    for i, fr in enumerate(rows):
        try:
            pts = fr["points"]
            if len(pts) != len(names):
                raise ValueError(f"{len(pts)} points for {len(names)} names")
            P = np.full((len(names), 3), np.nan)
            c = np.zeros(len(names))
            for j, q in enumerate(pts):
                if q is not None:
                    P[j] = [float(v) for v in q[:3]]
                    c[j] = float(q[3]) if len(q) > 3 else 1.0
            rep = {str(k): float(v) for k, v in dict(fr.get("reprojection_px", {})).items()}
            frames.append(Keypoints3DFrame(int(fr["frame"]), P, c, rep))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ValueError(f"{p}: frames[{i}] is malformed ({exc})") from None
    return Keypoints3D(tuple(names), frames)


# -- the init-pose protocol, frames for pose diversity ----------------------------------------


class InitPoseCheck(NamedTuple):
    """Result of :func:`check_init_pose`: does a frame show the initialization pose?

    Attributes
    ----------
    shows : bool
    reason : str
        What is off when ``shows`` is False ('' otherwise), e.g. ``'arms at 5/8 deg'``.
    arm_deg : (2,) float64
        Angle of each upper arm (left, right) from the trunk's downward direction [deg]
        (0: hanging, 90: horizontal); NaN where unseen.
    knee_deg : (2,) float64
        Flexion of each knee (angle between thigh and shank) [deg]; NaN where unseen.
    tilt_deg : float
        Angle of the trunk (mid-hip to mid-shoulder) from +Z [deg].
    """

    shows: bool
    reason: str
    arm_deg: np.ndarray
    knee_deg: np.ndarray
    tilt_deg: float


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if not (nu > 1e-9 and nv > 1e-9) or not (np.isfinite(nu) and np.isfinite(nv)):
        return math.nan
    return math.degrees(math.acos(float(np.clip(np.dot(u, v) / (nu * nv), -1.0, 1.0))))


def hip_line_turn_deg(positions: Any, joints: Any, confidence: Any = None, *, min_confidence: float = 0.3) -> float:
    """How far a skeleton's hip line is turned about +Z from the 3D keypoints' [deg].

    The angle between the horizontal parts of the left-to-right hip vectors. A
    detector's hips are surface landmarks, not the femoral heads, but the line through
    them is parallel to the joints' (on the simulated walks, Tai Chi and squats a fit
    that tracks well stays within 16 degrees of its keypoints; one that drifted in a
    turn, with the pelvis twisted against the legs, was 23-32 degrees off).

    Parameters
    ----------
    positions : (17, 3) float
        The skeleton's joints [m] (:data:`~toolkit.body.skeleton.JOINT_NAMES` order).
    joints : (13, 3) float
        :data:`KEYPOINT_JOINTS` positions [m] (NaN where missing).
    confidence : (13,) float, optional
        Default 1 where finite; a hip below ``min_confidence`` counts as missing.
    min_confidence : float, default 0.3

    Returns
    -------
    float
        In [0, 180] degrees; NaN where a hip keypoint is missing or a hip line is vertical.
    """
    P = check_array(positions, name="positions", shape=(len(JOINT_NAMES), 3))
    X, c = _check_joints(joints, confidence)
    hl, hr = _K["hip_l"], _K["hip_r"]
    if not (c[hl] >= min_confidence and c[hr] >= min_confidence):
        return math.nan
    up = np.array([1.0, 1.0, 0.0])
    return _angle_deg((P[_J["hip_r"]] - P[_J["hip_l"]]) * up, (X[hr] - X[hl]) * up)


def check_init_pose(joints: Any, confidence: Any = None, *, arm_deg: tuple[float, float] = (20.0, 105.0),
                    max_knee_deg: float = 25.0, max_tilt_deg: float = 20.0, min_confidence: float = 0.3) -> InitPoseCheck:
    """Whether 3D keypoints show the initialization pose of FORMATS.md.

    The init pose: standing upright, legs straight, both arms raised sideways between
    30 and 90 degrees from the body. Tested with margins for keypoint noise: each upper
    arm within ``arm_deg`` of the trunk's downward direction, each knee bent less than
    ``max_knee_deg``, the trunk within ``max_tilt_deg`` of vertical.

    Parameters
    ----------
    joints : (13, 3) float
        :data:`KEYPOINT_JOINTS` [m], world (+Z up); NaN where missing.
    confidence : (13,) float, optional
    arm_deg : (lo, hi) float
    max_knee_deg, max_tilt_deg, min_confidence : float

    Returns
    -------
    InitPoseCheck
        ``shows`` is False when a needed joint is missing (``reason`` says which).
    """
    J, C = _check_joints(joints, confidence)
    if J.shape != (len(KEYPOINT_JOINTS), 3):
        raise ValueError(f"joints must have shape ({len(KEYPOINT_JOINTS)}, 3), got {J.shape}")
    ok = C >= check_nonnegative(min_confidence, name="min_confidence")
    missing = [n for n in KEYPOINT_JOINTS if n != "head" and not ok[_K[n]]]
    nan2 = np.full(2, np.nan)
    if missing:
        return InitPoseCheck(False, f"not seen: {', '.join(missing)}", nan2, nan2.copy(), math.nan)
    mh, ms = _trunk_points(J)
    down = mh - ms
    tilt = _angle_deg(ms - mh, np.array([0.0, 0.0, 1.0]))
    arms = np.array([_angle_deg(J[_K[f"elbow_{s}"]] - J[_K[f"shoulder_{s}"]], down) for s in ("l", "r")])
    knees = np.array([_angle_deg(J[_K[f"knee_{s}"]] - J[_K[f"hip_{s}"]], J[_K[f"ankle_{s}"]] - J[_K[f"knee_{s}"]])
                      for s in ("l", "r")])
    why = []
    if not tilt <= max_tilt_deg:
        why.append(f"trunk {tilt:.0f} deg from vertical")
    if not np.all((arms >= arm_deg[0]) & (arms <= arm_deg[1])):
        why.append(f"arms at {arms[0]:.0f}/{arms[1]:.0f} deg from the body")
    if not np.all(knees <= max_knee_deg):
        why.append(f"knees bent {knees[0]:.0f}/{knees[1]:.0f} deg")
    return InitPoseCheck(not why, "; ".join(why), arms, knees, float(tilt))


def diverse_frames(poses: Any, n: int, *, first: int | None = None) -> np.ndarray:
    """``n`` rows of ``poses`` chosen for pose diversity (farthest-point sampling).

    The distance between two poses is the Euclidean distance of their joint angles
    (the root's translation and rotation left out: where the actor stands and faces
    tells nothing about the bone lengths). Skeleton adaptation on such frames sees every
    bone bent in some frame and straight in another.

    Parameters
    ----------
    poses : (m, 35) float
        One pose per candidate frame; rows with NaN are never chosen.
    n : int
        How many to choose (at most the number of valid rows).
    first : int, optional
        The row chosen first (e.g. the start frame of tracking); default the valid
        row farthest from the mean pose.

    Returns
    -------
    (k,) int64
        Row indices, sorted, ``k = min(n, valid rows)``.
    """
    P = check_array(poses, name="poses", shape=(None, len(PARAM_NAMES)), finite=False)
    n = check_int(n, name="n", minimum=1)
    valid = np.all(np.isfinite(P), axis=1)
    if not valid.any():
        return np.zeros(0, dtype=np.int64)
    A = np.where(valid[:, None], P[:, 6:], 0.0)
    if first is None or not valid[first]:
        mean = A[valid].mean(axis=0)
        first = int(np.argmax(np.where(valid, np.linalg.norm(A - mean, axis=1), -1.0)))
    chosen = [int(first)]
    d = np.where(valid, np.linalg.norm(A - A[first], axis=1), -1.0)
    while len(chosen) < min(n, int(valid.sum())):
        j = int(np.argmax(d))
        if d[j] < 0:
            break
        chosen.append(j)
        d = np.minimum(d, np.where(valid, np.linalg.norm(A - A[j], axis=1), -1.0))
        d[chosen] = -1.0
    return np.array(sorted(chosen), dtype=np.int64)
