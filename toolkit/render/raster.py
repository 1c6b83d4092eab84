"""Rasterized silhouettes and depth: the fast path of the silhouette-XOR energy (Sect. 6)
and of the free-viewpoint renderer's input depth maps.

Vertices are projected with distortion (:meth:`toolkit.camera.Camera.project`) and
every triangle is filled with straight edges in the distorted image, sampling pixel
centres as the ray caster (:mod:`toolkit.render.raycast`) does: pixel ``(u, v)`` is lit
iff its centre lies inside or on the edge of a projected triangle; pixel (0, 0) is the
centre of the top-left pixel. Exact for triangles small against the distortion's
curvature (the body meshes), where it agrees with ray casting to well under a pixel
along the outline. The depth z-buffer (``_fill_depth``, behind
:meth:`toolkit.render.SilhouetteRenderer.rasterize_depth`) lights the same pixels and
gives each the depth where its own undistorted ray meets the triangle's plane.

Mesh data form: ``V`` ``(n, 3)`` float [m] in the world frame, ``F`` ``(m, 3)`` int,
counter-clockwise seen from outside (which matters only for back-face culling).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numba
import numpy as np

from ..camera import Camera, check_camera, check_cameras
from ..checks import check_mesh

__all__ = ["rasterize_silhouette", "rasterize_silhouettes"]


def _fill_triangles_loop(uv: np.ndarray, z: np.ndarray, F: np.ndarray, mask: np.ndarray, front_only: bool) -> None:
    """Set ``mask[v, u] = 1`` at the pixel centres inside the projected triangles.

    Compiled by numba (below, :data:`_fill_triangles`); the plain Python function is
    kept for the tests, which run it on small cases worked by hand.
    """
    # Hand-written because OpenCV's fillPoly fills many polygons with the even-odd
    # rule (overlapping triangles of a folded body cancel out) and rounds edges
    # outwards by half a pixel; fillConvexPoly per triangle costs a Python call
    # each. This samples pixel centres exactly as the ray caster does: a centre
    # is lit iff it lies inside or on the edge of a projected triangle.
    h, w = mask.shape
    for k in range(F.shape[0]):
        a, b, c = F[k, 0], F[k, 1], F[k, 2]
        if not (z[a] > 0.0 and z[b] > 0.0 and z[c] > 0.0):
            continue  # at or behind the camera plane: its projection is meaningless
        x0, y0 = uv[a, 0], uv[a, 1]
        x1, y1 = uv[b, 0], uv[b, 1]
        x2, y2 = uv[c, 0], uv[c, 1]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if not np.isfinite(area) or area == 0.0:
            continue
        if front_only and area > 0.0:
            # counter-clockwise seen from outside shows as area < 0 in the image
            # (v grows downwards) when the outside faces the camera
            continue
        s = 1.0 if area > 0 else -1.0
        xmin, xmax, ymin, ymax = _pixel_bounds(x0, y0, x1, y1, x2, y2, w, h)
        if xmin > xmax or ymin > ymax:
            continue
        for yi in range(int(ymin), int(ymax) + 1):
            lo, hi = _row_span(x0, y0, x1, y1, x2, y2, s, float(yi), xmin, xmax)
            for xi in range(int(lo), int(hi) + 1):
                mask[yi, xi] = 1


def _pixel_bounds_loop(x0: float, y0: float, x1: float, y1: float, x2: float, y2: float, w: int, h: int
                       ) -> tuple[float, float, float, float]:
    """The pixel centres ``xmin..xmax, ymin..ymax`` of a ``w x h`` image in the bounding
    box of a triangle [px] (empty if ``xmin > xmax`` or ``ymin > ymax``)."""
    xmin = max(np.ceil(min(x0, min(x1, x2))), 0.0)
    xmax = min(np.floor(max(x0, max(x1, x2))), w - 1.0)
    ymin = max(np.ceil(min(y0, min(y1, y2))), 0.0)
    ymax = min(np.floor(max(y0, max(y1, y2))), h - 1.0)
    return xmin, xmax, ymin, ymax


def _row_span_loop(x0: float, y0: float, x1: float, y1: float, x2: float, y2: float, s: float, y: float,
                   xmin: float, xmax: float) -> tuple[float, float]:
    """The lit pixel centres ``lo..hi`` (empty if ``lo > hi``) of row ``y`` within
    ``xmin..xmax`` of the triangle with corners ``(x0, y0), (x1, y1), (x2, y2)`` [px] and
    orientation ``s`` (the sign of its area)."""
    # each edge function is linear in x: find the lit span of this row
    lo = xmin
    hi = xmax
    empty = False
    for e in range(3):
        if e == 0:
            ax, ay, bx, by = x0, y0, x1, y1
        elif e == 1:
            ax, ay, bx, by = x1, y1, x2, y2
        else:
            ax, ay, bx, by = x2, y2, x0, y0
        # s * ((bx - ax) * (y - ay) - (by - ay) * (x - ax)) >= 0
        coef = -s * (by - ay)
        const = s * ((bx - ax) * (y - ay) + (by - ay) * ax)
        if coef > 0:
            lo = max(lo, np.ceil(-const / coef - 1e-9))
        elif coef < 0:
            hi = min(hi, np.floor(-const / coef + 1e-9))
        elif const < 0:
            empty = True
    return (1.0, 0.0) if empty else (lo, hi)


def _fill_depth_loop(uv: np.ndarray, z: np.ndarray, F: np.ndarray, V: np.ndarray, centre: np.ndarray,
                     rays: np.ndarray, cos: np.ndarray, u0: int, v0: int, depth: np.ndarray) -> None:
    """Z-buffer: at every pixel centre of the box ``depth`` ``(hb, wb)`` (whose top-left
    pixel is ``(u0, v0)``) inside a projected triangle, the z-depth where the pixel's
    ray ``rays`` ``(hb, wb, 6)`` (origin, unit direction) meets the triangle's plane,
    ``cos`` ``(hb, wb)`` the ray's cosine to the optical axis; the nearest is kept.

    The pixels are those :func:`_fill_triangles_loop` lights; the depth is exact along
    the true (undistorted) ray, as a ray caster's.
    """
    hb, wb = depth.shape
    for k in range(F.shape[0]):
        a, b, c = F[k, 0], F[k, 1], F[k, 2]
        if not (z[a] > 0.0 and z[b] > 0.0 and z[c] > 0.0):
            continue
        x0, y0 = uv[a, 0] - u0, uv[a, 1] - v0
        x1, y1 = uv[b, 0] - u0, uv[b, 1] - v0
        x2, y2 = uv[c, 0] - u0, uv[c, 1] - v0
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if not np.isfinite(area) or area == 0.0:
            continue
        s = 1.0 if area > 0 else -1.0
        xmin, xmax, ymin, ymax = _pixel_bounds(x0, y0, x1, y1, x2, y2, wb, hb)
        if xmin > xmax or ymin > ymax:
            continue
        # the plane n . (X - A) = 0; a ray C + t d meets it at t = n . (A - C) / n . d
        e1x, e1y, e1z = V[b, 0] - V[a, 0], V[b, 1] - V[a, 1], V[b, 2] - V[a, 2]
        e2x, e2y, e2z = V[c, 0] - V[a, 0], V[c, 1] - V[a, 1], V[c, 2] - V[a, 2]
        nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        num = nx * (V[a, 0] - centre[0]) + ny * (V[a, 1] - centre[1]) + nz * (V[a, 2] - centre[2])
        for yi in range(int(ymin), int(ymax) + 1):
            lo, hi = _row_span(x0, y0, x1, y1, x2, y2, s, float(yi), xmin, xmax)
            for xi in range(int(lo), int(hi) + 1):
                den = nx * rays[yi, xi, 3] + ny * rays[yi, xi, 4] + nz * rays[yi, xi, 5]
                if den == 0.0:
                    continue
                d = np.float32(num / den) * cos[yi, xi]
                if d > 0.0 and d < depth[yi, xi]:
                    depth[yi, xi] = d


#: The compiled kernels (numba is a core dependency).
#: The two helpers are inlined into the kernels at numba's IR level (a call per row
#: costs the silhouette fill, the fitting's hot path, about 12 %).
_pixel_bounds = numba.njit(cache=True, nogil=True, inline="always")(_pixel_bounds_loop)
_row_span = numba.njit(cache=True, nogil=True, inline="always")(_row_span_loop)
_fill_triangles = numba.njit(cache=True, nogil=True)(_fill_triangles_loop)
_fill_depth = numba.njit(cache=True, nogil=True)(_fill_depth_loop)


def rasterize_silhouette(V: Any, F: Any, camera: Camera, *, cull_back_faces: bool = False,
                         out: np.ndarray | None = None) -> np.ndarray:
    """Fast silhouette by projecting the vertices and filling the triangles.

    The fast path for the fitting energy. Vertices are projected with distortion
    (:meth:`Camera.project`) and every triangle is filled with **straight edges in the
    distorted image**, which is exact for small triangles and agrees with
    :func:`render_silhouette` along the outline to a small fraction of a pixel for body
    meshes. Pixel centres are sampled as in the ray caster. Triangles with a corner at
    or behind the camera plane are skipped (the fitting keeps the body in front of
    every camera). Winding does not matter unless ``cull_back_faces``.

    Parameters
    ----------
    V : (n, 3) float
        Vertices in the world [m].
    F : (m, 3) int
        Triangles.
    camera : Camera
    cull_back_faces : bool, default False
        Fill only the triangles whose outside faces the camera, about half the work.
        Gives the same silhouette only for **closed** meshes (each component) with the
        toolkit's winding, counter-clockwise seen from outside: the first surface a
        pixel's ray meets is then always a front face.
    out : (h, w) bool, optional
        Filled in place and returned: pixels already set stay set, so the result is
        ``out | silhouette`` without another image pass (the fitting ORs the moving
        segments into the silhouette of the fixed rest this way). C-contiguous, the
        camera's size.

    Returns
    -------
    (h, w) bool
        True where a pixel centre lies in a projected triangle (edges included).

    Notes
    -----
    The fill loop is compiled with numba (compiled once and cached on disk).
    """
    V, F = check_mesh(V, F, allow_empty=True)
    cam = check_camera(camera)
    return _rasterize(V, F, cam, bool(cull_back_faces), None if out is None else _check_out(out, cam, name="out"))


def rasterize_silhouettes(V: Any, F: Any, cameras: Sequence[Camera], *, cull_back_faces: bool = False,
                          out: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
    """:func:`rasterize_silhouette` of one mesh in several cameras, the input checked once.

    The fitting energy's per-evaluation call (:meth:`toolkit.fit.energy.SilhouetteEnergy.render`):
    the same silhouettes as one :func:`rasterize_silhouette` per camera, without
    checking the mesh again for every camera.

    Parameters
    ----------
    V : (n, 3) float
        Vertices in the world [m].
    F : (m, 3) int
        Triangles.
    cameras : sequence of Camera
    cull_back_faces : bool, default False
        As :func:`rasterize_silhouette`.
    out : sequence of (h_i, w_i) bool, optional
        One image per camera, filled in place and returned (as ``out`` of
        :func:`rasterize_silhouette`).

    Returns
    -------
    list of (h_i, w_i) bool
        One silhouette per camera, in the order of ``cameras``.
    """
    V, F = check_mesh(V, F, allow_empty=True)
    cams = check_cameras(cameras)
    if out is not None and len(out) != len(cams):
        raise ValueError(f"out must hold one image per camera ({len(cams)}), got {len(out)}")
    outs = [None] * len(cams) if out is None else [_check_out(o, c, name=f"out[{i}]") for i, (o, c) in
                                                   enumerate(zip(out, cams))]
    cull = bool(cull_back_faces)
    return [_rasterize(V, F, c, cull, o) for c, o in zip(cams, outs)]


def _check_out(out: Any, cam: Camera, *, name: str) -> np.ndarray:
    """``out`` of the rasterizers: a writeable C-contiguous bool image of the camera's size."""
    if not isinstance(out, np.ndarray) or out.dtype != bool or out.shape != (cam.height, cam.width) \
            or not out.flags.c_contiguous or not out.flags.writeable:
        raise ValueError(f"{name} must be a writeable C-contiguous ({cam.height}, {cam.width}) bool array, got "
                         f"{getattr(out, 'dtype', type(out).__name__)} {getattr(out, 'shape', '')}")
    return out


