"""The energy of a seed vertex displaced along its normal (Sect. 7.2, Eqs. 3-5).

For every seed vertex ``j`` the scalar displacement ``r`` along its unit normal ``n_j``
minimizes Eq. 3,

``E(r) = w_I E_I(p) + w_S E_S(p) + w_D E_D(p) + w_P E_P(v_j, p)``, ``p = v_j + r n_j``,

with

* ``E_I`` the colour consistency of Eqs. 1-2 at ``p`` [(intensity level)^2, summed
  over RGB], over the cameras that see ``p`` (:func:`toolkit.consistency.consistency_from_samples`);
  where fewer than 2 cameras see ``p`` it is undefined and ``weights.color_undefined``
  (large by default) is used instead, so that a seed cannot lower its energy by
  hiding from the cameras; optionally averaged over a small tangent-plane window
  (``stencil_radius_m`` of :class:`toolkit.refine.options.RefineOptions`, 8 mm by default);
* ``E_S = w_in sum_i inner_i(x_i) + w_out sum_i outer_i(x_i)`` (Eq. 4) [px], the inner
  and outer distance fields of camera ``i``'s silhouette
  (:func:`toolkit.silhouette.distance_fields`, read less one pixel and clipped at 0:
  a pixel mask fixes the outline only to within a pixel, and without this dead band
  the outer field pulls points on the true outline inwards) sampled bilinearly at the
  projection ``x_i`` of ``p`` in every camera with ``p`` in front of it;
* ``E_D`` the mean triangle distortion kappa (Eq. 5, :func:`toolkit.mesh.triangle_distortion`)
  of the triangles around ``j`` with ``j`` moved to ``p`` (dimensionless);
* ``E_P = |n_vis(p) - n_vis(v_j)|``, the change in the number of cameras that see the
  vertex;
* beyond the paper, ``E_R = sum_{i in rim(j)} (sd_i(x_i) - sd*_ij)^2`` [px^2], the *rim
  term*: ``sd_i`` is the signed distance to camera ``i``'s silhouette outline
  (:func:`toolkit.silhouette.signed_distance`, sub-pixel: bilinear in the pixel-centre distances, its zero
  midway between the last person and the first background pixel), ``rim(j)`` the
  cameras that see the seed at a grazing angle near the outline (:func:`toolkit.refine.rim.rim_cameras`),
  and ``sd*_ij`` the seed's signed distance to the outline of the surface's *own*
  silhouette in that camera (``model_fields``; without them the term is off). Where a camera grazes the
  surface, the outline is the image of the surface itself and a displacement along the
  normal moves the point across it almost one for one, so the outline measures the
  seed's error directly, to a fraction of a pixel; with 8 cameras most vertices have a
  rim view. Eq. 4's fields say the same only one-sidedly and through a one-pixel dead
  band (below). The target ``sd*`` makes the term unbiased for points near, but not
  on, the contour generator, which lie a little inside the outline even on the true
  surface.

Visibility of a displaced vertex: it must lie in front of the camera, project into
the image, face the camera with the normal of its moved triangle fan, and not be
occluded by *other* parts of the body. That last test is taken once at the
undisplaced vertex (``occlusion``, by ray casting, :func:`toolkit.render.vertex_visibility`):
a displacement of a few centimetres does not change which limb is in front, while
casting rays at displaced points against the undisplaced mesh would wrongly find an
inward-moved vertex hidden under its own old surface.

Default weights (:class:`toolkit.refine.options.DisplacementWeights`) put every term on the scale of E_I in
(intensity level)^2 so that, as the paper prescribes, E_I and E_S dominate: one pixel
outside a silhouette in one camera costs as much as an RGB deviation of about 4 levels
per channel; E_D and E_P are small regularizers that only decide between otherwise
similar displacements. ``w_R = 1000`` per px^2 makes a rim seed a third of a pixel off
cost about as much as 6 levels of RGB deviation per channel: on the simulated studio
(8 mm per pixel, 8 cameras) it is the term that recovers most of the detail
(``bench/bench_refine.py``). With 300 the detail regions came out 0.2 mm better but
the rest of the surface 0.1 mm worse, and on a start that is already right (the true
surface without its detail) colour then moved correct rim vertices off the outline.

Speed: the images and distance fields are sampled in small windows around each
seed's projected search segment, cut once per scan and per polish and laid out as one
mosaic per camera, so that every evaluation of all seeds costs one
:func:`toolkit.silhouette.sample_image` call per camera (and stencil point) on a small
array instead of a copy of every full image.

The search for the minimizing displacement is :mod:`toolkit.refine.displace`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple, cast

import numpy as np
import scipy.sparse as sp

from ..camera import Camera, check_cameras, check_per_camera
from ..checks import check_array, check_mesh, check_positive, check_vertex_values
from ..consistency import consistency_from_samples
from ..mesh import per_vertex_normals, triangle_distortion
from ..render import vertex_visibility
from ..silhouette import DistanceFields, sample_image, signed_distance
from .options import RefineOptions, refine_options
from .rim import rim_cameras

__all__ = ["EnergyTerms", "SeedEnergy", "FIELD_DEADBAND_PX", "KAPPA_CAP"]

#: kappa above this counts as this much (a degenerate triangle has kappa = inf).
KAPPA_CAP = 1e3

#: Distance fields are read less this [px] (clipped at 0); see the module docstring.
FIELD_DEADBAND_PX = 1.0


class EnergyTerms(NamedTuple):
    """The terms of Eq. 3 for a batch of (seed, displacement) pairs, each ``(k,)``.

    Attributes
    ----------
    total : float64
        The weighted sum E (Eq. 3) [(intensity level)^2].
    color : float64
        E_I [(intensity level)^2]; NaN where fewer than 2 cameras see the point.
    silhouette : float64
        E_S (Eq. 4) [px].
    distortion : float64
        E_D, mean kappa of the moved triangle fan.
    visibility_change : int64
        E_P, change in the number of cameras that see the vertex.
    n_visible : int64
        Number of cameras that see the displaced vertex.
    rim : float64
        E_R [px^2]: sum over the seed's rim cameras of the squared signed distance of
        the projection to the silhouette outline; 0 for a seed without rim camera.
    """

    total: np.ndarray
    color: np.ndarray
    silhouette: np.ndarray
    distortion: np.ndarray
    visibility_change: np.ndarray
    n_visible: np.ndarray
    rim: np.ndarray


class _Mosaic(NamedTuple):
    tiles: list[np.ndarray]  # per camera (s * W, W, 6) float64: R, G, B, inner, outer, signed distance
    origin: np.ndarray  # (n_cameras, s, 2) int: pixel (u0, v0) of each seed's window
    size: np.ndarray  # (n_cameras,) int: W


class SeedEnergy:
    """Eq. 3 for displacements of chosen vertices along their normals.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions [m] (the surface before refinement).
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.
    seeds : (s,) int
        The vertices to displace (distinct).
    images : sequence of (h, w, 3) uint8 or float
        One colour-corrected RGB image per camera (0..255).
    cameras : sequence of Camera
    fields : sequence of DistanceFields
        ``(inner, outer)`` distance fields [px] of each camera's silhouette
        (:func:`toolkit.silhouette.distance_fields`).
    normals : (n, 3) float, optional
        Unit outward vertex normals; default :func:`toolkit.mesh.per_vertex_normals`.
    occlusion : (n_cameras, n) bool, optional
        Which cameras see each undisplaced vertex unoccluded and inside the image,
        without a facing test; default :func:`toolkit.render.vertex_visibility` of
        ``(V, F)`` without normals.
    model_fields : sequence of DistanceFields, optional
        ``(inner, outer)`` fields of the silhouettes of ``(V, F)`` itself in each camera
        (:func:`toolkit.render.render_silhouette`, :func:`toolkit.silhouette.distance_fields`):
        E_R then asks a rim seed to keep the offset from the image's outline that the
        surface has from its own outline (see :func:`rim_cameras`). None: no seed has
        a rim camera and E_R is 0 (without the surface's own outline a point near the
        rim cannot tell how far inside the image's outline it should lie).
    options : RefineOptions, optional
        The options (default :class:`RefineOptions`); this uses ``weights``,
        ``max_displacement_m`` (the search range ``[-max, +max]``), ``min_view_cos``
        (a camera sees the displaced vertex only if the cosine between the *moved*
        normal and the direction to the camera exceeds it), ``stencil_radius_m`` and
        ``stencil_points`` (E_I over a tangent-plane window moved with the vertex; the
        cameras that see the vertex are used for the whole window), ``rim_cos`` and
        ``rim_max_px`` (the rim cameras, :func:`toolkit.refine.rim.rim_cameras`).
    **changes
        Fields of :class:`RefineOptions` that replace those of ``options``.
    """

    def __init__(
        self,
        V: Any,
        F: Any,
        seeds: Any,
        images: Sequence[Any],
        cameras: Sequence[Camera],
        fields: Sequence[DistanceFields],
        *,
        normals: Any = None,
        occlusion: Any = None,
        model_fields: Sequence[DistanceFields] | None = None,
        options: RefineOptions | None = None,
        **changes: Any,
    ) -> None:
        opt = refine_options(options, **changes)
        V, F = check_mesh(V, F)
        n = len(V)
        seeds = check_array(seeds, name="seeds", shape=(None,), dtype=np.int64)
        if seeds.size and (seeds.min() < 0 or seeds.max() >= n):
            raise ValueError(f"seeds must lie in [0, {n}), got range [{seeds.min()}, {seeds.max()}]")
        if len(np.unique(seeds)) != len(seeds):
            raise ValueError("seeds must not repeat a vertex")
        cams = list(check_cameras(cameras))
        imgs = check_per_camera(images, cams, name="images", what="image")
        flds = check_per_camera(fields, cams, name="fields", what="(inner, outer) pair")
        for i, (img, f, c) in enumerate(zip(imgs, flds, cams)):
            shape = (c.height, c.width)
            img = np.asarray(img)
            if img.shape != shape + (3,):
                raise ValueError(f"images[{i}] must have shape {shape + (3,)} for camera {c.name!r}, got {img.shape}")
            if len(f) != 2 or np.shape(f[0]) != shape or np.shape(f[1]) != shape:
                raise ValueError(f"fields[{i}] must be an (inner, outer) pair of {shape} arrays for camera {c.name!r}")
        self.options = opt
        self.weights = opt.weights
        self.max_displacement_m = opt.max_displacement_m
        self.min_view_cos = opt.min_view_cos
        self.N = per_vertex_normals(V, F, degenerate="zero") if normals is None else check_vertex_values(normals, n, name="normals", columns=3)
        rho = opt.stencil_radius_m
        k_st = opt.stencil_points
        Ns = self.N[seeds]
        helper = np.where(np.abs(Ns[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
        t1 = np.cross(Ns, helper)
        t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-12)
        t2 = np.cross(Ns, t1)
        ang = 2 * np.pi * np.arange(k_st) / k_st
        ring = rho * (np.cos(ang)[None, :, None] * t1[:, None] + np.sin(ang)[None, :, None] * t2[:, None])
        # (s, K, 3): offsets of the E_I window's points from the vertex (the vertex first)
        self._stencil = np.concatenate([np.zeros((len(seeds), 1, 3)), ring], axis=1) if rho > 0 else np.zeros((len(seeds), 1, 3))
        if occlusion is None:
            occlusion = vertex_visibility(V, F, cams)
        occ = np.asarray(occlusion)
        if occ.dtype != bool or occ.shape != (len(cams), n):
            raise ValueError(f"occlusion must be a ({len(cams)}, {n}) bool array, got {occ.dtype} {occ.shape}")
        self.V, self.F, self.seeds, self.cameras = V, F, seeds, cams
        self._images = imgs
        # A silhouette is known to a pixel: the outline lies anywhere between the last
        # person and the first background pixel centre, where the outer field reads
        # 0..1 (and the inner field likewise). Reading the fields less one pixel makes
        # that band free, so E_S does not pull points on the true outline inwards by
        # up to a pixel. (Clipping also removes the inf of a field without the other
        # class, which would poison the bilinear weights.)
        self._fields = [
            tuple(np.clip(np.asarray(a, dtype=np.float64) - FIELD_DEADBAND_PX, 0.0, float(c.width + c.height)) for a in f) for f, c in zip(flds, cams)
        ]
        # E_R reads the undeadbanded signed distance outer - inner: between the last
        # person and the first background pixel centre it runs linearly from -1 to +1,
        # so its bilinear zero crossing is the sub-pixel outline midway between them.
        self._sdf = [signed_distance(f) for f in flds]
        self._occ = occ[:, seeds]
        # the rim cameras of each seed, fixed at the undisplaced seed (as the occlusion)
        mflds = None if model_fields is None else check_per_camera(model_fields, cams, name="model_fields", what="(inner, outer) pair")
        msdf = None if mflds is None else [signed_distance(f) for f in mflds]
        rc = rim_cameras(V[seeds], self.N[seeds], cams, self._sdf, self._occ, model_sdfs=msdf, rim_cos=opt.rim_cos, rim_max_px=opt.rim_max_px)
        self._rim = rc.rim if msdf is not None else np.zeros_like(rc.rim)
        self._rim_target = np.where(self._rim, rc.target_px, 0.0)
        self._centres = np.array([c.centre for c in cams])
        # triangle fan of every seed: rows of the incidence matrix, in CSR order
        inc = sp.csr_matrix((np.ones(F.size), (F.ravel(), np.repeat(np.arange(len(F)), 3))), shape=(n, len(F)))
        inc.sum_duplicates()
        sub = inc[seeds]
        self._fan_ptr = sub.indptr.astype(np.int64)
        self._fan_face = sub.indices.astype(np.int64)
        self._fan_corner = np.argmax(F[self._fan_face] == np.repeat(seeds, np.diff(self._fan_ptr))[:, None], axis=1)
        self._mosaic: _Mosaic | None = None
        self.n_evaluations = 0
        self._vis_zero = None
        if len(seeds):
            self.use_windows(np.zeros(len(seeds)), self.max_displacement_m)
            self._vis_zero = self.evaluate(np.zeros(len(seeds))).n_visible

    @property
    def rim_cameras(self) -> np.ndarray:
        """(n_cameras, s) bool: the rim cameras of each seed (see ``rim_cos``), a copy."""
        return self._rim.copy()

    # -- windows --------------------------------------------------------------------
    def use_windows(self, centre_r: Any, half_range_m: float, *, margin_px: int = 2) -> None:
        """Cut the sampling windows for displacements ``centre_r +- half_range_m`` [m].

        Every later :meth:`evaluate` must stay in that range (points beyond are
        clamped to their window's edge).
        """
        s = len(self.seeds)
        c = check_array(centre_r, name="centre_r", shape=(s,))
        h = check_positive(half_range_m, name="half_range_m")
        v, nrm = self.V[self.seeds], self.N[self.seeds]
        ends = [v + (c + sign * h)[:, None] * nrm + self._stencil[:, k] for sign in (-1.0, 1.0) for k in range(self._stencil.shape[1])]
        tiles, origins, sizes = [], [], []
        for img, (inner, outer), sdf, cam in zip(self._images, self._fields, self._sdf, self.cameras):
            uv = np.stack([cam.project(e) for e in ends])  # (2 K, s, 2)
            uv = np.where(np.isfinite(uv), uv, 0.0)
            lo = np.floor(uv.min(axis=0)).astype(np.int64) - margin_px
            hi = np.ceil(uv.max(axis=0)).astype(np.int64) + margin_px
            # capped: a window beyond 64 px (a camera very close to the body) is clamped
            W = int(min(max(int((hi - lo).max()) + 1 if s else 1, 2), 65))
            ar = np.arange(W)
            cols = np.clip(lo[:, 0:1] + ar, 0, cam.width - 1)  # 'nearest' outside the image
            rows = np.clip(lo[:, 1:2] + ar, 0, cam.height - 1)
            rr, cc = rows[:, :, None], cols[:, None, :]
            tile = np.concatenate(
                [np.asarray(img)[rr, cc].astype(np.float64), inner[rr, cc][..., None], outer[rr, cc][..., None], sdf[rr, cc][..., None]], axis=3
            )
            tiles.append(tile.reshape(s * W, W, 6))
            origins.append(lo)
            sizes.append(W)
        self._mosaic = _Mosaic(tiles, np.array(origins), np.array(sizes))

    # -- energy ---------------------------------------------------------------------
    def evaluate(self, r: Any, *, which: Any = None) -> EnergyTerms:
        """Eq. 3 for displacements ``r`` [m] of the seeds ``which`` (indices into ``seeds``).

        Parameters
        ----------
        r : (k,) float
            Displacements along the normals [m].
        which : (k,) int, optional
            Seed index (0 .. s-1) of each entry of ``r``; default ``arange(s)``.

        Returns
        -------
        EnergyTerms
        """
        s = len(self.seeds)
        q = np.arange(s) if which is None else check_array(which, name="which", shape=(None,), dtype=np.int64)
        r = check_array(r, name="r", shape=(len(q),))
        if q.size and (q.min() < 0 or q.max() >= s):
            raise ValueError(f"which must lie in [0, {s}), got range [{q.min()}, {q.max()}]")
        self.n_evaluations += 1
        k = len(q)
        w = self.weights
        sid = self.seeds[q]
        P = self.V[sid] + r[:, None] * self.N[sid]
        # moved triangle fans: E_D and the moved normal
        cnt = np.diff(self._fan_ptr)[q]
        pair = np.repeat(np.arange(k), cnt)
        start = np.repeat(self._fan_ptr[q], cnt)
        row = start + np.arange(len(pair)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        tri = self.V[self.F[self._fan_face[row]]]
        tri[np.arange(len(row)), self._fan_corner[row]] = P[pair]
        kappa = np.minimum(triangle_distortion(tri.reshape(-1, 3), np.arange(3 * len(row)).reshape(-1, 3)), KAPPA_CAP)
        with np.errstate(invalid="ignore", divide="ignore"):
            e_d = np.where(cnt > 0, np.bincount(pair, kappa, minlength=k) / cnt, 0.0)
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm = np.stack([np.bincount(pair, fn[:, a], minlength=k) for a in range(3)], axis=1)
        # per camera: visibility, colour and distance-field samples
        n_cam = len(self.cameras)
        K = self._stencil.shape[1]
        samples = np.full((n_cam, k, K, 3), np.nan)
        e_s = np.zeros(k)
        e_r = np.zeros(k)
        n_vis = np.zeros(k, dtype=np.int64)
        if self._mosaic is None:  # no seeds: nothing was cut in __init__
            self.use_windows(np.zeros(s), self.max_displacement_m)
        mos = cast(_Mosaic, self._mosaic)  # set by use_windows
        for i, cam in enumerate(self.cameras):
            uv = cam.project(P)
            with np.errstate(invalid="ignore"):
                front = (cam.depth(P) > 0) & np.all(np.isfinite(uv), axis=1)
                inside = front & cam.in_image(uv)
            to_c = self._centres[i] - P
            facing = np.einsum("ij,ij->i", nrm, to_c) > self.min_view_cos * np.linalg.norm(nrm, axis=1) * np.linalg.norm(to_c, axis=1)
            vis = inside & facing & self._occ[i, q]
            Wi = int(mos.size[i])
            local = np.clip(np.where(np.isfinite(uv), uv, 0.0) - mos.origin[i, q], 0.0, Wi - 1.0)
            local[:, 1] += q * Wi
            vals = sample_image(mos.tiles[i], local)
            e_s += np.where(front, w.inner * vals[:, 3] + w.outer * vals[:, 4], 0.0)
            e_r += np.where(self._rim[i, q] & front, (vals[:, 5] - self._rim_target[i, q]) ** 2, 0.0)
            n_vis += vis
            samples[i, vis, 0] = vals[vis, :3]
            for j in range(1, K):
                uvj = cam.project(P + self._stencil[q, j])
                lj = np.clip(np.where(np.isfinite(uvj), uvj, 0.0) - mos.origin[i, q], 0.0, Wi - 1.0)
                lj[:, 1] += q * Wi
                samples[i, vis, j] = sample_image(mos.tiles[i], lj)[vis, :3]
        e_i = consistency_from_samples(samples.reshape(n_cam, k * K, 3), min_cameras=2).energy.reshape(k, K)
        e_i = e_i[:, 0] if K == 1 else np.where(np.isnan(e_i[:, 0]), np.nan, np.nanmean(np.where(np.isnan(e_i[:, :1]), 0.0, e_i), axis=1))
        e_p = np.zeros(k, dtype=np.int64) if self._vis_zero is None else np.abs(n_vis - self._vis_zero[q])
        total = (w.color * np.where(np.isnan(e_i), w.color_undefined, e_i) + w.silhouette * e_s + w.distortion * e_d
                 + w.visibility * e_p + w.rim * e_r)
        return EnergyTerms(total=total, color=e_i, silhouette=e_s, distortion=e_d, visibility_change=e_p, n_visible=n_vis, rim=e_r)
