"""Body-model initialization from 3D keypoints: first bone scales and the pose of any frame.

The keypoint start of the fit (issue 14), from the 13 joints of :mod:`.landmarks`:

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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from ..body.skeleton import (
    JOINT_NAMES,
    PARAM_BOUNDS,
    PARAM_NAMES,
    SEGMENT_NAMES,
    Skeleton,
    check_bone_scales,
    forward_kinematics,
)
from ..checks import check_array, check_nonnegative
from .landmarks import KEYPOINT_JOINTS, _J, _K, _KJ, _check_joints, _mid

__all__ = [
    "bone_scales_from_keypoints",
    "KeypointPose",
    "pose_from_keypoints",
]

# Bone lengths measurable from the 13 joints, and the segment whose scale they give.
_LIMBS = {
    "upper_arm": ("shoulder", "elbow"), "forearm": ("elbow", "wrist"),
    "thigh": ("hip", "knee"), "shank": ("knee", "ankle"),
}  # fmt: skip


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
        :data:`~.landmarks.KEYPOINT_JOINTS` positions [m]; NaN where missing.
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


def pose_from_keypoints(skeleton: Skeleton, joints: Any, confidence: Any = None, *, bone_scales: Any = None,
                        min_confidence: float = 0.3, direction_weight: float = 0.3, prior_weight: float = 1.0,
                        initial_pose: Any = None) -> KeypointPose:
    """The actor's position, facing and full pose from one frame's 3D keypoints.

    Parameters
    ----------
    skeleton : Skeleton
        Rest geometry.
    joints : (13, 3) float
        :data:`~.landmarks.KEYPOINT_JOINTS` positions [m], world frame (+Z up); NaN where missing.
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
