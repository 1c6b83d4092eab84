"""Ray casting a triangle mesh in calibrated cameras: silhouettes, depth, visibility.

Used by the silhouette energy of the paper's Sect. 6 (model silhouettes for the XOR
energy E_F), by the colour consistency and refinement of Sect. 7 (which cameras see a
vertex) and by the studio simulator (:mod:`toolkit.scene`).

Silhouettes sample pixel centres (pixel ``(u, v)`` is lit iff the mesh covers the
centre of that pixel; pixel (0, 0) is the centre of the top-left pixel, as in
``docs/FORMATS.md``). The undistorted ray of every pixel
(:meth:`toolkit.camera.Camera.rays`) is cast through Open3D's ``RaycastingScene``
(built by :func:`raycasting_scene`, the one place that builds one), so lens
distortion is respected exactly, curved edges included. The fast path for the fitting
energy, rasterizing with straight edges in the distorted image, is
:mod:`toolkit.render.raster`.

Mesh data form: ``V`` ``(n, 3)`` float [m] in the world frame, ``F`` ``(m, 3)`` int.
Winding does not matter for silhouettes and depth; it matters for the optional
normal test in :func:`vertex_visibility` through the normals you pass. Open3D works in
float32: coordinates are exact to about 1e-7 of their magnitude.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from ..camera import Camera, check_camera, check_cameras
from ..checks import check_mesh, check_nonnegative, check_positive, check_vertex_values
from .raster import _band_kernel, _fill_depth, _raster_band, rasterize_silhouettes

__all__ = [
    "SilhouetteRenderer",
    "raycasting_scene",
    "render_silhouette",
    "render_depth",
    "vertex_visibility",
    "projected_box",
]


def raycasting_scene(V: Any, F: Any) -> Any:
    """An Open3D ``RaycastingScene`` holding one triangle mesh.

    Parameters
    ----------
    V : (n, 3) float
        Vertices [m]; cast to float32 (Open3D's precision).
    F : (m, 3) int
        Triangles; an empty ``F`` gives an empty scene (every ray misses).

    Returns
    -------
    open3d.t.geometry.RaycastingScene
        For ``cast_rays``, ``test_occlusions``, ``compute_distance``, ``compute_occupancy``.
    """
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    if len(F):
        scene.add_triangles(
            o3d.core.Tensor(np.ascontiguousarray(V, dtype=np.float32)),
            o3d.core.Tensor(np.ascontiguousarray(F, dtype=np.uint32)),
        )
    return scene


def _pixel_rays(camera: Camera, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Rays of the pixels in ``box`` ``(u0, u1, v0, v1)``: ``(hb, wb, 6)`` float32 origin
    and unit direction (:meth:`Camera.rays`), and ``(hb, wb)`` float32 cosines to the
    optical axis (z-depth = ray distance * cosine)."""
    u0, u1, v0, v1 = box
    u, v = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
    o, d = camera.rays(np.stack([u.ravel(), v.ravel()], axis=1))
    rays = np.empty((v1 - v0, u1 - u0, 6), dtype=np.float32)
    rays[..., :3] = camera.centre
    rays[..., 3:] = d.reshape(v1 - v0, u1 - u0, 3)
    cos = (d @ camera.forward).astype(np.float32).reshape(v1 - v0, u1 - u0)
    return rays, cos


def projected_box(V: np.ndarray, camera: Camera, margin_px: float) -> tuple[int, int, int, int] | None:
    """Pixel box ``(u0, u1, v0, v1)`` (half-open) holding the projected mesh, or None.

    ``V`` ``(n, 3)`` float [m]; the box is widened by ``margin_px`` [px] and clipped to
    the image. None means no crop is safe (a vertex at or behind the camera plane): cast every
    pixel. An empty box ``u0 == u1`` means the mesh misses the image.
    """
    if len(V) == 0:
        return (0, 0, 0, 0)
    if np.any(V @ camera.R[2] + camera.t[2] <= 0):
        return None
    uv = camera.project(V)
    if not np.all(np.isfinite(uv)):
        return None
    lo = np.floor(uv.min(axis=0) - margin_px)
    hi = np.ceil(uv.max(axis=0) + margin_px) + 1
    u0, v0 = (int(np.clip(x, 0, s)) for x, s in zip(lo, camera.size))
    u1, v1 = (int(np.clip(x, 0, s)) for x, s in zip(hi, camera.size))
    if u1 <= u0 or v1 <= v0:
        return (0, 0, 0, 0)
    return (u0, u1, v0, v1)


class SilhouetteRenderer:
    """Ray-cast silhouettes (and depth) of meshes in a fixed set of cameras.

    Holds each camera's pixel rays (origin and unit direction, float32, distortion
    undone), computed once; :meth:`render` builds one Open3D scene per mesh and casts,
    for all cameras in one call, only the rays inside the box of the projected vertices
    (plus ``margin_px``), or with ``band_px`` only those near the outline.

    Parameters
    ----------
    cameras : sequence of Camera
        The cameras, in the order of the returned lists.
    crop : bool, default True
        Cast only the pixels within ``margin_px`` of the projected vertices' bounding
        box. This assumes the projected outline stays within ``margin_px`` of that box,
        true unless triangles are large and the distortion strong; with a vertex at or
        behind the camera plane every pixel is cast anyway.
    margin_px : float, default 2.0
        Margin of the crop [px], >= 0.
    precompute : bool, default True
        Undistort every pixel's ray once here. False computes only the rays needed,
        at each call: for one-shot renders.
    band_px : float or None, default None
        If set, rasterize first (:func:`rasterize_silhouette`). Silhouettes: cast rays
        only at pixels within ``band_px`` of the rasterized outline; pixels farther
        inside are taken as hits, farther outside as misses (about 10x fewer rays).
        Depth: cast only the rasterized silhouette and the pixels within ``band_px``
        outside it; pixels farther outside are misses (inf). Exact when straight and
        curved (distorted) triangle edges differ by less than ``band_px`` (always, for
        body meshes: they differ by hundredths of a pixel); cameras with a vertex at
        or behind their plane fall back to the full cast. Must be > 0.

    Notes
    -----
    Memory: 28 bytes per pixel per camera (about 28 MB for a 1004x1004 camera). Set-up
    undistorts every pixel (``cv2.undistortPoints`` to convergence): about 1 s per
    1004x1004 camera with distortion on a loaded 2-core machine, so build one renderer
    per camera set and resolution and keep it.
    """

    def __init__(
        self,
        cameras: Sequence[Camera],
        *,
        crop: bool = True,
        margin_px: float = 2.0,
        precompute: bool = True,
        band_px: float | None = None,
    ) -> None:
        self._cameras = check_cameras(cameras, allow_empty=True)
        self._crop = bool(crop)
        self._margin = check_nonnegative(margin_px, name="margin_px")
        self._band = None if band_px is None else check_positive(band_px, name="band_px")
        self._rays: list[np.ndarray] | None = None
        self._cos: list[np.ndarray] | None = None
        if precompute:
            self._rays, self._cos = [], []
            for cam in self._cameras:
                rays, cos = _pixel_rays(cam, (0, cam.width, 0, cam.height))
                rays.setflags(write=False)
                cos.setflags(write=False)
                self._rays.append(rays)
                self._cos.append(cos)

    @property
    def cameras(self) -> tuple[Camera, ...]:
        return self._cameras

    def __len__(self) -> int:
        return len(self._cameras)

    def _box_rays(self, k: int, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray]:
        u0, u1, v0, v1 = box
        if self._rays is None or self._cos is None:
            return _pixel_rays(self._cameras[k], box)
        return self._rays[k][v0:v1, u0:u1], self._cos[k][v0:v1, u0:u1]

    def _index_rays(self, k: int, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rays ``(len(idx), 6)`` float32 of the pixels with row-major indices ``idx``,
        and their cosines ``(len(idx),)`` float32 to the optical axis."""
        cam = self._cameras[k]
        if self._rays is not None and self._cos is not None:
            return self._rays[k].reshape(-1, 6)[idx], self._cos[k].reshape(-1)[idx]
        v, u = np.divmod(idx, cam.width)
        o, d = cam.rays(np.stack([u, v], axis=1).astype(np.float64))
        return np.hstack([o, d]).astype(np.float32), (d @ cam.forward).astype(np.float32)

    def _band_plan(self, V: np.ndarray, F: np.ndarray, k: int, out: np.ndarray, band_px: float) -> np.ndarray:
        """Fill ``out`` with the raster's sure hits; return the pixel indices to cast (for
        a depth map, ``out`` float: every pixel of the raster and its band is cast)."""
        cam = self._cameras[k]
        box = projected_box(V, cam, self._margin + int(np.ceil(band_px)) + 1) or (0, cam.width, 0, cam.height)
        u0, u1, v0, v1 = box
        if u1 <= u0 or v1 <= v0:
            return np.zeros(0, dtype=np.int64)
        roi, near = _raster_band(V, F, cam, band_px, box)
        if out.dtype == bool:
            # the image border is no boundary: erosion pads with 1s (as the growth with 0s)
            sure = cv2.erode(roi, _band_kernel(band_px), borderType=cv2.BORDER_CONSTANT, borderValue=1)
            out[v0:v1, u0:u1] = sure.view(bool)
            vb, ub = np.nonzero(near != sure)
        else:
            vb, ub = np.nonzero(near)
        return (vb + v0) * cam.width + (ub + u0)

    def _cast(self, V: Any, F: Any, *, depth: bool) -> list[np.ndarray]:
        V, F = check_mesh(V, F, allow_empty=True)
        out = [
            np.full((c.height, c.width), np.inf) if depth else np.zeros((c.height, c.width), dtype=bool)
            for c in self._cameras
        ]
        if len(F) == 0:
            return out
        # per camera: ("box", box, cos) or ("idx", flat pixel indices); rays in `chunks`
        plans: list[tuple] = []
        chunks: list[np.ndarray] = []
        for k, cam in enumerate(self._cameras):
            if self._band is not None and np.all(V @ cam.R[2] + cam.t[2] > 0):
                idx = self._band_plan(V, F, k, out[k], self._band)
                r, cos = self._index_rays(k, idx)
                plans.append(("idx", idx, cos))
                chunks.append(r)
                continue
            box = projected_box(V, cam, self._margin) if self._crop else None
            u0, u1, v0, v1 = (0, cam.width, 0, cam.height) if box is None else box
            if u1 <= u0 or v1 <= v0:
                plans.append(("none",))
                continue
            r, cos = self._box_rays(k, (u0, u1, v0, v1))
            plans.append(("box", (u0, u1, v0, v1), cos))
            chunks.append(r.reshape(-1, 6))
        total = sum(len(c) for c in chunks)
        if total == 0:
            return out
        # one cast for all cameras: one scene build, one parallel job
        rays = np.concatenate(chunks) if len(chunks) > 1 else np.ascontiguousarray(chunks[0])
        scene = raycasting_scene(V, F)
        T = _tensor(rays)
        hits = scene.cast_rays(T)["t_hit"].numpy() if depth else scene.test_occlusions(T).numpy()
        at = 0
        for img, plan in zip(out, plans):
            if plan[0] == "box":
                (u0, u1, v0, v1), cos = plan[1], plan[2]
                n = (u1 - u0) * (v1 - v0)
                block = hits[at : at + n].reshape(v1 - v0, u1 - u0)
                img[v0:v1, u0:u1] = block * cos if depth else block
                at += n
            elif plan[0] == "idx":
                n = len(plan[1])
                img.reshape(-1)[plan[1]] = hits[at : at + n] * plan[2] if depth else hits[at : at + n]
                at += n
        return out

    def render(self, V: Any, F: Any) -> list[np.ndarray]:
        """Silhouettes of the mesh in every camera.

        Parameters
        ----------
        V : (n, 3) float
            Vertices in the world [m].
        F : (m, 3) int
            Triangles.

        Returns
        -------
        list of (h, w) bool
            One mask per camera, True where the pixel centre's ray hits the mesh.
        """
        return self._cast(V, F, depth=False)

    def render_depth(self, V: Any, F: Any) -> list[np.ndarray]:
        """Depth maps of the mesh in every camera; see :func:`render_depth` (and ``band_px``)."""
        return self._cast(V, F, depth=True)

    def rasterize_depth(self, V: Any, F: Any) -> list[np.ndarray]:
        """Depth maps in every camera by the fast path: a z-buffer.

        The triangles are filled with straight edges in the distorted image, lighting the
        pixel centres :func:`rasterize_silhouette` lights, and each lit pixel gets the
        z-depth where its own ray (distortion undone, as :meth:`render_depth`'s) meets
        the triangle's plane; the nearest triangle wins. It differs from
        :meth:`render_depth` only at pixels where straight and curved edges disagree
        (for body meshes a pixel or two in a 1004 x 1004 image) and by float rounding
        (about 1e-6 of the depth); several times faster. Cameras with a vertex at or
        behind their plane are ray cast.

        Returns
        -------
        list of (h, w) float64
            z-depth [m]; ``inf`` where no triangle covers the pixel centre.
        """
        V, F = check_mesh(V, F, allow_empty=True)
        out = [np.full((c.height, c.width), np.inf) for c in self._cameras]
        if len(F) == 0:
            return out
        cast = []  # cameras with a vertex at or behind their plane
        for k, cam in enumerate(self._cameras):
            box = projected_box(V, cam, self._margin)
            if box is None:
                cast.append(k)
                continue
            u0, u1, v0, v1 = box
            if u1 <= u0 or v1 <= v0:
                continue
            rays, cos = self._box_rays(k, box)
            D = np.full((v1 - v0, u1 - u0), np.inf, dtype=np.float32)
            _fill_depth(cam.project(V), V @ cam.R[2] + cam.t[2], F, V, cam.centre, rays, cos, u0, v0, D)
            out[k][v0:v1, u0:u1] = D
        if cast:  # rare (a camera inside the mesh's extent): ray cast those cameras
            ray_cast = self._cast(V, F, depth=True)
            for k in cast:
                out[k] = ray_cast[k]
        return out

    def rasterize(self, V: Any, F: Any, *, cull_back_faces: bool = False) -> list[np.ndarray]:
        """Silhouettes in every camera by the fast path, :func:`rasterize_silhouettes`."""
        return rasterize_silhouettes(V, F, self._cameras, cull_back_faces=cull_back_faces)


def render_silhouette(V: Any, F: Any, camera: Camera, *, crop: bool = True, margin_px: float = 2.0) -> np.ndarray:
    """Ray-cast silhouette of a mesh in one camera, distortion respected.

    Parameters
    ----------
    V : (n, 3) float
        Vertices in the world [m].
    F : (m, 3) int
        Triangles.
    camera : Camera
    crop, margin_px
        See :class:`SilhouetteRenderer`.

    Returns
    -------
    (h, w) bool
        True where the ray through the pixel centre hits the mesh.
    """
    cam = check_camera(camera)
    return SilhouetteRenderer([cam], crop=crop, margin_px=margin_px, precompute=False).render(V, F)[0]


def render_depth(V: Any, F: Any, camera: Camera, *, crop: bool = True, margin_px: float = 2.0) -> np.ndarray:
    """Ray-cast depth map of a mesh in one camera, distortion respected.

    Depth is the **z-depth in the camera frame** [m] of the first surface point hit by
    the ray through the pixel centre (the z of ``X_cam = R X + t``, as OpenCV depth
    maps and :meth:`Camera.depth`), not the distance along the ray.

    Parameters
    ----------
    V, F, camera, crop, margin_px
        As :func:`render_silhouette`.

    Returns
    -------
    (h, w) float64
        z-depth [m]; ``inf`` where the ray hits nothing.
    """
    cam = check_camera(camera)
    return SilhouetteRenderer([cam], crop=crop, margin_px=margin_px, precompute=False).render_depth(V, F)[0]


def vertex_visibility(
    V: Any,
    F: Any,
    cameras: Sequence[Camera],
    *,
    normals: Any = None,
    rel_tol: float = 1e-3,
) -> np.ndarray:
    """Which cameras see each vertex.

    A vertex is visible in a camera when it is in front of the camera (z > 0), projects
    inside the image (``-0.5 <= u <= w - 0.5`` and likewise v, distortion included) and
    is not occluded: the ray from the camera centre towards the vertex hits the mesh
    no nearer than ``(1 - rel_tol)`` times the vertex's distance. With ``normals``, the
    vertex must also face the camera: ``n . (c - v) > 0``.

    Parameters
    ----------
    V : (n, 3) float
        Vertices in the world [m].
    F : (m, 3) int
        Triangles (the occluders; with none, only the camera tests apply).
    cameras : sequence of Camera
    normals : (n, 3) float, optional
        Outward vertex normals (e.g. :func:`toolkit.mesh.per_vertex_normals`); None
        skips the facing test.
    rel_tol : float, default 1e-3
        Occlusion tolerance as a fraction of the camera-vertex distance, >= 0.
        It absorbs float32 ray casting and hits on the vertex's own triangles.

    Returns
    -------
    (n_cameras, n) bool
    """
    V, F = check_mesh(V, F, allow_empty=True)
    cams = check_cameras(cameras, allow_empty=True)
    tol = check_nonnegative(rel_tol, name="rel_tol")
    N = None if normals is None else check_vertex_values(normals, len(V), name="normals", columns=3)
    vis = np.zeros((len(cams), len(V)), dtype=bool)
    if len(V) == 0 or not cams:
        return vis
    chunks, where = [], []
    for i, cam in enumerate(cams):
        ok = (V @ cam.R[2] + cam.t[2] > 0) & cam.in_image(cam.project(V))
        to_v = V - cam.centre
        if N is not None:
            ok &= np.einsum("ij,ij->i", N, -to_v) > 0
        vis[i] = ok
        idx = np.flatnonzero(ok)
        if len(F) and idx.size:
            # direction = the full camera-to-vertex vector, so the vertex is at t = 1
            # and one occlusion test with tfar = 1 - rel_tol serves every ray
            r = np.empty((idx.size, 6), dtype=np.float32)
            r[:, :3] = cam.centre
            r[:, 3:] = to_v[idx]
            chunks.append(r)
            where.append((i, idx))
    if chunks:
        T = _tensor(np.concatenate(chunks))
        blocked = raycasting_scene(V, F).test_occlusions(T, tnear=0.0, tfar=1.0 - min(tol, 1.0)).numpy()
        at = 0
        for i, idx in where:
            vis[i, idx] = ~blocked[at : at + idx.size]
            at += idx.size
    return vis


def _tensor(rays: np.ndarray) -> Any:
    import open3d as o3d

    return o3d.core.Tensor.from_numpy(rays)
