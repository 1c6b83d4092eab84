"""The keypoint energy term: the robust reprojection error of the model's joints against 2D keypoints.

:class:`KeypointTerm` / :func:`keypoint_energy`: the robust, confidence-weighted
reprojection error of the model's joints against 2D keypoints (Huber or Geman-McClure,
:func:`robust_loss`), a term the pose fit can add to the XOR energy (issue 14, beside
the silhouette energy of Sect. 6). With ``offsets`` the term compares each keypoint with
a *virtual marker* instead of the joint centre: a point rigidly attached to the
keypoint's bone (:data:`~.landmarks.KEYPOINT_SEGMENTS`, :func:`marker_positions`), the
way marker-based motion capture registers markers to a skeleton;
:mod:`.keypoint_markers` estimates the offsets per actor.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..body.skeleton import JOINT_NAMES, SEGMENT_NAMES
from ..camera import Camera, check_cameras
from ..checks import check_array, check_choice, check_nonnegative, check_positive
from .landmarks import KEYPOINT_JOINTS, KEYPOINT_SEGMENTS, _KJ

__all__ = [
    "robust_loss",
    "marker_positions",
    "marker_displacements",
    "KeypointTerm",
    "keypoint_energy",
]

_KS = np.array(KEYPOINT_SEGMENTS)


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
    """Where the virtual markers of :data:`~.landmarks.KEYPOINT_JOINTS` are on a posed skeleton.

    Marker ``k`` is the joint plus its offset carried rigidly by its bone
    (:data:`~.landmarks.KEYPOINT_SEGMENTS`): ``X_k = P[joint_k] + Q[segment_k] @ offsets[k]``.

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
    :data:`~.landmarks.KEYPOINT_JOINTS` seen by each camera, ``w`` the detection confidence and
    ``rho`` :func:`robust_loss`; a mean penalty [px^2], so its weight against the XOR
    energy does not depend on the number of cameras or keypoints. ``X_k`` is the joint,
    or with ``offsets`` the joint's virtual marker (:func:`marker_positions`).

    Parameters
    ----------
    cameras : sequence of Camera, length c
    uv : (c, 13, 2) float
        2D joints [px] (e.g. :func:`~.landmarks.joints_from_landmarks` of each camera's landmarks);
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
        Model joint positions [m] in :data:`~.landmarks.KEYPOINT_JOINTS` order.
    cameras, uv, confidence, loss, scale_px, min_confidence
        As :class:`KeypointTerm`.
    """
    return KeypointTerm(cameras, uv, confidence, loss=loss, scale_px=scale_px, min_confidence=min_confidence)(joints)
