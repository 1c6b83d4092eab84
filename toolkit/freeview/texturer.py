"""View-dependent projective texturing of one frame's mesh in any camera (:mod:`toolkit.freeview`).

:class:`ViewTexturer` holds a frame's set-up and renders any number of views;
:class:`ViewRays` keeps a view's pixel rays across frames; :func:`render_free_view` is the
one-shot function. The method is described in :mod:`toolkit.freeview`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np

from ..camera import Camera, check_cameras, check_camera
from ..checks import check_image, check_image_mask, check_int, check_mesh, check_nonnegative
from ..mesh import face_normals
from ..render import SilhouetteRenderer, projected_box, raycasting_scene
from ..render.raster import _raster_band
from .floating import _floating_textures
from .input_views import _InputView, _edge_distance, _signed_distance
from .kernels import _blend_kernel, _camera_rows, _crop_rows, _hull_grow_kernel, _hull_trim_kernel, _outside, _project, _texture_kernel

__all__ = ["FreeViewRender", "ViewRays", "ViewTexturer", "render_free_view", "default_threads"]

#: Step [m] of the search along a view ray for the visual hull behind the mesh.
_HULL_STEP_M = 0.004

#: A view casts rays only at the pixels of the rasterized mesh and this band [px] around
#: it: the pixels whose centre ray may hit it.
_RASTER_BAND_PX = 2.0


class FreeViewRender(NamedTuple):
    """One rendered view.

    Attributes
    ----------
    rgb : (h, w, 3) float32
        Colour in the rig's reference colour space, 0..255; 0 where alpha is 0.
    alpha : (h, w) float32
        Coverage in [0, 1]: the fraction of the pixel's sample rays that hit the surface.
    cameras_used : (h, w) uint8
        Number of input cameras blended at the pixel (at least 1 where the outline grew
        into the visual hull, whose samples do not count theirs). 0 where no input camera sees the
        surface point: those pixels are filled from the rendered pixels around them
        (``cv2.inpaint``, Telea's method).
    """

    rgb: np.ndarray
    alpha: np.ndarray
    cameras_used: np.ndarray


class ViewRays:
    """The undistorted unit rays of every pixel of one camera, computed once.

    Undistorting a 1004 x 1004 image's pixels (``cv2.undistortPoints`` to convergence)
    costs more than texturing a view: keep one ``ViewRays`` per output camera across
    frames and pass it to :meth:`ViewTexturer.render`.

    Parameters
    ----------
    camera : Camera

    Notes
    -----
    Memory: 12 bytes per pixel (12 MB at 1004 x 1004 px), allocated at the first use.
    """

    def __init__(self, camera: Camera) -> None:
        self.camera = check_camera(camera)
        self._dirs: np.ndarray | None = None

    def box(self, box: tuple[int, int, int, int]) -> np.ndarray:
        """Directions ``(hb * wb, 3)`` float32 of the pixels of ``box`` ``(u0, u1, v0, v1)``, row-major."""
        u0, u1, v0, v1 = box
        return self._directions()[v0:v1, u0:u1].reshape(-1, 3)

    def pixels(self, pix: np.ndarray) -> np.ndarray:
        """Directions ``(k, 3)`` float32 of the pixels with flat (row-major) indices ``pix`` ``(k,)``."""
        return self._directions().reshape(-1, 3)[pix]

    def _directions(self) -> np.ndarray:
        if self._dirs is None:
            cam = self.camera
            _, d = cam.rays(cam.pixel_grid())
            self._dirs = d.astype(np.float32).reshape(cam.height, cam.width, 3)
        return self._dirs



class _Samples(NamedTuple):
    """Sample rays of a view that hit the surface (inside the visual hull)."""

    pix: np.ndarray  # (n,) int flat pixel index in the view
    X: np.ndarray  # (n, 3) float32 surface points [m]
    N: np.ndarray  # (n, 3) float32 face normals
    moved: np.ndarray  # (n,) float32 how far the hull trim moved the point along its ray [m]
    uv: np.ndarray  # (n_cam, n, 2) float32 pixel positions in every input camera
    z: np.ndarray  # (n_cam, n) float32 depths in every input camera [m]
    weight: np.ndarray  # (n,) float32 the sample's share of its pixel (1 / samples per pixel)

    def without(self, drop: np.ndarray) -> "_Samples":
        k = ~drop
        return _Samples(self.pix[k], self.X[k], self.N[k], self.moved[k], self.uv[:, k], self.z[:, k],
                        self.weight[k])

    def joined(self, other: "_Samples") -> "_Samples":
        cat = np.concatenate
        return _Samples(cat([self.pix, other.pix]), cat([self.X, other.X]), cat([self.N, other.N]),
                        cat([self.moved, other.moved]), cat([self.uv, other.uv], axis=1),
                        cat([self.z, other.z], axis=1), cat([self.weight, other.weight]))




class ViewTexturer:
    """View-dependent texturing of one frame's mesh from the input cameras.

    Parameters
    ----------
    V : (n, 3) float
        Vertices in the world [m].
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside (outward normals).
    cameras : sequence of Camera
        The input cameras; their ``color_transform`` (if any) maps each image into the
        rig's reference colours.
    images : sequence of (h, w, 3) uint8 or float
        One sRGB image per camera, at that camera's size.
    masks : sequence of (h, w) bool or None, optional
        The observed silhouettes; a camera only textures points inside its own, and
        (``hull_px``) the rendered outline is trimmed to their visual hull.
    k : int, default 4
        Number of cameras blended per pixel (ULR's k), >= 1.
    resolution_weight : float, default 0.2
        Weight of the resolution penalty against the angle penalty [rad per unit], >= 0.
    edge_px : float, default 3.0
        Width of the weight ramp at input-view rims and depth discontinuities [px], >= 0
        (0 turns the ramp off).
    depth_tol_m : float, default 0.01
        Tolerance of the depth test [m], plus 0.5 % of the depth.
    hull_px : float or None, default 1.5
        With ``masks``: a surface point that projects farther than ``hull_px`` [px]
        outside the observed silhouette of any camera it projects into lies outside the
        visual hull; the view ray is followed up to ``hull_depth_m`` deeper for the first
        point inside it, and the pixel is left empty if there is none (image-based
        visual hull, Matusik et al. 2000, applied to the mesh). None turns it off.
    hull_depth_m : float, default 0.15
        How far behind the mesh the visual hull is searched along a view ray [m].
    hull_grow_m : float, default 0.05
        With ``masks`` and ``hull_px``: how far [m] the rendered outline may grow into the
        visual hull where the mesh is thinner than the person (step 2 of the module
        docstring): the view's pixels within this distance of the outline that miss the
        mesh are searched within this distance of the nearest rendered depth, in steps
        of 4 mm (0 turns it off): about a finger's length. On the simulated studio it
        fills the fitted mesh's missing fingers and hair (+0.6 dB in a hidden camera's box
        at 1004 px; the gain stops growing beyond 5 cm) and leaves the true surface's
        render as it is (docs/EXPERIMENTS.md).
    hull_residual_px : float, default 1.0
        The residual of an input camera is its silhouette farther than this [px] from the
        mesh's projection: 1 px keeps a rasterized outline's own error out of it.
    edge_supersample : int, default 3
        ``e``: the pixels on the rendered outline (whose coverage differs from a 4-
        neighbour's) cast ``e x e`` sample rays, and their alpha is the fraction that
        hits inside the visual hull (1 turns it off). A real camera integrates over
        the pixel, and where a fitted outline misses the person's by about a pixel the
        coverage is the better guess: on the simulated studio it lowers the error on
        the outline by a third (+0.5 dB in a hidden camera's box). Against the
        simulator's point-sampled truth, exact geometry does better with 1
        (docs/EXPERIMENTS.md).
    threads : int, optional
        Threads for the per-camera work of the set-up and for the samples of each view (1 = none);
        default ``min(2, os.cpu_count())``. The renders do not depend on it.
    float_textures : bool, default False
        Floating Textures (Eisemann et al. 2008): the projective textures of the
        ``float_cameras`` cameras with the largest share of the view are aligned to
        their weighted consensus by optical flow (OpenCV's DIS) before blending. It
        undoes misregistration of the textures (on the simulated studio it recovers 60 %
        of the interior error a 2 px shift of two input images causes), but with the
        fitted meshes the interior is within 10 % of the exact geometry's error and the
        figures move by < 0.05 dB, for about 0.1 s more per view at 512 px
        (docs/EXPERIMENTS.md): off by default.
    float_cameras : int, default 3
        How many cameras Floating Textures aligns (>= 2); the others keep their share unwarped.
    renderer : SilhouetteRenderer, optional
        A renderer of exactly ``cameras``, kept across frames (its pixel rays are
        undistorted once); by default one is made for this frame.
    depths : sequence of (h, w) float, optional
        The mesh's depth maps in ``cameras``, ``renderer.rasterize_depth(V, F)``, when
        made beforehand (e.g. on a thread while the images are decoded); by default
        they are made here.

    Notes
    -----
    The set-up rasterizes the mesh's depth map in each input camera inside the box of
    the projected mesh (a z-buffer with each pixel's depth exact along its ray,
    :meth:`toolkit.render.SilhouetteRenderer.rasterize_depth`: the ray-cast depth maps
    but for a pixel or two of the outline, several times faster) and keeps only that
    box (plus a margin) of every image.
    """

    def __init__(
        self,
        V: Any,
        F: Any,
        cameras: Sequence[Camera],
        images: Sequence[Any],
        *,
        masks: Sequence[Any] | None = None,
        k: int = 4,
        resolution_weight: float = 0.2,
        edge_px: float = 3.0,
        depth_tol_m: float = 0.01,
        hull_px: float | None = 0.3,
        hull_depth_m: float = 0.15,
        edge_supersample: int = 3,
        threads: int | None = None,
        float_textures: bool = False,
        float_cameras: int = 3,
        renderer: SilhouetteRenderer | None = None,
        depths: Sequence[np.ndarray] | None = None,
        hull_grow_m: float = 0.05,
        hull_residual_px: float = 1.0,
    ) -> None:
        self.V, self.F = check_mesh(V, F)
        cams = check_cameras(cameras)
        if len(images) != len(cams):
            raise ValueError(f"images must hold one image per camera ({len(cams)}), got {len(images)}")
        if masks is not None and len(masks) != len(cams):
            raise ValueError(f"masks must hold one mask per camera ({len(cams)}), got {len(masks)}")
        self.k = check_int(k, name="k", minimum=1)
        self.resolution_weight = check_nonnegative(resolution_weight, name="resolution_weight")
        self.edge_px = check_nonnegative(edge_px, name="edge_px")
        self.depth_tol_m = check_nonnegative(depth_tol_m, name="depth_tol_m")
        self.hull_px = None if hull_px is None else check_nonnegative(hull_px, name="hull_px")
        self.hull_depth_m = check_nonnegative(hull_depth_m, name="hull_depth_m")
        self.hull_grow_m = check_nonnegative(hull_grow_m, name="hull_grow_m")
        self.hull_residual_px = check_nonnegative(hull_residual_px, name="hull_residual_px")
        self.edge_supersample = check_int(edge_supersample, name="edge_supersample", minimum=1)
        self.threads = default_threads() if threads is None else check_int(threads, name="threads", minimum=1)
        if not isinstance(float_textures, (bool, np.bool_)):
            raise TypeError(f"float_textures must be a bool, got {type(float_textures).__name__}")
        self.float_textures = bool(float_textures)
        self.float_cameras = check_int(float_cameras, name="float_cameras", minimum=2)
        self._scene = raycasting_scene(self.V, self.F)
        self._face_normals = face_normals(self.V, self.F).astype(np.float32)
        if depths is None:
            if renderer is None:
                renderer = SilhouetteRenderer(cams, precompute=False)
            elif renderer.cameras != cams:
                raise ValueError("renderer must render exactly the input cameras, in order")
            depths = renderer.rasterize_depth(self.V, self.F)
        elif len(depths) != len(cams) or any(np.shape(d) != (c.height, c.width) for d, c in zip(depths, cams)):
            raise ValueError("depths must hold one depth map per camera, at that camera's size")

        def one(i: int) -> _InputView:
            cam = cams[i]
            raw = np.asarray(images[i])
            if raw.ndim != 3 or raw.shape[2] != 3:
                raise ValueError(f"images[{i}] must have shape (h, w, 3), got {raw.shape}")
            if raw.shape[:2] != (cam.height, cam.width):
                raise ValueError(f"images[{i}] must be {cam.width}x{cam.height} px (camera {cam.name!r}), "
                                 f"got {raw.shape[1]}x{raw.shape[0]}")
            margin = max(8.0, 0.025 * max(cam.width, cam.height))
            box = projected_box(self.V, cam, margin) or (0, cam.width, 0, cam.height)
            u0, u1, v0, v1 = box
            if u1 - u0 < 2 or v1 - v0 < 2:  # the mesh misses this camera: a 2 x 2 crop of nothing
                u0, v0 = min(u0, cam.width - 2), min(v0, cam.height - 2)
                u1, v1 = u0 + 2, v0 + 2
            if raw.dtype == np.uint8:  # the take's images: exact in float32, nothing to check
                crop: np.ndarray = raw[v0:v1, u0:u1].astype(np.float32)
            else:
                crop = check_image(raw[v0:v1, u0:u1], name=f"images[{i}]").astype(np.float32)
            if cam.color_transform is not None:
                crop = np.asarray(cv2.transform(crop, np.asarray(cam.color_transform, dtype=np.float32)))
            mask = outside = None
            if masks is not None and masks[i] is not None:
                mask = check_image_mask(masks[i], name=f"masks[{i}]", shape=(cam.height, cam.width),
                                        copy=False)[v0:v1, u0:u1]
                if self.hull_px is not None:
                    outside = _signed_distance(mask)
            depth = np.ascontiguousarray(depths[i][v0:v1, u0:u1], dtype=np.float32)
            residual = None
            if outside is not None and mask is not None and self.hull_grow_m > 0:
                cover = np.isfinite(depth).astype(np.uint8)
                far = cv2.distanceTransform(1 - cover, cv2.DIST_L2, 3) if cover.any() else np.inf
                residual = (mask & (far > self.hull_residual_px)).astype(np.uint8)
            return _InputView(cam, np.array([u0, v0], dtype=np.float64), np.ascontiguousarray(crop), depth,
                              _edge_distance(depth, mask), mask, outside, residual)

        views = self._map(one, range(len(cams)))
        self._views = tuple(views)
        self._cam_rows = _camera_rows(cams)
        self._crops = _crop_rows(views)
        # each camera's crops, flat, as tuples for the compiled kernels (no mask: 1 element)
        none = np.zeros(1, np.float32)
        self._flat = (tuple(iv.depth.reshape(-1) for iv in views),
                      tuple(np.ascontiguousarray(iv.edge_px, np.float32).reshape(-1) for iv in views),
                      tuple(np.zeros(1, bool) if iv.mask is None else np.ascontiguousarray(iv.mask).reshape(-1)
                            for iv in views),
                      tuple(iv.image.reshape(-1, 3) for iv in views))
        # the silhouettes' signed distances, flat, and where each camera's start
        outside = [none[:0] if iv.outside_px is None else iv.outside_px.reshape(-1) for iv in views]
        self._hull_maps = (np.concatenate(outside + [none]),
                           np.cumsum([0] + [len(a) for a in outside[:-1]]).astype(np.int64))
        # each camera's residual, flat, from the same starts (zeros where there is none)
        residual = [np.zeros(len(a), np.uint8) if iv.residual is None else iv.residual.reshape(-1)
                    for a, iv in zip(outside, views)]
        self._residual = np.concatenate(residual + [np.zeros(1, np.uint8)])

    def _map(self, fn: Any, items: Any) -> list[Any]:
        """``[fn(x) for x in items]``, on ``threads`` threads (OpenCV and NumPy release the
        GIL in the per-camera work)."""
        items = list(items)
        if self.threads <= 1 or len(items) <= 1:
            return [fn(x) for x in items]
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=min(self.threads, len(items))) as pool:
            return list(pool.map(fn, items))

    @property
    def cameras(self) -> tuple[Camera, ...]:
        """The input cameras, in order."""
        return tuple(v.camera for v in self._views)

    # -- the steps ------------------------------------------------------------------
    def _view_box(self, view: Camera) -> tuple[int, int, int, int]:
        """The box ``(u0, u1, v0, v1)`` of the projected mesh in ``view`` (plus 2 px)."""
        box = projected_box(self.V, view, 2.0)
        return (0, view.width, 0, view.height) if box is None else box

    def _view_pixels(self, view: Camera, box: tuple[int, int, int, int]) -> np.ndarray | None:
        """The pixels (flat indices, row-major) of ``box`` in ``view`` whose centre ray may
        hit the mesh: the rasterized silhouette (:func:`toolkit.render.rasterize_silhouette`,
        which samples pixel centres as the ray caster does) and ``_RASTER_BAND_PX``
        around it, as the band of :class:`toolkit.render.SilhouetteRenderer`. None when
        that is not safe (a vertex at or behind the view's plane): every pixel of the box."""
        if projected_box(self.V, view, 0.0) is None:
            return None
        u0, u1, v0, v1 = box
        _, near = _raster_band(self.V, self.F, view, _RASTER_BAND_PX, box)
        vb, ub = np.nonzero(near)
        return (vb + v0) * view.width + ub + u0

    def _surface_points(self, view: Camera, pix: np.ndarray, supersample: int, rays: ViewRays | None,
                        box: tuple[int, int, int, int] | None = None
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Sample pixel (flat index), ray origin, direction, ray distance [m] (inf = miss) and
        face id of the ``s x s`` sample rays of each pixel of ``pix`` (flat indices); with
        ``box``, ``pix`` is every pixel of that box, row-major. The view's cached ``rays``
        serve when ``s`` is 1."""
        import open3d as o3d

        s = supersample
        if s == 1 and rays is not None:
            d = rays.box(box) if box is not None else rays.pixels(pix)
        else:
            uv, pix = _sample_positions(pix, view.width, s)
            d = view.rays(uv)[1].astype(np.float32) if len(uv) else np.zeros((0, 3), np.float32)
        o = np.asarray(view.centre, dtype=np.float64)
        if len(d) == 0:
            return pix, o, d, np.zeros(0, np.float32), np.zeros(0, np.int64)
        r = np.empty((len(d), 6), np.float32)
        r[:, :3] = o
        r[:, 3:] = d
        hit = self._scene.cast_rays(o3d.core.Tensor.from_numpy(r))
        return pix, o, d, hit["t_hit"].numpy(), hit["primitive_ids"].numpy()

    def _trimmed_hits(self, view: Camera, pix: np.ndarray, supersample: int, rays: ViewRays | None,
                      box: tuple[int, int, int, int] | None = None) -> _Samples:
        """The sample rays of ``pix`` that hit the surface inside the visual hull."""
        spix, o, d, t, prim = self._surface_points(view, pix, supersample, rays, box)
        sel = np.flatnonzero(np.isfinite(t))
        keep, X, moved, uv, z = self._hull_trim(o, d[sel], t[sel])
        sel = sel[keep]
        w = np.full(len(sel), 1.0 / (supersample * supersample), np.float32)
        return _Samples(spix[sel], X, self._face_normals[prim[sel].astype(np.int64)], moved, uv, z, w)

    def _grow(self, view: Camera, smp: _Samples, box: tuple[int, int, int, int], e: int, rays: ViewRays | None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The view's samples that grow the rendered outline into the visual hull (step 2
        of the module docstring): pixel (flat index) ``(g,)``, weight ``(g,)`` (1 / e^2) and
        colour ``(g, 3)`` of the ``e x e`` sample rays that meet it.

        The candidates are the pixels of ``box`` within ``hull_grow_m`` (at the samples'
        median distance) of the pixels the samples ``smp`` cover, that no sample covers;
        each is searched within ``hull_grow_m`` of the ray distance at its nearest
        covered pixel (:func:`_hull_grow_loop`), first along its centre ray, then the
        pixels found and their candidate neighbours along ``e x e`` rays (the view's
        cached ``rays`` serve the centre rays).
        """
        u0, u1, v0, v1 = box
        w = view.width
        hb, wb = v1 - v0, u1 - u0
        o = np.asarray(view.centre, dtype=np.float64)
        t = np.linalg.norm(smp.X.astype(np.float64) - o, axis=1)
        local = (smp.pix // w - v0) * wb + smp.pix % w - u0
        n_hit = np.bincount(local, minlength=hb * wb)
        covered = (n_hit > 0).reshape(hb, wb)
        t_pix = (np.bincount(local, weights=t, minlength=hb * wb) / np.maximum(n_hit, 1)).reshape(hb, wb)
        reach_px = self.hull_grow_m * float(view.K[0, 0]) / float(np.median(t))
        dist, labels = cv2.distanceTransformWithLabels((~covered).astype(np.uint8), cv2.DIST_L2, 5,
                                                       labelType=cv2.DIST_LABEL_PIXEL)
        lab = np.asarray(labels, np.int64)
        t_label = np.zeros(int(lab.max()) + 1, np.float64)
        t_label[lab[covered]] = t_pix[covered]
        t_near = t_label[lab]  # the ray distance at the nearest covered pixel
        candidate = ~covered & (dist <= reach_px)
        n_steps = max(1, int(np.ceil(2 * self.hull_grow_m / _HULL_STEP_M)))
        steps = np.linspace(-self.hull_grow_m, self.hull_grow_m, n_steps + 1, dtype=np.float32)
        hull = np.array([iv.outside_px is not None for iv in self._views], bool)
        _, _, masks, images = self._flat
        empty = (np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros((0, 3), np.float32))

        def search(pix: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            uv, spix = _sample_positions(pix, w, s)
            if len(uv) == 0:
                return empty
            d = rays.pixels(spix) if s == 1 and rays is not None else view.rays(uv)[1].astype(np.float32)
            lp = (spix // w - v0) * wb + spix % w - u0
            t0 = np.ascontiguousarray(t_near.reshape(-1)[lp], np.float32)
            t_out = np.empty(len(uv), np.float32)
            col = np.empty((len(uv), 3), np.float32)

            def part(r: tuple[int, int]) -> None:
                _hull_grow_kernel(o, d, t0, steps, self._cam_rows, self._crops, hull, self._hull_maps[0],
                                  self._hull_maps[1], self._residual, np.float32(self.hull_px), masks, images,
                                  self.k, r[0], r[1], t_out, col)

            self._map(part, _chunks(len(uv), self.threads))
            hit = np.isfinite(t_out)
            return spix[hit], np.full(int(hit.sum()), 1.0 / (s * s), np.float32), col[hit]

        cv_, cu_ = np.nonzero(candidate)
        centre_pix, _, _ = search((cv_ + v0) * w + cu_ + u0, 1)
        if len(centre_pix) == 0:
            return empty
        found = np.zeros((hb, wb), np.uint8)
        found.flat[(centre_pix // w - v0) * wb + centre_pix % w - u0] = 1
        near = (cv2.dilate(found, np.ones((3, 3), np.uint8)) > 0) & candidate
        bv, bu = np.nonzero(near)
        return search((bv + v0) * w + bu + u0, e)

    def _projections(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel positions ``(n_cam, n, 2)`` of float32 points ``X`` ``(n, 3)`` in every input
        camera and their depths ``(n_cam, n)``."""
        got = [_project(iv.camera, X) for iv in self._views]
        return (np.stack([g[0] for g in got]).astype(np.float32, copy=False),
                np.stack([g[1] for g in got]).astype(np.float32, copy=False))

    def _hull_trim(self, o: np.ndarray, d: np.ndarray, t: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Visual-hull trim of the hits ``o + t d``.

        Returns which hits survive, their points ``(n', 3)`` float32, how far each moved
        along its ray [m] and their projections in every input camera (pixel positions
        ``(n_cam, n', 2)``, depths ``(n_cam, n')``).

        A hit outside the silhouette of some camera (:meth:`_outside`) is followed along
        its ray in steps of ``_HULL_STEP_M`` up to ``hull_depth_m`` to the first point
        inside every silhouette (:func:`_hull_trim_loop`, on ``threads`` threads).
        """
        n, m = len(t), len(self._views)
        X = np.empty((n, 3), np.float32)
        uv = np.empty((m, n, 2), np.float32)
        z = np.empty((m, n), np.float32)
        moved = np.empty(n, np.float32)
        keep = np.empty(n, bool)
        hull = np.array([iv.outside_px is not None and self.hull_px is not None for iv in self._views], bool)
        n_steps = max(1, int(np.ceil(self.hull_depth_m / _HULL_STEP_M)))
        steps = np.linspace(self.hull_depth_m / n_steps, self.hull_depth_m, n_steps, dtype=np.float32)
        hull_px = np.float32(self.hull_px if self.hull_px is not None else np.inf)
        o64 = np.asarray(o, np.float64)
        d32 = np.ascontiguousarray(d, np.float32)
        t32 = np.ascontiguousarray(t, np.float32)

        def part(r: tuple[int, int]) -> None:
            _hull_trim_kernel(o64, d32, t32, self._cam_rows, self._crops, hull, *self._hull_maps, hull_px, steps,
                              r[0], r[1], X, uv, z, moved, keep)

        self._map(part, _chunks(n, self.threads))
        if keep.all():
            return keep, X, moved, uv, z
        return keep, X[keep], moved[keep], uv[:, keep], z[:, keep]

    def _texture(self, X: np.ndarray, N: np.ndarray, to_view: np.ndarray, foot_view: np.ndarray,
                 moved: np.ndarray, uv: np.ndarray, z: np.ndarray, *, keep_colors: bool = False
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Visibility (steps 3 and 5 of the module docstring), ULR weights (step 4) and the
        blended colour of the float32 points ``X`` ``(n, 3)`` with normals ``N``, seen
        along the unit directions ``to_view`` ``(n, 3)`` (from each point towards its
        viewer) by a viewer whose pixel footprint at each point is ``foot_view`` ``(n,)``
        (distance over focal length [m per px]); ``moved`` ``(n,)`` is how far the hull
        trim moved each point [m], ``uv``, ``z`` its projections (:meth:`_projections`).

        Returns
        -------
        W : (n, n_cam) float32
            The blending weights, rows summing to 1 (0 where no camera sees the point).
        colors : (n, 3) float32
            The blended colours.
        per_camera : (n, n_cam, 3) float32 or None
            With ``keep_colors``, each camera's depth-aware colour where it is blended.
        """
        n, m = len(X), len(self._views)
        W = np.zeros((n, m), np.float32)
        col = np.zeros((n, 3), np.float32)
        per_camera = np.zeros((n, m, 3) if keep_colors else (0, m, 3), np.float32)
        params = np.array([self.depth_tol_m, self.resolution_weight, self.edge_px], np.float32)
        depths, edges, masks, images = self._flat
        X, N = np.ascontiguousarray(X, np.float32), np.ascontiguousarray(N, np.float32)
        to_view = np.ascontiguousarray(to_view, np.float32)
        foot_view, moved = np.ascontiguousarray(foot_view, np.float32), np.ascontiguousarray(moved, np.float32)
        uv, z = np.ascontiguousarray(uv, np.float32), np.ascontiguousarray(z, np.float32)

        def part(r: tuple[int, int]) -> None:
            _texture_kernel(X, N, to_view, foot_view, moved, uv, z, self._cam_rows, self._crops, depths, edges,
                            masks, images, params, self.k, r[0], r[1], W, col, per_camera, keep_colors)

        self._map(part, _chunks(n, self.threads))
        return W, col, per_camera if keep_colors else None

    def _blend(self, pen: np.ndarray, edge: np.ndarray) -> np.ndarray:
        """ULR weights ``(n, n_cam)`` float32 from penalties (inf = invisible) and rim ramps
        ``(n, n_cam)``, normalised per row (:func:`_blend_row_loop`)."""
        pen = np.ascontiguousarray(pen, np.float32)
        W = np.zeros(pen.shape, np.float32)
        _blend_kernel(pen, np.ascontiguousarray(edge, np.float32), self.k, W)
        return W

    def surface_colors(self, X: Any, N: Any) -> tuple[np.ndarray, np.ndarray]:
        """View-independent colours of surface points, for a texture atlas.

        Each point is textured as if seen along its normal, from the distance of the
        nearest input camera: the blending of :meth:`render` (visibility by the depth
        test, ULR weights on the angle to the normal and the resolution, rim ramps) with
        the point's normal as the viewing direction.

        Parameters
        ----------
        X : (n, 3) float
            Points on the mesh [m].
        N : (n, 3) float
            Their unit outward normals.

        Returns
        -------
        colors : (n, 3) float32
            In the rig's reference colour space, 0..255; 0 where no camera sees the point.
        seen : (n,) bool
            Whether some input camera sees the point.
        """
        Xf = np.asarray(X, dtype=np.float32).reshape(-1, 3)
        Nf = np.asarray(N, dtype=np.float32).reshape(-1, 3)
        if Nf.shape != Xf.shape:
            raise ValueError(f"N must have the shape of X {Xf.shape}, got {Nf.shape}")
        if len(Xf) == 0:
            return np.zeros((0, 3), np.float32), np.zeros(0, bool)
        foot = np.full(len(Xf), np.inf, np.float32)
        for iv in self._views:
            d = np.linalg.norm(iv.camera.centre.astype(np.float32) - Xf, axis=1)
            foot = np.minimum(foot, d / np.float32(iv.camera.K[0, 0]))
        W, col, _ = self._texture(Xf, Nf, Nf, foot, np.zeros(len(Xf), np.float32), *self._projections(Xf))
        return col, np.asarray((W > 0).any(axis=1))

    def render(self, view: Camera, *, supersample: int = 1, rays: ViewRays | None = None) -> FreeViewRender:
        """Render the mesh in ``view``.

        Parameters
        ----------
        view : Camera
            The new camera (any intrinsics, size and distortion).
        supersample : int, default 1
            ``s``: ``s x s`` sample rays per pixel; colour and alpha are their averages.
            The pixels on the rendered outline get ``edge_supersample`` (of the
            constructor) when that is larger.
        rays : ViewRays, optional
            The view's pixel rays, kept across frames (used when ``supersample`` is 1).

        Returns
        -------
        FreeViewRender
        """
        view = check_camera(view, name="view")
        s = check_int(supersample, name="supersample", minimum=1)
        if rays is not None and rays.camera != view:
            raise ValueError(f"rays must be those of the view {view.name!r}, got {rays.camera.name!r}'s")
        h, w = view.height, view.width
        rgb = np.zeros((h * w, 3), dtype=np.float32)
        used = np.zeros(h * w, dtype=np.uint8)
        alpha = np.zeros(h * w, dtype=np.float32)
        box = self._view_box(view)
        u0, u1, v0, v1 = box
        if u1 > u0 and v1 > v0:
            pix = self._view_pixels(view, box) if s == 1 else None
            if pix is None:
                uu, vv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
                smp = self._trimmed_hits(view, (vv * w + uu).ravel(), s, rays, box)
            else:  # supersampled rays could hit slivers between pixel centres: s == 1 only
                smp = self._trimmed_hits(view, pix, s, rays)
            e = self.edge_supersample
            if e > s and len(smp.pix):
                # the outline: pixels whose coverage differs from a 4-neighbour's, sampled
                # e x e (alpha = the fraction of their rays that hit, inside the hull)
                cov = np.zeros((v1 - v0, u1 - u0), np.uint8)
                cov.flat[(smp.pix // w - v0) * (u1 - u0) + smp.pix % w - u0] = 1
                k3 = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))
                band = cv2.dilate(cov, k3) != cv2.erode(cov, k3)
                bv, bu = np.nonzero(band)
                bpix = (bv + v0) * w + bu + u0
                inb = np.zeros(h * w, bool)
                inb[bpix] = True
                smp = smp.without(inb[smp.pix]).joined(self._trimmed_hits(view, bpix, e, None))
            grown = None
            if self.hull_grow_m > 0 and self.hull_px is not None and len(smp.pix) and self._residual.any():
                grown = self._grow(view, smp, box, max(e, s), rays)
            if len(smp.pix):
                to_view = view.centre.astype(np.float32) - smp.X
                d_view = np.sqrt(np.einsum("ij,ij->i", to_view, to_view))
                to_view /= d_view[:, None]
                W, col, colors = self._texture(smp.X, smp.N, to_view, d_view / np.float32(view.K[0, 0]), smp.moved,
                                                smp.uv, smp.z, keep_colors=self.float_textures)
                if colors is not None:
                    per_camera = []
                    for i in range(W.shape[1]):
                        rows = np.flatnonzero(W[:, i] > 0)
                        per_camera.append((rows, colors[rows, i], W[rows, i]))
                n_used = (W > 0).sum(axis=1).astype(np.uint8)
                spix, sweight = smp.pix, smp.weight
                if grown is not None and len(grown[0]):  # the grown samples, one camera's colour or more
                    spix, sweight = np.concatenate([spix, grown[0]]), np.concatenate([sweight, grown[1]])
                    col = np.concatenate([col, grown[2]])
                    n_used = np.concatenate([n_used, np.ones(len(grown[0]), np.uint8)])
                if s == 1 and len(np.unique(sweight)) == 1 and sweight[0] == 1.0:
                    rgb[spix] = col
                    alpha[spix] = 1.0
                    used[spix] = n_used
                else:
                    wt = sweight.astype(np.float64)
                    alpha[:] = np.bincount(spix, weights=wt, minlength=h * w)
                    for c in range(3):
                        rgb[:, c] = np.bincount(spix, weights=wt * col[:, c], minlength=h * w)
                    rgb /= np.maximum(alpha, 1e-12)[:, None]
                    np.clip(alpha, 0.0, 1.0, out=alpha)
                    np.maximum.at(used, spix, n_used)
        image = rgb.reshape(h, w, 3)
        if self.float_textures and u1 > u0 and v1 > v0 and len(smp.pix):
            image[v0:v1, u0:u1] = _floating_textures(image[v0:v1, u0:u1], smp, per_camera, box, w,
                                                     max_cameras=self.float_cameras)
        holes = (alpha.reshape(h, w) > 0) & (used.reshape(h, w) == 0)
        if holes.any() and (used > 0).any():
            # surface no input camera sees: filled from the rendered pixels around it
            ib = np.ascontiguousarray(image[v0:v1, u0:u1])
            hb = holes[v0:v1, u0:u1]
            filled = cv2.inpaint(np.clip(np.rint(ib), 0, 255).astype(np.uint8), hb.astype(np.uint8),
                                 3, cv2.INPAINT_TELEA)
            ib[hb] = filled[hb]
            image[v0:v1, u0:u1] = ib
        return FreeViewRender(image, alpha.reshape(h, w), used.reshape(h, w))



def _sample_positions(pix: np.ndarray, width: int, s: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``s x s`` sample positions ``(k s^2, 2)`` [px] of the pixels ``pix`` ``(k,)`` (flat
    indices, row-major, in an image ``width`` wide) and the pixel of each ``(k s^2,)``."""
    uu, vv = (pix % width).astype(np.float64), (pix // width).astype(np.float64)
    if s == 1:
        return np.stack([uu, vv], axis=1), pix
    offs = (np.arange(s) + 0.5) / s - 0.5
    ou, ov = np.meshgrid(offs, offs)
    uv = np.stack([(uu[:, None] + ou.ravel()[None]).ravel(), (vv[:, None] + ov.ravel()[None]).ravel()], axis=1)
    return uv, np.repeat(pix, s * s)


def _chunks(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` (at most) contiguous ranges ``(lo, hi)`` covering ``0 .. n - 1``."""
    parts = max(1, min(int(parts), n))
    edges = np.linspace(0, n, parts + 1).astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def default_threads() -> int:
    """The default thread count of :class:`ViewTexturer`: ``min(2, os.cpu_count())``."""
    return min(2, os.cpu_count() or 1)



def render_free_view(
    V: Any,
    F: Any,
    cameras: Sequence[Camera],
    images: Sequence[Any],
    view: Camera,
    *,
    masks: Sequence[Any] | None = None,
    supersample: int = 1,
    **options: Any,
) -> FreeViewRender:
    """One-shot :class:`ViewTexturer` render of ``(V, F)`` in ``view``.

    ``options`` are :class:`ViewTexturer`'s (``k``, ``resolution_weight``, ``edge_px``,
    ``depth_tol_m``). To render several views of one frame, make one
    :class:`ViewTexturer` and call :meth:`ViewTexturer.render` for each.
    """
    return ViewTexturer(V, F, cameras, images, masks=masks, **options).render(view, supersample=supersample)
