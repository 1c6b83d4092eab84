"""The per-camera maps a free-viewpoint render samples (steps 3 and 5 of :mod:`toolkit.freeview`).

For every input camera, :class:`~toolkit.freeview.texturer.ViewTexturer` keeps, in the box
of the projected mesh, an :class:`_InputView`: the colour-corrected image, the mesh's depth
map, the distance [px] to the nearest rim or depth discontinuity (:func:`_edge_distance`,
the ramp against ghosting) and, with silhouettes, the signed distance outside the observed
silhouette (:func:`_signed_distance`, the visual-hull test) and the residual silhouette the
mesh does not explain.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from ..camera import Camera

#: A relative depth jump between 4-neighbours of an input camera's depth map above which
#: the pixel is a depth discontinuity (an arm in front of the torso).
_DISCONTINUITY_REL = 0.03


class _InputView(NamedTuple):
    camera: Camera
    offset: np.ndarray  # (2,) float: (u0, v0) of the crop in the camera's image [px]
    image: np.ndarray  # (hb, wb, 3) float32, reference colours, the crop
    depth: np.ndarray  # (hb, wb) float32 z-depth [m], inf off the mesh
    edge_px: np.ndarray  # (hb, wb) float32 distance to the nearest rim or discontinuity [px]
    mask: np.ndarray | None  # (hb, wb) bool observed silhouette
    outside_px: np.ndarray | None  # (hb, wb) float32 distance [px] outside the silhouette (0 inside)
    residual: np.ndarray | None  # (hb, wb) uint8 silhouette farther than hull_residual_px from the mesh's coverage




def _edge_distance(depth: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """Distance [px] of every pixel from the nearest silhouette edge or depth jump."""
    hit = np.isfinite(depth)
    z = np.where(hit, depth, 0.0)
    edge = np.zeros(depth.shape, dtype=bool)
    for axis in (0, 1):
        a = [slice(None)] * 2
        b = [slice(None)] * 2
        a[axis] = slice(1, None)
        b[axis] = slice(None, -1)
        ha, hb = hit[tuple(a)], hit[tuple(b)]
        za, zb = z[tuple(a)], z[tuple(b)]
        with np.errstate(invalid="ignore"):
            jump = (ha != hb) | (ha & hb & (np.abs(za - zb) > _DISCONTINUITY_REL * np.minimum(za, zb)))
        edge[tuple(a)] |= jump
        edge[tuple(b)] |= jump
    if mask is not None:
        m = mask.astype(np.uint8)
        edge |= cv2.morphologyEx(m, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)).astype(bool)
    if not edge.any():
        return np.full(depth.shape, np.inf, dtype=np.float32)
    return cv2.distanceTransform((~edge).astype(np.uint8), cv2.DIST_L2, 3).astype(np.float32)


def _signed_distance(mask: np.ndarray) -> np.ndarray:
    """Signed distance [px] from a mask's outline, positive outside, about 0 half-way
    between a person pixel and a background pixel (for bilinear sampling)."""
    m = np.ascontiguousarray(mask, dtype=np.uint8)
    d_out = cv2.distanceTransform(1 - m, cv2.DIST_L2, 3)
    d_in = cv2.distanceTransform(m, cv2.DIST_L2, 3)
    return np.where(m > 0, 0.5 - d_in, d_out - 0.5).astype(np.float32)
