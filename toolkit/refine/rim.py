"""The rim cameras of surface points: where the silhouette outline measures the surface (Sect. 7.2, beyond the paper).

The rim term E_R of the seed energy (:mod:`toolkit.refine.seed_energy`) and the
silhouette classification of :func:`toolkit.refine.refine.refine_surface` both ask, for
every point and camera, whether the camera views the point at a grazing angle near
the outline of the surface's own silhouette: there the image's outline is the image
of the point's own surface, and a displacement along the normal moves the point
across it almost one for one. Signed distances to outlines are
:func:`toolkit.silhouette.signed_distance`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..camera import Camera, check_cameras, check_per_camera
from ..checks import check_array, check_positive, check_vertex_values
from ..silhouette import sample_image

__all__ = ["RimCameras", "rim_cameras"]


class RimCameras(NamedTuple):
    """Result of :func:`rim_cameras`.

    Attributes
    ----------
    rim : (n_cameras, k) bool
        Camera ``i`` is a rim camera of point ``j``.
    distance_px : (n_cameras, k) float64
        Signed distance of the point's projection to camera ``i``'s outline [px]
        (positive outside); ``inf`` where the point does not project into the image.
    target_px : (n_cameras, k) float64
        The signed distance the point should have [px]: its distance to the outline of
        the surface's own silhouette (``model_sdfs``), 0 without it; ``inf`` where it
        does not project into the image.
    """

    rim: np.ndarray
    distance_px: np.ndarray
    target_px: np.ndarray


def rim_cameras(
    P: Any,
    normals: Any,
    cameras: Sequence[Camera],
    sdfs: Sequence[Any],
    occlusion: Any,
    *,
    model_sdfs: Sequence[Any] | None = None,
    rim_cos: float = 0.5,
    rim_max_px: float = 5.0,
) -> RimCameras:
    """The cameras in which surface points lie on the silhouette's rim (term E_R).

    Camera ``i`` is a rim camera of point ``j`` where the camera sees the point
    (``occlusion``), views it at a grazing angle (``|cos(normal, to camera)| <
    rim_cos``), the point projects within ``rim_max_px`` of the outline of the
    surface's own silhouette (``model_sdfs``: it is on the surface's rim in that view,
    not inside the silhouette of another part) and within ``rim_max_px`` of where it
    should be relative to the image's outline. There the image's outline is the image
    of the point's own surface, and the point's offset from it, less its offset from
    the surface's own outline (the target: a point near but not on the contour
    generator lies a little inside the outline), measures the surface's error along
    the normal to about a third of a pixel.

    Parameters
    ----------
    P : (k, 3) float
        Points [m].
    normals : (k, 3) float
        Their unit outward normals.
    cameras : sequence of Camera
    sdfs : sequence of (h, w) float
        Per camera :func:`toolkit.silhouette.signed_distance` of its silhouette [px].
    occlusion : (n_cameras, k) bool
        Which cameras see each point unoccluded.
    model_sdfs : sequence of (h, w) float, optional
        Per camera :func:`toolkit.silhouette.signed_distance` of the silhouette of the surface the points
        lie on [px]; None takes the points as lying exactly on the contour generator
        (target 0).
    rim_cos : float, default 0.5
        In [0, 1].
    rim_max_px : float, default 5.0
        [px], > 0.

    Returns
    -------
    RimCameras
    """
    P = check_array(P, name="P", shape=(None, 3))
    k = len(P)
    Nrm = check_vertex_values(normals, k, name="normals", columns=3)
    cams = list(check_cameras(cameras))
    sd_list = check_per_camera(sdfs, cams, name="sdfs", what="field")
    occ = np.asarray(occlusion)
    if occ.dtype != bool or occ.shape != (len(cams), k):
        raise ValueError(f"occlusion must be a ({len(cams)}, {k}) bool array, got {occ.dtype} {occ.shape}")
    rc = float(check_array(rim_cos, name="rim_cos", shape=()))
    if not 0.0 <= rc <= 1.0:
        raise ValueError(f"rim_cos must lie in [0, 1], got {rim_cos}")
    rmax = check_positive(rim_max_px, name="rim_max_px")
    md_list = None if model_sdfs is None else check_per_camera(model_sdfs, cams, name="model_sdfs", what="field")
    rim = np.zeros((len(cams), k), dtype=bool)
    dist = np.full((len(cams), k), np.inf)
    target = np.full((len(cams), k), np.inf)
    for i, cam in enumerate(cams):
        if k == 0:
            break
        to_c = cam.centre - P
        cos = np.einsum("ij,ij->i", Nrm, to_c) / np.maximum(np.linalg.norm(to_c, axis=1), 1e-12)
        uv = cam.project(P)
        with np.errstate(invalid="ignore"):
            ok = np.all(np.isfinite(uv), axis=1) & (cam.depth(P) > 0)
            ok &= cam.in_image(uv)
        if ok.any():
            dist[i, ok] = sample_image(sd_list[i], uv[ok])
            target[i, ok] = 0.0 if md_list is None else sample_image(md_list[i], uv[ok])
        with np.errstate(invalid="ignore"):
            rim[i] = occ[i] & ok & (np.abs(cos) < rc) & (np.abs(target[i]) < rmax) & (np.abs(dist[i] - target[i]) < rmax)
    return RimCameras(rim=rim, distance_px=dist, target_px=target)
