"""Checks on 3D keypoints: the init-pose protocol, frames for pose diversity, a pose's drift.

- :func:`check_init_pose`: whether a frame's 3D keypoints show the init pose of
  Sect. 6.1 (the protocol is detected, not assumed); :func:`diverse_frames`: frames
  for the skeleton adaptation when the take has no init-pose frames.
- :func:`hip_line_turn_deg`: how far a fitted skeleton's hip line is turned from the
  keypoints' (tracking's check that a pose has not drifted from its frame's keypoints).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..body.skeleton import JOINT_NAMES, PARAM_NAMES
from ..checks import check_array, check_int, check_nonnegative
from .landmarks import KEYPOINT_JOINTS, _J, _K, _check_joints, _mid

__all__ = [
    "InitPoseCheck",
    "check_init_pose",
    "hip_line_turn_deg",
    "diverse_frames",
]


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


def _trunk_points(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _mid(J, "hip_l", "hip_r"), _mid(J, "shoulder_l", "shoulder_r")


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
        :data:`~.landmarks.KEYPOINT_JOINTS` positions [m] (NaN where missing).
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
        :data:`~.landmarks.KEYPOINT_JOINTS` [m], world (+Z up); NaN where missing.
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
