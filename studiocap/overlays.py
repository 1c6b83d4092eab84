"""Pictures of the silhouette fit: the model's silhouette over the camera image, XOR coloured.

Per frame and camera (issue 7): the image, dimmed, with

- pixels where model and image silhouettes agree tinted yellow (visible on a green
  studio backdrop too),
- XOR pixels where the model covers background (model only) in red,
- XOR pixels of the person the model misses (image only) in blue,

so a glance shows where the fit is too fat, too thin or misplaced.

:func:`keypoint_overlay` (issue 14): the detected 2D keypoints (green dots joined by the
skeleton's bones) and the triangulated 3D keypoints reprojected (magenta crosses) over
the image, and optionally the fitted model's joints (yellow rings): where a green dot
and its cross part, that camera's detection or calibration disagrees with the others.
"""

from __future__ import annotations

import os
from typing import Any

import cv2
import numpy as np

from toolkit.checks import check_image_mask

__all__ = ["AGREE_RGB", "IMAGE_ONLY_RGB", "MODEL_ONLY_RGB", "keypoint_overlay", "silhouette_overlay", "write_overlay"]

DETECTED_RGB = (60, 230, 60)
REPROJECTED_RGB = (255, 60, 255)
MODEL_JOINT_RGB = (255, 220, 40)

#: Bones drawn between the 13 keypoint joints (toolkit.fit.landmarks.KEYPOINT_JOINTS order).
_BONES = ((1, 2), (1, 3), (3, 5), (2, 4), (4, 6), (7, 8), (7, 9), (9, 11), (8, 10), (10, 12), (1, 7), (2, 8))

MODEL_ONLY_RGB = (255, 40, 40)
IMAGE_ONLY_RGB = (40, 90, 255)
AGREE_RGB = (255, 210, 60)


def silhouette_overlay(image: Any, model_mask: Any, image_mask: Any, *, alpha: float = 0.45) -> np.ndarray:
    """The fitted silhouette over ``image`` with the XOR pixels coloured.

    Parameters
    ----------
    image : (h, w, 3) uint8 or None
        RGB camera image; None draws on black.
    model_mask : (h, w) bool
        Rendered model silhouette.
    image_mask : (h, w) bool
        The image silhouette it was fitted to.
    alpha : float
        Opacity of the tint on agreeing pixels (XOR pixels are painted opaque).

    Returns
    -------
    (h, w, 3) uint8
        RGB picture.
    """
    m = check_image_mask(model_mask, name="model_mask")
    t = check_image_mask(image_mask, name="image_mask", shape=m.shape)
    if image is None:
        base = np.zeros(m.shape + (3,), dtype=np.float32)
    else:
        img = np.asarray(image)
        if img.shape != m.shape + (3,) or img.dtype != np.uint8:
            raise ValueError(f"image must be (h, w, 3) uint8 matching the masks {m.shape}, got {img.shape} {img.dtype}")
        base = img.astype(np.float32) * 0.6
    if not 0 <= alpha <= 1:
        raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
    out = base
    both = m & t
    out[both] = (1 - alpha) * out[both] + alpha * np.asarray(AGREE_RGB, np.float32)
    out[m & ~t] = MODEL_ONLY_RGB
    out[t & ~m] = IMAGE_ONLY_RGB
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def keypoint_overlay(image: Any, detected: Any, confidence: Any, reprojected: Any = None, *, model_joints: Any = None,
                     min_confidence: float = 0.3, size: tuple[int, int] | None = None) -> np.ndarray:
    """2D keypoints and reprojected 3D keypoints over a camera image.

    Parameters
    ----------
    image : (h, w, 3) uint8 or None
        RGB camera image; None draws on black (give ``size``).
    detected : (k, 2) float
        Detected keypoints [px] (NaN where missing), the 13 joints' order for the bones.
    confidence : (k,) float
        Detections below ``min_confidence`` are not drawn.
    reprojected : (k, 2) float, optional
        The triangulated points projected into this camera [px] (NaN where none).
    model_joints : (k, 2) float, optional
        The fitted model's joints projected [px].
    size : (w, h), optional
        Picture size without an image.

    Returns
    -------
    (h, w, 3) uint8
    """
    if image is None:
        if size is None:
            raise ValueError("size is required without an image")
        pic = np.zeros((int(size[1]), int(size[0]), 3), np.uint8)
    else:
        img = np.asarray(image)
        if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise ValueError(f"image must be (h, w, 3) uint8, got {img.shape} {img.dtype}")
        pic = (img.astype(np.float32) * 0.7).astype(np.uint8)
    h, w = pic.shape[:2]
    r = max(2, round(min(h, w) / 160))
    uv = np.asarray(detected, dtype=float).reshape(-1, 2)
    ok = np.asarray(confidence, dtype=float).reshape(-1) >= min_confidence
    ok &= np.all(np.isfinite(uv), axis=1)

    def pt(p: np.ndarray) -> tuple[int, int]:
        return int(round(float(np.clip(p[0], -4 * w, 5 * w)))), int(round(float(np.clip(p[1], -4 * h, 5 * h))))

    for a, b in _BONES:
        if a < len(uv) and b < len(uv) and ok[a] and ok[b]:
            cv2.line(pic, pt(uv[a]), pt(uv[b]), DETECTED_RGB, max(1, r // 2), cv2.LINE_AA)
    for p, o in zip(uv, ok):
        if o:
            cv2.circle(pic, pt(p), r, DETECTED_RGB, -1, cv2.LINE_AA)
    if model_joints is not None:
        for p in np.asarray(model_joints, dtype=float).reshape(-1, 2):
            if np.all(np.isfinite(p)):
                cv2.circle(pic, pt(p), 2 * r, MODEL_JOINT_RGB, max(1, r // 2), cv2.LINE_AA)
    if reprojected is not None:
        for p in np.asarray(reprojected, dtype=float).reshape(-1, 2):
            if np.all(np.isfinite(p)):
                cv2.drawMarker(pic, pt(p), REPROJECTED_RGB, cv2.MARKER_CROSS, 4 * r, max(1, r // 2), cv2.LINE_AA)
    return pic


def write_overlay(path: str | os.PathLike, picture: Any) -> None:
    """Write an RGB picture as PNG (parent folders created)."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    pic = np.asarray(picture)
    if pic.ndim != 3 or pic.shape[2] != 3 or pic.dtype != np.uint8:
        raise ValueError(f"picture must be (h, w, 3) uint8, got {pic.shape} {pic.dtype}")
    if not cv2.imwrite(path, cv2.cvtColor(pic, cv2.COLOR_RGB2BGR)):
        raise OSError(f"{path}: cannot write the picture")
