"""The keypoint detector protocol and the landmark name tables (issue 14).

A *detector* turns one RGB image into 2D keypoints (:class:`KeypointDetector`); a
*source* hands out the keypoints of a take by camera and frame (:class:`KeypointSource`),
whether a detector computes them (:class:`DetectingSource`) or another tool already
wrote them (:class:`ingest.keypoints.openpose.OpenPoseFolder`). Keypoints are in pixels
with pixel (0, 0) the centre of the top-left pixel (FORMATS.md), confidence in [0, 1].

Landmark names are snake_case strings; the tables below are the landmark orders of
MediaPipe Pose (33), OpenPose BODY_25 (25) and COCO (17), with the actor's own left and
right.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from toolkit.checks import check_array

__all__ = [
    "Keypoints2D",
    "KeypointDetector",
    "KeypointSource",
    "DetectingSource",
    "MEDIAPIPE_NAMES",
    "BODY25_NAMES",
    "COCO_NAMES",
    "names_for_count",
    "check_keypoints",
    "MAX_KEYPOINT_PX",
]

#: The largest keypoint coordinate accepted [px], either sign: far beyond any image
#: (``toolkit.checks.MAX_IMAGE_SIDE`` is 16384 px), yet bounded, so that a stray ``1e308``
#: in a keypoint file is refused where it is read, not met later as a triangulation
#: whose SVD does not converge.
MAX_KEYPOINT_PX = 1e6

MEDIAPIPE_NAMES: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_pinky", "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_heel", "right_heel", "left_foot_index", "right_foot_index",
)  # fmt: skip
"""The 33 landmarks of MediaPipe Pose, in its order."""

BODY25_NAMES: tuple[str, ...] = (
    "nose", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder",
    "left_elbow", "left_wrist", "mid_hip", "right_hip", "right_knee", "right_ankle",
    "left_hip", "left_knee", "left_ankle", "right_eye", "left_eye", "right_ear", "left_ear",
    "left_big_toe", "left_small_toe", "left_heel", "right_big_toe", "right_small_toe", "right_heel",
)  # fmt: skip
"""The 25 keypoints of OpenPose's BODY_25 model, in its order."""

COCO_NAMES: tuple[str, ...] = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
    "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)  # fmt: skip
"""The 17 keypoints of COCO (and of OpenPose's COCO-17 / RTMPose body models)."""


def names_for_count(n: int) -> tuple[str, ...]:
    """The landmark names of a known model with ``n`` keypoints (33, 25 or 17).

    Raises
    ------
    ValueError
        For any other count.
    """
    table = {len(MEDIAPIPE_NAMES): MEDIAPIPE_NAMES, len(BODY25_NAMES): BODY25_NAMES, len(COCO_NAMES): COCO_NAMES}
    if n not in table:
        raise ValueError(f"no known keypoint model has {n} keypoints (known: 33 MediaPipe, 25 BODY_25, 17 COCO); give the names")
    return table[n]


class Keypoints2D(NamedTuple):
    """The keypoints of one image.

    Attributes
    ----------
    uv : (k, 2) float64
        Pixel positions [px]; NaN where the keypoint was not found.
    confidence : (k,) float64
        In [0, 1]; 0 where the keypoint was not found.
    """

    uv: np.ndarray
    confidence: np.ndarray

    @classmethod
    def missing(cls, k: int) -> "Keypoints2D":
        """``k`` keypoints none of which was found."""
        return cls(np.full((k, 2), np.nan), np.zeros(k))


def check_keypoints(uv: Any, confidence: Any, *, name: str = "keypoints") -> Keypoints2D:
    """Check and normalize keypoints: ``uv (k, 2)`` [px] (NaN allowed, else within
    :data:`MAX_KEYPOINT_PX` of 0), ``confidence (k,)`` in [0, 1].

    A keypoint with a NaN position gets confidence 0; NaN confidences become 0.
    """
    uv = check_array(uv, name=f"{name} uv", shape=(None, 2), finite=False)
    conf = check_array(confidence, name=f"{name} confidence", shape=(len(uv),), finite=False)
    if np.any(np.isinf(uv)):
        raise ValueError(f"{name} uv must be finite or NaN, got infinite values")
    far = np.flatnonzero((np.abs(uv) > MAX_KEYPOINT_PX).any(axis=1))
    if len(far):
        raise ValueError(f"{name} keypoint {far[0]} lies at {uv[far[0]].tolist()} px, beyond the "
                         f"{MAX_KEYPOINT_PX:g} px a keypoint may lie from the image ({len(far)} such)")
    conf = np.nan_to_num(conf, nan=0.0)
    if np.any((conf < 0) | (conf > 1)):
        raise ValueError(f"{name} confidence must lie in [0, 1], got {conf.min():g}..{conf.max():g}")
    bad = ~np.all(np.isfinite(uv), axis=1)
    conf[bad] = 0.0
    uv[bad] = np.nan
    return Keypoints2D(uv, conf)


@runtime_checkable
class KeypointDetector(Protocol):
    """Anything that finds the keypoints of one person in an RGB image."""

    @property
    def names(self) -> tuple[str, ...]:
        """The landmark names, in output order."""
        ...

    def detect(self, image: np.ndarray) -> Keypoints2D:
        """Keypoints of the most prominent person in ``image (h, w, 3) uint8`` RGB."""
        ...


@runtime_checkable
class KeypointSource(Protocol):
    """Keypoints of a take by camera name and frame index."""

    @property
    def names(self) -> tuple[str, ...]:
        """The landmark names, in output order."""
        ...

    def keypoints(self, cam: str, frame: int) -> Keypoints2D | None:
        """The keypoints of ``cam`` at ``frame``; None where there are none (a dropped
        frame, no file, no person)."""
        ...


class DetectingSource:
    """A :class:`KeypointSource` that runs a detector on the images of a take.

    Parameters
    ----------
    take : ingest.take.Take
        The take (anything with ``has_image(cam, frame)`` and ``image(cam, frame)``).
    detector : KeypointDetector
        The detector; for a tracking detector, ask for the frames of one camera in order.
    """

    def __init__(self, take: Any, detector: KeypointDetector) -> None:
        if not isinstance(detector, KeypointDetector):
            raise TypeError(f"detector must be a KeypointDetector, got {type(detector).__name__}")
        self.take = take
        self.detector = detector

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.detector.names)

    def keypoints(self, cam: str, frame: int) -> Keypoints2D | None:
        if not self.take.has_image(cam, frame):
            return None
        kp = self.detector.detect(self.take.image(cam, frame))
        return None if not np.any(kp.confidence > 0) else kp
