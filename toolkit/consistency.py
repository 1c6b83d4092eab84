"""Multi-view colour consistency of mesh vertices (Sect. 7.1, Eqs. 1-2).

Each vertex is projected into every camera that sees it and the image is sampled
there bilinearly (:func:`toolkit.silhouette.sample_image`; pixel (0, 0) is the
centre of the top-left pixel, as everywhere in studiocap). Eq. 1 averages the samples
over the cameras that see the vertex, Eq. 2 takes the mean squared deviation from that
average:

``E_I(v) = sum_i gamma_i(v) || I_i(v) - Ibar(v) ||^2 / sum_i gamma_i(v)``

with ``||.||^2`` **summed over the three RGB channels**, so E_I is in
[(intensity level)^2] on the images' 0..255 scale (a vertex whose samples scatter by a
standard deviation of s levels in each channel has E_I = 3 s^2). Under a Lambertian
surface at its true position every camera sees the same colour and E_I is 0 up to
noise; a misplaced surface samples different surface points in different views.

The images must be in one colour space: apply each camera's colour transform first
(:meth:`toolkit.camera.Camera.apply_color_transform`).

A vertex seen by fewer than ``min_cameras`` (default 2) cameras has no measurable
consistency: its E_I is **NaN** (not 0, so that "unknown" is never mistaken for
"consistent"), and :func:`inconsistent_vertices` does not classify it as inconsistent.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from .camera import Camera, check_cameras, check_per_camera
from .checks import check_array, check_image, check_int, check_vertices
from .silhouette import sample_image

__all__ = ["Consistency", "consistency_from_samples", "sample_vertex_colors", "color_consistency", "inconsistent_vertices"]


class Consistency(NamedTuple):
    """Colour consistency of every vertex.

    Attributes
    ----------
    mean : (n, 3) float64
        Eq. 1: mean RGB over the cameras that see the vertex (0..255 scale); NaN where
        no camera sees it.
    energy : (n,) float64
        Eq. 2: E_I [(intensity level)^2, summed over RGB]; NaN where fewer than
        ``min_cameras`` cameras see the vertex.
    n_visible : (n,) int64
        Number of cameras that see the vertex and whose image contains its projection.
    """

    mean: np.ndarray
    energy: np.ndarray
    n_visible: np.ndarray


def _check_cameras_images(images: Any, cameras: Any) -> tuple[list[np.ndarray], list[Camera]]:
    cams = list(check_cameras(cameras, allow_empty=True))
    imgs = check_per_camera(images, cams, name="images", what="image")
    checked = []
    for i, (img, cam) in enumerate(zip(imgs, cams)):
        raw = np.asarray(img)
        if raw.ndim != 3 or raw.shape[2] != 3:
            raise ValueError(f"images[{i}] must have shape (h, w, 3), got {raw.shape}")
        if raw.shape[:2] != (cam.height, cam.width):
            raise ValueError(f"images[{i}] must be (h, w) = ({cam.height}, {cam.width}) for camera {cam.name!r}, got {raw.shape[:2]}")
        if raw.dtype != np.uint8:
            check_image(raw, name=f"images[{i}]")  # numeric and finite
        checked.append(raw)
    return checked, cams


def _check_visibility(visibility: Any, n_cameras: int, n: int) -> np.ndarray:
    vis = np.asarray(visibility)
    if vis.dtype != bool:
        raise TypeError(f"visibility must be a boolean array, got dtype {vis.dtype}")
    if vis.shape != (n_cameras, n):
        raise ValueError(f"visibility must have shape (n_cameras, n) = ({n_cameras}, {n}), got {vis.shape}")
    return vis


def sample_vertex_colors(V: Any, images: Sequence[Any], cameras: Sequence[Camera], visibility: Any) -> np.ndarray:
    """The colour of every vertex in every image (bilinear sampling at its projection).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    images : sequence of (h, w, 3) uint8 or float
        One RGB image per camera (0..255 scale), colour-corrected to one reference space.
    cameras : sequence of Camera
        The cameras, in the order of ``images``.
    visibility : (n_cameras, n) bool
        ``gamma_i(v_j)`` of Eq. 1, e.g. :func:`toolkit.render.vertex_visibility`.

    Returns
    -------
    (n_cameras, n, 3) float64
        RGB samples (0..255 scale); NaN where the vertex is not visible, lies behind
        the camera or projects outside the image (further than half a pixel beyond the
        outermost pixel centres).
    """
    V = check_vertices(V)
    imgs, cams = _check_cameras_images(images, cameras)
    vis = _check_visibility(visibility, len(cams), len(V))
    out = np.full((len(cams), len(V), 3), np.nan)
    for i, (img, cam) in enumerate(zip(imgs, cams)):
        idx = np.flatnonzero(vis[i])
        if idx.size == 0:
            continue
        P = V[idx]
        uv = cam.project(P)
        with np.errstate(invalid="ignore"):
            ok = (cam.depth(P) > 0) & np.all(np.isfinite(uv), axis=1)
            ok &= cam.in_image(uv)
        out[i, idx[ok]] = sample_image(img, uv[ok])
    return out


def consistency_from_samples(samples: Any, *, min_cameras: int = 2) -> Consistency:
    """Eqs. 1-2 from colour samples.

    Parameters
    ----------
    samples : (n_cameras, n, 3) float
        RGB per camera and vertex (0..255 scale), NaN where the camera does not see
        the vertex (as :func:`sample_vertex_colors` returns).
    min_cameras : int, default 2
        Fewest cameras for which E_I is defined.

    Returns
    -------
    Consistency
    """
    samples = check_array(samples, name="samples", shape=(None, None, 3), finite=False)
    if np.any(np.isinf(samples)):
        raise ValueError("samples must not hold infinite values")
    min_cameras = check_int(min_cameras, name="min_cameras", minimum=1)
    seen = ~np.isnan(samples[..., 0])
    n_vis = seen.sum(axis=0).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        total = np.where(seen[..., None], samples, 0.0).sum(axis=0)
        mean = total / n_vis[:, None]
        dev = np.where(seen[..., None], samples - mean[None], 0.0)
        energy = (dev**2).sum(axis=(0, 2)) / n_vis
    mean[n_vis == 0] = np.nan
    energy[n_vis < min_cameras] = np.nan
    return Consistency(mean=mean, energy=energy, n_visible=n_vis)


def color_consistency(
    V: Any,
    images: Sequence[Any],
    cameras: Sequence[Camera],
    visibility: Any,
    *,
    min_cameras: int = 2,
) -> Consistency:
    """Colour consistency E_I of every vertex (Eqs. 1-2).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m].
    images : sequence of (h, w, 3) uint8 or float
        One colour-corrected RGB image per camera (0..255 scale).
    cameras : sequence of Camera
        In the order of ``images``.
    visibility : (n_cameras, n) bool
        Which cameras see which vertex.
    min_cameras : int, default 2
        Fewest cameras for which E_I is defined (>= 1); fewer give NaN.

    Returns
    -------
    Consistency
        ``mean`` (n, 3), ``energy`` (n,) = E_I [(intensity level)^2, summed over RGB],
        ``n_visible`` (n,).
    """
    check_int(min_cameras, name="min_cameras", minimum=1)
    return consistency_from_samples(sample_vertex_colors(V, images, cameras, visibility), min_cameras=min_cameras)


def inconsistent_vertices(energy: Any, t_lod: float) -> np.ndarray:
    """The T_LOD classification of Sect. 7.1: ``E_I > t_lod``.

    Parameters
    ----------
    energy : (n,) float
        E_I per vertex (NaN = not measurable).
    t_lod : float
        Threshold [(intensity level)^2, summed over RGB], >= 0. Small values flag even
        slight misalignments, large values only the worst.

    Returns
    -------
    (n,) bool
        True where E_I > t_lod; False where E_I is NaN.
    """
    e = check_array(energy, name="energy", shape=(None,), finite=False)
    if np.any(np.isinf(e)):
        raise ValueError("energy must not hold infinite values")
    t = check_array(t_lod, name="t_lod", shape=())
    if t < 0:
        raise ValueError(f"t_lod must be >= 0, got {float(t)}")
    with np.errstate(invalid="ignore"):
        return e > float(t)
