"""Person segmentation without a clean plate: MediaPipe Pose's mask (optional extra ``keypoints``).

For footage without any image of the empty studio (paper Sect. 4 assumes one), the
silhouette can come from a person segmentation network. mediapipe 0.10.14's legacy
Pose solution computes one alongside the landmarks (``enable_segmentation``) with the
full landmark model inside the wheel: nothing is downloaded at run time.

:class:`PersonSegmenter` returns the probability map at the input's resolution (the
image is downscaled to ``max_side_px`` for the network and the map scaled back
bilinearly); :meth:`PersonSegmenter.mask` thresholds it. MediaPipe segments the most
prominent person only, which is what a single-actor take needs.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from toolkit.checks import check_int, check_positive

__all__ = ["PersonSegmenter", "segmentation_available"]

_INSTALL_HINT = ("person segmentation needs MediaPipe: install the keypoints extra "
                 "(bash scripts/setup.sh, or pip install mediapipe==0.10.14)")


def segmentation_available() -> bool:
    """Whether mediapipe's legacy Pose solution (with its segmentation) can be imported."""
    try:
        from mediapipe.python.solutions import pose  # noqa: F401
    except Exception:
        return False
    return True


class PersonSegmenter:
    """MediaPipe Pose's person segmentation, one graph; a context manager.

    Parameters
    ----------
    tracking : bool, default True
        Track the person from the previous image (MediaPipe also smooths the mask over
        time); one instance then sees one camera's frames in order (:meth:`reset`
        between cameras). False detects the person in every image.
    max_side_px : int, default 512
        Longer side of the image given to the network.
    threshold : float, default 0.5
        Probability above which a pixel is person (:meth:`mask`).

    Raises
    ------
    ValueError
        If mediapipe is not installed.
    """

    def __init__(self, *, tracking: bool = True, max_side_px: int = 512, threshold: float = 0.5) -> None:
        self.max_side_px = check_int(max_side_px, name="max_side_px", minimum=32)
        self.threshold = check_positive(threshold, name="threshold")
        self._args = dict(static_image_mode=not tracking, model_complexity=1, smooth_landmarks=bool(tracking),
                          enable_segmentation=True, smooth_segmentation=bool(tracking),
                          min_detection_confidence=0.5, min_tracking_confidence=0.5)
        try:
            from mediapipe.python.solutions import pose as mp_pose
        except ImportError:
            raise ValueError(_INSTALL_HINT) from None
        self._module = mp_pose
        self._pose: Any = mp_pose.Pose(**self._args)

    def reset(self) -> None:
        """Forget the tracked person (start of another camera's frames)."""
        self._pose.close()
        self._pose = self._module.Pose(**self._args)

    def probability(self, image: np.ndarray) -> np.ndarray:
        """Per-pixel probability that the pixel is the person.

        Parameters
        ----------
        image : (h, w, 3) uint8
            RGB.

        Returns
        -------
        (h, w) float32
            In [0, 1]; all zero when no person is found.
        """
        from .keypoints.mediapipe_pose import run_pose_graph

        res, (h, w) = run_pose_graph(self._pose, image, max_side_px=self.max_side_px)
        m = res.segmentation_mask
        if m is None:
            return np.zeros((h, w), np.float32)
        m = np.asarray(m, np.float32)
        if m.shape != (h, w):
            m = cv2.resize(m, (w, h), interpolation=cv2.INTER_LINEAR)
        return np.clip(m, 0.0, 1.0)

    def mask(self, image: np.ndarray) -> np.ndarray:
        """The person's silhouette: ``(h, w)`` bool, probability above ``threshold``."""
        return self.probability(image) > self.threshold

    def close(self) -> None:
        """Release the MediaPipe graph."""
        self._pose.close()

    def __enter__(self) -> "PersonSegmenter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
