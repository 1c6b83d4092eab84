"""Pictures of the silhouette fit: the model's silhouette over the camera image, XOR coloured.

Per frame and camera (issue 7): the image, dimmed, with

- pixels where model and image silhouettes agree tinted yellow (visible on a green
  studio backdrop too),
- XOR pixels where the model covers background (model only) in red,
- XOR pixels of the person the model misses (image only) in blue,

so a glance shows where the fit is too fat, too thin or misplaced.
"""

from __future__ import annotations

import os
from typing import Any

import cv2
import numpy as np

from toolkit.checks import check_image_mask

__all__ = ["AGREE_RGB", "IMAGE_ONLY_RGB", "MODEL_ONLY_RGB", "silhouette_overlay", "write_overlay"]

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


def write_overlay(path: str | os.PathLike, picture: Any) -> None:
    """Write an RGB picture as PNG (parent folders created)."""
    path = os.fspath(path)
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    pic = np.asarray(picture)
    if pic.ndim != 3 or pic.shape[2] != 3 or pic.dtype != np.uint8:
        raise ValueError(f"picture must be (h, w, 3) uint8, got {pic.shape} {pic.dtype}")
    if not cv2.imwrite(path, cv2.cvtColor(pic, cv2.COLOR_RGB2BGR)):
        raise OSError(f"{path}: cannot write the picture")