def _rasterize(V: np.ndarray, F: np.ndarray, cam: Camera, cull: bool, out: np.ndarray | None = None) -> np.ndarray:
    """:func:`rasterize_silhouette` on checked input (``out``: a checked bool image)."""
    mask = np.zeros((cam.height, cam.width), dtype=np.uint8) if out is None else out.view(np.uint8)
    if len(F) == 0:
        return mask.view(bool)
    uv, z = cam._project_checked(V)  # V checked by the caller (check_mesh)
    _fill_triangles(uv, z, F, mask, cull)
    return mask.view(bool)


def _band_kernel(band_px: float) -> np.ndarray:
    """The disc of radius ``ceil(band_px)`` [px] that grows or shrinks a raster by its band."""
    r = int(np.ceil(band_px))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def _raster_band(V: np.ndarray, F: np.ndarray, cam: Camera, band_px: float, box: tuple[int, int, int, int]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The rasterized silhouette (checked input) inside ``box`` ``(u0, u1, v0, v1)`` and
    that raster grown by ``band_px`` [px]: both ``(v1 - v0, u1 - u0)`` uint8 (0/1). The
    grown raster holds every pixel whose centre ray may hit the mesh where straight and
    curved triangle edges differ by less than ``band_px``; the box's border is no
    boundary (the growth pads with 0s)."""
    u0, u1, v0, v1 = box
    roi = np.ascontiguousarray(_rasterize(V, F, cam, False).view(np.uint8)[v0:v1, u0:u1])
    near = cv2.dilate(roi, _band_kernel(band_px), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return roi, near
