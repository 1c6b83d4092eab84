"""Image quality of a rendered view against a real one: PSNR and SSIM, in a box or whole.

Free-viewpoint results are reported under two protocols that differ by several dB on
the same render: inside the person's bounding box (Neural Body and most human-capture
papers) and over the whole image (where the empty background inflates the figure).
:func:`compare_views` gives both. In both, the background is removed from the two
images the same way before comparing: the real image is composited over black with the
true silhouette, the render with its own alpha, so the figures measure the person and
where the render's outline disagrees with the true one, not the studio backdrop (which a
reconstruction of the person does not model).

SSIM is scikit-image's ``structural_similarity`` (Wang et al. 2004: 7 x 7 uniform
window, data range 255, averaged over the colour channels): a well-kept implementation
rather than our own.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .checks import check_array, check_image_mask, check_int

__all__ = ["ViewQuality", "psnr", "ssim", "mask_box", "compare_views"]


class ViewQuality(NamedTuple):
    """PSNR [dB] and SSIM of a render, in the person's box and over the whole image."""

    psnr_box_db: float
    ssim_box: float
    psnr_image_db: float
    ssim_image: float
    box: tuple[int, int, int, int]  # (u0, u1, v0, v1), half-open [px]


def _pair(a: Any, b: Any) -> tuple[np.ndarray, np.ndarray]:
    x = check_array(a, name="image", dtype=np.float64)
    y = check_array(b, name="reference", dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError(f"image and reference must have the same shape, got {x.shape} and {y.shape}")
    return x, y


def psnr(image: Any, reference: Any, *, data_range: float = 255.0) -> float:
    """Peak signal-to-noise ratio [dB] of ``image`` against ``reference``.

    ``10 log10(data_range^2 / MSE)`` over every pixel and channel; ``inf`` for identical
    images (callers writing JSON map it to null).
    """
    x, y = _pair(image, reference)
    if x.size == 0:
        raise ValueError("image is empty")
    mse = float(np.mean((x - y) ** 2))
    return float("inf") if mse == 0 else float(10.0 * np.log10(data_range**2 / mse))


def ssim(image: Any, reference: Any, *, data_range: float = 255.0) -> float:
    """Structural similarity (scikit-image) of two images ``(h, w)`` or ``(h, w, c)``.

    Images smaller than the 7 x 7 window are compared with the largest odd window that fits.
    """
    from skimage.metrics import structural_similarity

    x, y = _pair(image, reference)
    win = min(7, *(s if s % 2 else s - 1 for s in x.shape[:2]))
    if win < 3:
        raise ValueError(f"images of {x.shape[1]}x{x.shape[0]} px are too small for SSIM (3 x 3 at least)")
    return float(structural_similarity(x, y, data_range=data_range, win_size=win,
                                       channel_axis=2 if x.ndim == 3 else None))


def mask_box(mask: Any, *, margin_px: int = 0) -> tuple[int, int, int, int]:
    """Bounding box ``(u0, u1, v0, v1)`` (half-open) of a mask's true pixels, widened by
    ``margin_px`` and clipped to the image; ``(0, 0, 0, 0)`` for an empty mask."""
    m = check_image_mask(mask)
    margin = check_int(margin_px, name="margin_px", minimum=0)
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if rows.size == 0:
        return (0, 0, 0, 0)
    h, w = m.shape
    return (max(0, int(cols[0]) - margin), min(w, int(cols[-1]) + 1 + margin),
            max(0, int(rows[0]) - margin), min(h, int(rows[-1]) + 1 + margin))


def compare_views(render_rgb: Any, render_alpha: Any, image: Any, mask: Any, *,
                  margin_px: int = 4) -> ViewQuality:
    """PSNR and SSIM of a render against a real image of the same camera.

    Parameters
    ----------
    render_rgb : (h, w, 3) float or uint8
        The rendered colours, 0..255, in the real camera's colours.
    render_alpha : (h, w) float
        The render's coverage in [0, 1].
    image : (h, w, 3) uint8 or float
        The real image.
    mask : (h, w) bool or uint8
        The true silhouette of the person in ``image``.
    margin_px : int, default 4
        Margin around the union of the true silhouette's and the render's bounding boxes.

    Returns
    -------
    ViewQuality
    """
    r = check_array(render_rgb, name="render_rgb", dtype=np.float64)
    a = check_array(render_alpha, name="render_alpha", dtype=np.float64, shape=r.shape[:2])
    g = check_array(image, name="image", dtype=np.float64, shape=r.shape)
    m = check_image_mask(mask, name="mask", shape=r.shape[:2])
    rc = np.clip(r, 0, 255) * a[..., None]
    gc = g * m[..., None]
    b1, b2 = mask_box(m), mask_box(a > 0)
    boxes = [b for b in (b1, b2) if b[1] > b[0]]
    if not boxes:
        raise ValueError("neither the true silhouette nor the render covers any pixel")
    h, w = m.shape
    u0 = max(0, min(b[0] for b in boxes) - margin_px)
    u1 = min(w, max(b[1] for b in boxes) + margin_px)
    v0 = max(0, min(b[2] for b in boxes) - margin_px)
    v1 = min(h, max(b[3] for b in boxes) + margin_px)
    box = (u0, u1, v0, v1)
    rb, gb = rc[v0:v1, u0:u1], gc[v0:v1, u0:u1]
    return ViewQuality(psnr(rb, gb), ssim(rb, gb), psnr(rc, gc), ssim(rc, gc), box)
