"""Silhouette comparison: the XOR energy of Sect. 6 and the distance fields of Eq. 4.

* E_F (Sect. 6): the number of set pixels in the XOR of the model's and the image's
  silhouettes, summed over all cameras (:func:`xor_energy`).
* E_S (Sect. 7.2, Eq. 4): inner and outer distance fields of an image silhouette
  (:func:`distance_fields`), looked up at a vertex's projection with sub-pixel
  bilinear interpolation (:func:`sample_image`); their difference, the signed
  distance to the outline (:func:`signed_distance`), for the rim term of
  :mod:`toolkit.refine.seed_energy`.
* Coarse-to-fine evaluation: :func:`mask_pyramid` downsamples a mask to the sizes
  that :meth:`toolkit.camera.Camera.scaled` renders at.

Masks are ``(h, w)`` bool (True = person); uint8 masks are accepted with > 127 as
person (``docs/FORMATS.md``). Pixel ``(u, v)`` is column ``u``, row ``v``; pixel
(0, 0) is the centre of the top-left pixel.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np
from scipy import ndimage

from .checks import check_array, check_image_mask, check_int, check_points

__all__ = [
    "XorEnergy",
    "DistanceFields",
    "silhouette_xor",
    "xor_energy",
    "silhouette_iou",
    "distance_fields",
    "signed_distance",
    "sample_image",
    "mask_at_points",
    "mask_pyramid",
    "pyramid_size",
]


class XorEnergy(NamedTuple):
    """The silhouette-XOR energy E_F of Sect. 6.

    Attributes
    ----------
    total : int
        Sum over cameras [px].
    per_camera : (n_cameras,) int64
        XOR pixel count of each camera [px].
    """

    total: int
    per_camera: np.ndarray


class DistanceFields(NamedTuple):
    """Inner and outer Euclidean distance fields of a silhouette (Eq. 4), [px].

    Attributes
    ----------
    inner : (h, w) float64
        For a person pixel, the distance to the nearest background pixel centre
        (1 on the silhouette's inner rim); 0 on background.
    outer : (h, w) float64
        For a background pixel, the distance to the nearest person pixel centre
        (1 on the outer rim); 0 on person pixels.
    """

    inner: np.ndarray
    outer: np.ndarray


def _pair(model: Any, image: Any) -> tuple[np.ndarray, np.ndarray]:
    m = check_image_mask(model, name="model", copy=False)
    i = check_image_mask(image, name="image", copy=False)
    if m.shape != i.shape:
        raise ValueError(f"model and image must have the same shape, got {m.shape} and {i.shape}")
    return m, i


def silhouette_xor(model: Any, image: Any) -> int:
    """Number of pixels where the model's and the image's silhouettes differ.

    Parameters
    ----------
    model : (h, w) bool or uint8
        Rendered model silhouette.
    image : (h, w) bool or uint8
        Silhouette extracted from the camera image.

    Returns
    -------
    int
        ``count(model XOR image)`` [px].
    """
    m, i = _pair(model, image)
    if m.size == 0:
        return 0
    # OpenCV's SIMD xor and count: about twice numpy's count_nonzero(m != i)
    return int(cv2.countNonZero(cv2.bitwise_xor(np.ascontiguousarray(m).view(np.uint8), np.ascontiguousarray(i).view(np.uint8))))


def xor_energy(models: Sequence[Any], images: Sequence[Any]) -> XorEnergy:
    """The silhouette-XOR energy E_F of Sect. 6 over a set of cameras.

    Parameters
    ----------
    models : sequence of (h_i, w_i) bool
        Model silhouettes, one per camera.
    images : sequence of (h_i, w_i) bool
        Image silhouettes, same order and shapes.

    Returns
    -------
    XorEnergy
        ``total`` and ``per_camera`` pixel counts.
    """
    models = list(models)
    images = list(images)
    if len(models) != len(images):
        raise ValueError(f"models and images must have the same length, got {len(models)} and {len(images)}")
    per = np.zeros(len(models), dtype=np.int64)
    for k, (m, i) in enumerate(zip(models, images)):
        try:
            per[k] = silhouette_xor(m, i)
        except (ValueError, TypeError) as exc:
            raise type(exc)(f"camera {k}: {exc}") from None
    return XorEnergy(int(per.sum()), per)


def silhouette_iou(model: Any, image: Any) -> float:
    """Intersection over union of two silhouettes.

    Parameters
    ----------
    model, image : (h, w) bool or uint8

    Returns
    -------
    float
        ``|model & image| / |model | image|`` in [0, 1]; 1.0 when both are empty
        (they agree perfectly).
    """
    m, i = _pair(model, image)
    union = int(np.count_nonzero(m | i))
    if union == 0:
        return 1.0
    return int(np.count_nonzero(m & i)) / union


def distance_fields(mask: Any) -> DistanceFields:
    """Inner and outer distance fields of a silhouette (Eq. 4), by ``cv2.distanceTransform``.

    Exact Euclidean distances between pixel centres (``DIST_L2`` with
    ``DIST_MASK_PRECISE``). The image border is not a boundary: a person pixel at the
    border measures to the nearest background pixel inside the image.

    Parameters
    ----------
    mask : (h, w) bool or uint8
        The silhouette.

    Returns
    -------
    DistanceFields
        ``inner`` and ``outer`` [px], float64. Where the other class is absent (an
        empty or a full mask) the field is ``inf`` on every pixel of the present class.
    """
    m = check_image_mask(mask, name="mask")
    inside = m.astype(np.uint8)
    out = []
    for src, present in ((inside, m), (1 - inside, ~m)):
        if present.all():  # no pixel of the other class: no boundary to measure to
            d = np.where(present, np.inf, 0.0)
        else:
            d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE).astype(np.float64)
        out.append(d)
    return DistanceFields(out[0], out[1])


def signed_distance(fields: DistanceFields) -> np.ndarray:
    """Signed distance to a silhouette's outline, ``outer - inner`` [px], positive outside.

    With the fields of :func:`distance_fields` (distances between
    pixel centres) it runs linearly from -1 at the last person pixel to +1 at the
    first background pixel, so its bilinear zero crossing is the sub-pixel outline
    midway between them. Infinite distances (a mask without outline) are clipped to
    ``h + w``.

    Parameters
    ----------
    fields : DistanceFields
        ``(inner, outer)``, each (h, w) [px].

    Returns
    -------
    (h, w) float64
    """
    if len(fields) != 2:
        raise ValueError("fields must be an (inner, outer) pair")
    inner = np.asarray(fields[0], dtype=np.float64)
    outer = np.asarray(fields[1], dtype=np.float64)
    if inner.ndim != 2 or inner.shape != outer.shape:
        raise ValueError(f"fields must be two (h, w) arrays of one shape, got {inner.shape} and {outer.shape}")
    big = float(sum(inner.shape))
    return np.clip(outer, 0.0, big) - np.clip(inner, 0.0, big)


def sample_image(field: Any, uv: Any, *, outside: float | None = None) -> np.ndarray:
    """Bilinear lookup of an image at sub-pixel points (``scipy.ndimage.map_coordinates``).

    Parameters
    ----------
    field : (h, w) or (h, w, c) float
        Image to sample (a distance field [px], or colours).
    uv : (k, 2) float
        Points ``(u, v)`` [px]: column, row; (0, 0) is the centre of the top-left pixel.
    outside : float, optional
        Value for points outside the image area ``[-0.5, w - 0.5] x [-0.5, h - 0.5]``.
        None (default) clamps them to the nearest border pixel (``mode='nearest'``),
        which is also what points in the half-pixel rim inside that area get.

    Returns
    -------
    (k,) or (k, c) float64
        Interpolated values. Non-finite field values propagate to the points that
        interpolate them (an ``inf`` neighbour may give ``nan`` at zero weight).
    """
    f = np.asarray(field)
    if f.dtype == bool or not np.issubdtype(f.dtype, np.number) or np.iscomplexobj(f):
        raise TypeError(f"field must be a real numeric image, got dtype {f.dtype}")
    if f.ndim not in (2, 3) or f.shape[0] == 0 or f.shape[1] == 0:
        raise ValueError(f"field must have shape (h, w) or (h, w, c) with h, w > 0, got {f.shape}")
    p = check_points(uv, name="uv", dim=2)
    if outside is not None:
        outside = float(check_array(outside, name="outside", shape=(), finite=False))
    h, w = f.shape[:2]
    coords = np.stack([p[:, 1], p[:, 0]])
    channels = [f] if f.ndim == 2 else [f[..., c] for c in range(f.shape[2])]
    vals = np.stack(
        [
            ndimage.map_coordinates(ch, coords, order=1, mode="nearest", prefilter=False, output=np.float64)
            for ch in channels
        ], axis=1
    )
    if outside is not None:
        out = (p[:, 0] < -0.5) | (p[:, 0] > w - 0.5) | (p[:, 1] < -0.5) | (p[:, 1] > h - 0.5)
        vals[out] = outside
    return vals[:, 0] if f.ndim == 2 else vals


def pyramid_size(size: Sequence[int], level: int) -> tuple[int, int]:
    """``(width, height)`` of pyramid level ``level``: that of ``Camera.scaled(0.5 ** level)``.

    Parameters
    ----------
    size : (2,) int
        ``(width, height)`` of level 0 [px].
    level : int
        >= 0.

    Returns
    -------
    (int, int)
        ``max(1, round(s * 0.5 ** level))`` for each side (Python rounding, as
        :meth:`toolkit.camera.Camera.scaled`).
    """
    s = check_array(size, name="size", shape=(2,), dtype=np.int64)
    if s.min() <= 0:
        raise ValueError(f"size must be positive, got {tuple(s.tolist())}")
    lv = check_int(level, name="level", minimum=0)
    f = 0.5**lv
    return max(1, int(round(int(s[0]) * f))), max(1, int(round(int(s[1]) * f)))


def mask_pyramid(mask: Any, levels: int) -> list[np.ndarray]:
    """A silhouette at ``levels`` resolutions for coarse-to-fine evaluation.

    Level ``i`` has the size that ``camera.scaled(0.5 ** i)`` renders (see
    :func:`pyramid_size`), to be compared with a silhouette rendered through that
    camera, which samples the model at each coarse pixel's centre. So the coarse mask
    is the full-resolution one read at the same points: Gaussian-weighted coverage
    (sigma = 0.4 coarse pixels, ``cv2.GaussianBlur``) interpolated at the coarse pixel
    centres (``cv2.remap``, the centres of :meth:`toolkit.camera.Camera.scaled`) and
    thresholded at one half.

    Plain area averaging over each coarse pixel's block (``INTER_AREA``) is biased at
    factor 2: a coarse centre is a corner of four fine pixels, an edge through it
    covers two of them, and the tie went to the person, so the coarse mask came out
    fatter than the model rendered at that level. Measured on the simulated studio
    (true shape and pose rendered at 1004 px, 8 cameras): XOR against the direct
    rendering 126 px per camera at 502 px and 26.8 at 251 px with area averaging;
    64 and 13.8 with this sampling.

    Parameters
    ----------
    mask : (h, w) bool or uint8
    levels : int
        Number of levels, >= 1 (level 0 is a copy of the input).

    Returns
    -------
    list of (h_i, w_i) bool
    """
    m = check_image_mask(mask, name="mask")
    n = check_int(levels, name="levels", minimum=1)
    h, w = m.shape
    if h == 0 or w == 0:
        raise ValueError(f"mask must not be empty, got shape {m.shape}")
    src = m.astype(np.float32)
    out = [m]
    for lv in range(1, n):
        wl, hl = pyramid_size((w, h), lv)
        sx, sy = wl / w, hl / h
        # Fine-pixel coordinates of the coarse centres: u = (u' + 0.5) / s - 0.5.
        xs = ((np.arange(wl) + 0.5) / sx - 0.5).astype(np.float32)
        ys = ((np.arange(hl) + 0.5) / sy - 0.5).astype(np.float32)
        blur = cv2.GaussianBlur(src, (0, 0), sigmaX=0.4 / sx, sigmaY=0.4 / sy, borderType=cv2.BORDER_REPLICATE)
        mx, my = np.meshgrid(xs, ys)
        out.append(cv2.remap(blur, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) >= 0.5)
    return out


def mask_at_points(mask: np.ndarray, camera: Any, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether 3D points project into a camera's image and onto its mask (voxel carving).

    A point counts as seen when it lies in front of the camera and its projection rounds
    to a pixel of the image; a seen point hits when that pixel is set in ``mask``.

    Parameters
    ----------
    mask : (h, w) bool
        The camera's silhouette, at the camera's image size.
    camera : toolkit.camera.Camera
        Any object with ``project``, ``depth``, ``width`` and ``height``.
    points : (k, 3) float
        World points [m].

    Returns
    -------
    seen : (k,) bool
        In front of the camera and inside its image.
    hit : (k,) bool
        Seen and on the mask.
    """
    uv = camera.project(points)
    z = camera.depth(points)
    u = np.rint(uv[:, 0])
    v = np.rint(uv[:, 1])
    seen = (z > 0) & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    hit = np.zeros(len(points), dtype=bool)
    hit[seen] = mask[v[seen].astype(np.int64), u[seen].astype(np.int64)]
    return seen, hit
