"""2D body keypoints from MediaPipe's legacy Pose solution (optional extra ``keypoints``).

mediapipe 0.10.14 ships ``pose_detection.tflite`` and ``pose_landmark_full.tflite``
inside its wheel, so :class:`MediaPipePose` runs offline: nothing is downloaded at run
time. Only ``model_complexity=1`` (the full model, inside the wheel) is offered; the lite
and heavy models are not shipped and MediaPipe would try to download them.

The image is downscaled (area averaging) to at most ``max_side_px`` before detection:
the landmark network works at 256 x 256 anyway, and the person detector at 224 x 224,
so a 1004 px image gains nothing but time. MediaPipe returns coordinates normalized by
the image size with 0 at the image's left edge; they map back to full-resolution pixel
centres as ``u = x * width - 0.5``. The confidence of a landmark is MediaPipe's
``visibility`` (its estimate that the landmark is visible and in the image).
"""

from __future__ import annotations

import warnings
from typing import Any

import cv2
import numpy as np

from toolkit.checks import check_int, check_positive

from .protocol import MEDIAPIPE_NAMES, Keypoints2D

__all__ = ["MediaPipePose", "mediapipe_available", "run_pose_graph"]

_INSTALL_HINT = (
    "MediaPipe is not installed: install the keypoints extra "
    "(bash scripts/setup.sh, or pip install --no-deps mediapipe==0.10.14 absl-py flatbuffers 'protobuf<5')"
)


def mediapipe_available() -> bool:
    """Whether ``mediapipe`` (with its legacy Pose solution) can be imported."""
    try:
        from mediapipe.python.solutions import pose  # noqa: F401
    except Exception:
        return False
    return True


def run_pose_graph(pose: Any, image: Any, *, max_side_px: int) -> tuple[Any, tuple[int, int]]:
    """Run a mediapipe Pose graph on one RGB image, downscaled to ``max_side_px`` first.

    The one place that prepares images for MediaPipe (used by the keypoint detector and
    by :class:`ingest.segmentation.PersonSegmenter`).

    Parameters
    ----------
    pose : mediapipe.python.solutions.pose.Pose
        An open graph.
    image : (h, w, 3) uint8
        RGB.
    max_side_px : int
        Longest side given to the network [px]; larger images are shrunk (area averaging).

    Returns
    -------
    result : mediapipe's result (``pose_landmarks``, ``segmentation_mask``)
    (h, w) : tuple of int
        The input's size [px] (landmarks are normalized to it).
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must have shape (h, w, 3), got {img.shape}")
    if img.dtype != np.uint8:
        raise TypeError(f"image must be uint8 RGB, got dtype {img.dtype}")
    h, w = img.shape[:2]
    s = max_side_px / max(h, w)
    small = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA) if s < 1 else img
    with warnings.catch_warnings():
        # protobuf 4.25 deprecates an API that mediapipe 0.10.14 calls on every image.
        warnings.filterwarnings("ignore", message="SymbolDatabase.GetPrototype", category=UserWarning)
        res = pose.process(np.ascontiguousarray(small))
    return res, (h, w)


class MediaPipePose:
    """MediaPipe Pose as a :class:`~ingest.keypoints.protocol.KeypointDetector`.

    Holds one MediaPipe graph; use it as a context manager (or call :meth:`close`).

    Parameters
    ----------
    tracking : bool, default False
        False runs the person detector on every image (``static_image_mode``); True
        tracks the person from the previous image (faster, smoother), so one instance
        must see the frames of one camera in order (call :meth:`reset` between cameras).
    max_side_px : int, default 512
        Images are downscaled so that their longer side is at most this before detection.
    min_detection_confidence : float, default 0.5
        MediaPipe's threshold of the person detector.
    min_tracking_confidence : float, default 0.5
        MediaPipe's threshold below which tracking falls back to detection.

    Raises
    ------
    ValueError
        If mediapipe is not installed (the message says how to install it).
    """

    def __init__(self, *, tracking: bool = False, max_side_px: int = 512, min_detection_confidence: float = 0.5,
                 min_tracking_confidence: float = 0.5) -> None:
        self.max_side_px = check_int(max_side_px, name="max_side_px", minimum=32)
        self.tracking = bool(tracking)
        self._args = dict(static_image_mode=not self.tracking, model_complexity=1, smooth_landmarks=self.tracking,
                          enable_segmentation=False,
                          min_detection_confidence=check_positive(min_detection_confidence, name="min_detection_confidence"),
                          min_tracking_confidence=check_positive(min_tracking_confidence, name="min_tracking_confidence"))
        try:
            from mediapipe.python.solutions import pose as mp_pose
        except ImportError:
            raise ValueError(_INSTALL_HINT) from None
        self._module = mp_pose
        self._pose: Any = mp_pose.Pose(**self._args)

    @property
    def names(self) -> tuple[str, ...]:
        return MEDIAPIPE_NAMES

    def reset(self) -> None:
        """Forget the tracked person (start of another camera's sequence)."""
        self._pose.close()
        self._pose = self._module.Pose(**self._args)

    def detect(self, image: np.ndarray) -> Keypoints2D:
        """The 33 landmarks of the most prominent person in ``image``.

        Parameters
        ----------
        image : (h, w, 3) uint8
            RGB.

        Returns
        -------
        Keypoints2D
            ``uv (33, 2)`` [px] at the input's resolution, ``confidence (33,)``; all
            missing (NaN, 0) when no person is found.
        """
        res, (h, w) = run_pose_graph(self._pose, image, max_side_px=self.max_side_px)
        if res.pose_landmarks is None:
            return Keypoints2D.missing(len(MEDIAPIPE_NAMES))
        lm = res.pose_landmarks.landmark
        a = np.array([(p.x, p.y, p.visibility) for p in lm], dtype=np.float64)
        uv = np.column_stack([a[:, 0] * w - 0.5, a[:, 1] * h - 0.5])
        return Keypoints2D(uv, np.clip(a[:, 2], 0.0, 1.0))

    def close(self) -> None:
        """Release the MediaPipe graph."""
        self._pose.close()

    def __enter__(self) -> "MediaPipePose":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
