"""A free-viewpoint render as images: a camera's own colours and 8-bit RGBA."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..camera import Camera, check_camera

if TYPE_CHECKING:
    from .texturer import FreeViewRender

__all__ = ["to_camera_colors", "rgba_image"]


def to_camera_colors(rgb: Any, camera: Camera) -> np.ndarray:
    """Map reference colours into ``camera``'s own colour response.

    The inverse of the camera's ``color_transform`` (which maps the camera's colours to
    the reference): what that camera would have recorded. Identity without a transform.

    Parameters
    ----------
    rgb : (h, w, 3) float
        Reference colours, 0..255.
    camera : Camera

    Returns
    -------
    (h, w, 3) float32
        Not clipped.
    """
    cam = check_camera(camera)
    x = np.asarray(rgb, dtype=np.float64)
    if cam.color_transform is None:
        return x.astype(np.float32)
    A = np.asarray(cam.color_transform, dtype=np.float64)
    M, b = A[:, :3], A[:, 3]
    y = (x.reshape(-1, 3) - b) @ np.linalg.inv(M).T
    return y.reshape(x.shape).astype(np.float32)


def rgba_image(render: FreeViewRender, *, rgb: Any = None) -> np.ndarray:
    """An 8-bit RGBA image of a render (colour clipped to 0..255, alpha = coverage).

    Parameters
    ----------
    render : FreeViewRender
    rgb : (h, w, 3) float, optional
        Colours to use instead of ``render.rgb`` (e.g. :func:`to_camera_colors` of it).
    """
    c = render.rgb if rgb is None else np.asarray(rgb)
    out = np.empty(c.shape[:2] + (4,), dtype=np.uint8)
    out[..., :3] = np.clip(np.rint(c), 0, 255)
    out[..., 3] = np.clip(np.rint(render.alpha * 255.0), 0, 255)
    return out
