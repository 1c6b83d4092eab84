"""Free-viewpoint rendering: view-dependent projective texturing of a reconstructed mesh.

The paper reconstructs shape and motion for free-viewpoint video (its reference [3],
Carranza et al. 2003): the time-varying model, textured from the input cameras, seen
from a view no camera had. This module renders one frame's mesh in any camera, its
colour blended per pixel from the input images in the manner of Unstructured Lumigraph
Rendering (Buehler et al. 2001):

1. **Surface points.** Every pixel of the new view casts a ray (Open3D ray casting,
   distortion respected) and the first hit ``X`` on the mesh is the surface point; the
   alpha channel is the fraction of the pixel's sample rays that hit (``supersample``).
   The pixels on the rendered outline cast ``edge_supersample`` x ``edge_supersample``
   rays (3 x 3 by default), each trimmed to the visual hull (step 2): their alpha is the
   coverage, and their colour the mean of the rays that hit.
2. **Visual hull.** With the input silhouettes, a hit ``X`` that projects outside the
   observed silhouette of a camera (by more than ``hull_px``, on a sub-pixel signed
   distance) is not on the person: the ray is followed deeper (up to ``hull_depth_m``)
   to the first point inside every silhouette, and the pixel is left empty if there is
   none. This is the image-based visual hull (Matusik et al. 2000) applied to the mesh:
   where a fitted model is fatter than the person, its outline is trimmed to what the
   cameras saw. Where it is thinner (a thumb, the hair the body model lacks), the
   silhouettes show person the mesh does not cover: each input camera's *residual*, its
   silhouette farther than ``hull_residual_px`` from the mesh's projection. The view's
   pixels around the rendered outline (within ``hull_grow_m``) that miss the mesh follow
   their ray, within ``hull_grow_m`` of the nearest rendered depth, to the first point
   inside every silhouette that lies on some camera's residual; those points are
   coloured from the cameras whose residual holds them (ULR weights on the angle, taps
   on the silhouette only), their outline supersampled as the mesh's. A mesh that
   explains every silhouette has no residual, and its render does not change.
3. **Visibility.** An input camera sees ``X`` when ``X`` projects inside its image, faces
   it (``n . (c - X) > 0``), and passes a depth test against the mesh's own depth map in
   that camera (a shadow-map test with ``depth_tol_m``): no texture is taken from an
   occluded camera. Where the input silhouettes are given, ``X`` must also project into
   the camera's observed silhouette, so a model slightly fatter than the person never
   samples the backdrop.
4. **Blending weights** (ULR). Each visible camera gets the penalty
   ``p = angle(X -> view centre, X -> camera centre) + resolution_weight * r`` where
   ``r`` is how much coarser that camera samples ``X`` than the new view does
   (``max(0, d_i / f_i - d_v / f_v) / (d_v / f_v)``, distances ``d`` [m], focal lengths
   ``f`` [px]). The ``k`` best cameras are blended with ``w = (1 - p / p_k+1) / p``, so
   the weights fall smoothly to zero as a camera leaves the k best, and a view that
   coincides with an input camera reproduces that camera's image.
5. **No ghosting at the rims.** Each weight is multiplied by a ramp ``min(1, e / edge_px)``
   of the distance ``e`` [px], in that input image, from the nearest depth discontinuity
   or silhouette edge (of the mesh's depth map and of the observed silhouette). Samples
   right at an input view's rim are where a small geometric error picks up background or
   the wrong limb; where every visible camera sees ``X`` at a rim, the ramp is dropped for
   that pixel rather than leaving it black.

The weights depend on the geometry and the cameras only, so they change smoothly from
frame to frame with the mesh: the blending is consistent between frames. Colours are
blended in the rig's reference colour space (each input image passed through its
camera's ``color_transform``, the affine map of
:meth:`toolkit.camera.Camera.apply_color_transform` without its rounding to 8 bits);
:func:`to_camera_colors` maps a render into a given camera's own colour response.

:class:`ViewTexturer` holds the per-frame set-up (the ray-casting scene, and in the box
of the projected mesh of every input camera the depth, rim-distance and silhouette
distance maps and the colour-corrected image) and renders any number of views;
:class:`ViewRays` keeps a view's undistorted pixel rays across frames;
:func:`render_free_view` is the one-shot function. Steps 2 to 5 run per sample ray in
compiled kernels (numba, on ``threads`` threads) that repeat the float32 arithmetic of
the NumPy formulation step for step (OpenCV's bilinear sampling, NumPy's row sums), so
the renders do not depend on the thread count.

Optionally (``float_textures``), the projected textures of the main cameras are aligned
to their weighted consensus by optical flow before blending (Floating Textures, Eisemann
et al. 2008, with OpenCV's DIS flow): it undoes misregistered textures, but on the
simulated studio the fitted meshes gain < 0.05 dB in a hidden camera for 0.1-0.3 s more
per view, so it is off by default. Measured there (docs/EXPERIMENTS.md,
bench/bench_freeview.py): the interior of a render of the fitted mesh is within 10 % of
the true surface's error, and most of that error is the shirt's 1.7 mm lines, a quarter
of a pixel at 512 px, which the simulator point-samples (aliased: no resampling kernel,
bicubic or a sharper Gaussian, reproduces them); the outline (where the fitted
silhouette misses the person's by a pixel) is the rest. The coverage alpha of the
supersampled outline is what gained there (+0.6 dB in the box).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numba
import numpy as np

from .camera import Camera, check_cameras, check_camera
from .checks import check_image, check_image_mask, check_int, check_mesh, check_nonnegative
from .mesh import face_normals
from .render import SilhouetteRenderer, projected_box, raycasting_scene
from .render.raster import _raster_band

__all__ = ["FreeViewRender", "ViewRays", "ViewTexturer", "render_free_view", "to_camera_colors", "rgba_image", "default_threads"]

#: A relative depth jump between 4-neighbours of an input camera's depth map above which
#: the pixel is a depth discontinuity (an arm in front of the torso).
_DISCONTINUITY_REL = 0.03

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


class _InputView(NamedTuple):
    camera: Camera
    offset: np.ndarray  # (2,) float: (u0, v0) of the crop in the camera's image [px]
    image: np.ndarray  # (hb, wb, 3) float32, reference colours, the crop
    depth: np.ndarray  # (hb, wb) float32 z-depth [m], inf off the mesh
    edge_px: np.ndarray  # (hb, wb) float32 distance to the nearest rim or discontinuity [px]
    mask: np.ndarray | None  # (hb, wb) bool observed silhouette
    outside_px: np.ndarray | None  # (hb, wb) float32 distance [px] outside the silhouette (0 inside)
    residual: np.ndarray | None  # (hb, wb) uint8 silhouette farther than hull_residual_px from the mesh's coverage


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


def _depth_aware_sample(image: np.ndarray, depth: np.ndarray, uv: np.ndarray, z: np.ndarray,
                        tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear colour at ``uv`` ``(k, 2)`` [px] from the footprint pixels whose depth
    agrees with ``z`` ``(k,)``: what the texturer samples (:func:`_footprint_at_loop`,
    :func:`_gather_at_loop`), one point at a time.

    Of the 2 x 2 pixels a bilinear sample interpolates, only those whose mesh depth is
    within ``tol`` of the point's own depth ``z`` contribute (renormalised): an
    occluder's pixels never bleed into the colour of a point beside its rim.

    Returns
    -------
    colour : (k, c) float32
    support : (k,) float32
        The bilinear weight of the agreeing pixels, in [0, 1]; 0 = occluded.
    """
    hb, wb = depth.shape
    img = np.ascontiguousarray(image, np.float32).reshape(hb * wb, -1)
    dep = np.ascontiguousarray(depth, np.float32).reshape(-1)
    f4 = np.float32
    col = np.zeros((len(uv), img.shape[1]), np.float32)
    support = np.zeros(len(uv), np.float32)
    for k, ((x, y), zk, tk) in enumerate(zip(np.asarray(uv, np.float32), np.asarray(z, np.float32),
                                             np.asarray(tol, np.float32))):
        i00, fx, fy, bits, support[k] = _footprint_at(dep, hb, wb, f4(x), f4(y), f4(zk), f4(tk))
        _gather_at(img, hb, wb, i00, fx, fy, bits, support[k], col[k])
    return col, support


def _project(cam: Camera, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel positions ``(k, 2)`` (distortion applied, as :meth:`Camera.project`) and
    camera z ``(k,)`` of world points ``(k, 3)``, written out for the hot path: no checks,
    no threaded BLAS (several times slower on a busy machine)."""
    R, t = cam.R.tolist(), cam.t.tolist()  # python floats keep float32 points float32
    x, y, z = (X[:, 0] * R[r][0] + X[:, 1] * R[r][1] + X[:, 2] * R[r][2] + t[r] for r in range(3))
    iz = 1.0 / np.where(z != 0, z, 1.0)
    x, y = x * iz, y * iz
    if cam.has_distortion:
        k1, k2, p1, p2, k3 = (float(c) for c in cam.dist)
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        xy2 = 2.0 * x * y
        x, y = x * radial + p1 * xy2 + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + p2 * xy2
    K = cam.K.tolist()
    return np.stack([K[0][0] * x + K[0][2], K[1][1] * y + K[1][2]], axis=1), z


# -- compiled per-sample kernels ---------------------------------------------------------
# The visual-hull trim is a handful of arithmetic per sample and input camera; as NumPy
# passes it was about a hundred short calls per view (20-60 k elements each), bound by
# the interpreter and the GIL. The loops below do the same float32 arithmetic in the
# same order (the projection as :func:`_project`, the bilinear sample as OpenCV's
# ``remap``: each lerp one fused multiply-add), so the renders are those of the NumPy
# passes; numba compiles them (plain functions kept for the tests, as in
# :mod:`toolkit.render.raster`).

def _camera_rows(cams: Sequence[Camera]) -> np.ndarray:
    """``(m, 24)`` float32 per camera: R (row-major, 9), t (3), distortion k1 k2 p1 p2 k3,
    fx, cx, fy, cy, ``width - 0.5``, ``height - 0.5``, 1 if it has distortion else 0: the
    values :func:`_project` rounds to float32, for :func:`_project_point_loop`."""
    rows = np.zeros((len(cams), 24), np.float64)
    for i, cam in enumerate(cams):
        rows[i, :9] = cam.R.ravel()
        rows[i, 9:12] = cam.t
        if cam.has_distortion:
            rows[i, 12:17] = np.asarray(cam.dist, np.float64).ravel()[:5]
            rows[i, 23] = 1.0
        rows[i, 17:21] = cam.K[0, 0], cam.K[0, 2], cam.K[1, 1], cam.K[1, 2]
        rows[i, 21:23] = cam.width - 0.5, cam.height - 0.5
    return rows.astype(np.float32)


def _crop_rows(views: Sequence[_InputView]) -> np.ndarray:
    """``(m, 9)`` float32 per input view: ``u0, v0`` of its crop [px], 1 if it has a
    silhouette else 0, the camera centre (3) [m], its focal length ``fx`` [px], the crop's
    height and width [px]."""
    return np.array([[*iv.offset, iv.mask is not None, *iv.camera.centre.astype(np.float32),
                      np.float32(iv.camera.K[0, 0]), *iv.depth.shape] for iv in views], np.float64).astype(np.float32)


def _project_point_loop(c: np.ndarray, i: int, x: Any, y: Any, z: Any) -> tuple[Any, Any, Any]:
    """:func:`_project` of one float32 point ``(x, y, z)`` in the camera of row ``i`` of
    ``c`` (:func:`_camera_rows`): pixel ``(u, v)`` and camera z, float32."""
    xc = x * c[i, 0] + y * c[i, 1] + z * c[i, 2] + c[i, 9]
    yc = x * c[i, 3] + y * c[i, 4] + z * c[i, 5] + c[i, 10]
    zc = x * c[i, 6] + y * c[i, 7] + z * c[i, 8] + c[i, 11]
    one = np.float32(1.0)
    iz = one / (zc if zc != 0 else one)
    xn, yn = xc * iz, yc * iz
    if c[i, 23] != 0:
        two = np.float32(2.0)
        r2 = xn * xn + yn * yn
        radial = one + r2 * (c[i, 12] + r2 * (c[i, 13] + r2 * c[i, 16]))
        xy2 = two * xn * yn
        xd = xn * radial + c[i, 14] * xy2 + c[i, 15] * (r2 + two * xn * xn)
        yd = yn * radial + c[i, 14] * (r2 + two * yn * yn) + c[i, 15] * xy2
        xn, yn = xd, yd
    return c[i, 17] * xn + c[i, 18], c[i, 19] * yn + c[i, 20], zc


def _lerp_loop(a: Any, b: Any, f: Any) -> Any:
    """``a + f (b - a)`` in float32 with one rounding of ``f (b - a) + a`` (a fused
    multiply-add, as OpenCV's remap computes it; exact products in float64)."""
    return np.float32(np.float64(f) * np.float64(np.float32(b - a)) + np.float64(a))


def _bilinear_at_loop(img: np.ndarray, start: int, hb: int, wb: int, x: Any, y: Any) -> Any:
    """``cv2.remap`` (bilinear, borders replicated) of the ``(hb, wb)`` float32 image stored
    flat (row-major) from ``img[start]`` at ``(x, y)`` [px], float32."""
    fx, fy = np.floor(x), np.floor(y)
    ax, ay = x - fx, y - fy
    ix, iy = int(fx), int(fy)
    x0, x1 = min(max(ix, 0), wb - 1), min(max(ix + 1, 0), wb - 1)
    y0, y1 = min(max(iy, 0), hb - 1), min(max(iy + 1, 0), hb - 1)
    r0, r1 = start + y0 * wb, start + y1 * wb
    top = _lerp(img[r0 + x0], img[r0 + x1], ax)
    bottom = _lerp(img[r1 + x0], img[r1 + x1], ax)
    return _lerp(top, bottom, ay)


def _outside_loop(c: np.ndarray, crops: np.ndarray, i: int, maps: np.ndarray, starts: np.ndarray, hull_px: Any,
                  u: Any, v: Any, z: Any) -> bool:
    """Whether a point at ``(u, v)`` [px], depth ``z`` in camera ``i`` (rows of
    :func:`_camera_rows` and :func:`_crop_rows`) lies more than ``hull_px`` outside its
    observed silhouette, whose signed distances are stored flat in ``maps`` from
    ``starts[i]`` (a point that projects outside the image or behind the camera is not
    constrained by it)."""
    hb, wb = int(crops[i, 7]), int(crops[i, 8])
    lu = u - crops[i, 0]
    lv = v - crops[i, 1]
    if lu >= 0 and lu <= wb - 1 and lv >= 0 and lv <= hb - 1:
        return _bilinear_at(maps, starts[i], hb, wb, lu, lv) > hull_px
    return u >= -0.5 and u <= c[i, 21] and v >= -0.5 and v <= c[i, 22] and z > 0


def _hull_trim_loop(o: np.ndarray, d: np.ndarray, t: np.ndarray, cams: np.ndarray, crops: np.ndarray,
                    hull: np.ndarray, maps: np.ndarray, starts: np.ndarray, hull_px: Any, steps: np.ndarray,
                    lo: int, hi: int, X: np.ndarray, uv: np.ndarray, z: np.ndarray, moved: np.ndarray,
                    keep: np.ndarray) -> None:
    """The visual-hull trim of :meth:`ViewTexturer._hull_trim` for the hits ``lo..hi - 1``
    of ``o + t d``: fills their points ``X`` ``(n, 3)``, projections ``uv`` ``(m, n, 2)``
    and ``z`` ``(m, n)`` in every camera, ``moved`` ``(n,)`` and ``keep`` ``(n,)``.
    ``hull`` ``(m,)`` marks the cameras with a silhouette to trim by (:func:`_outside_loop`)."""
    m = cams.shape[0]
    for k in range(lo, hi):
        for a in range(3):
            X[k, a] = np.float32(o[a] + np.float64(d[k, a] * t[k]))
        out = -1  # the camera that puts the point outside
        for i in range(m):
            pu, pv, pz = _project_point(cams, i, X[k, 0], X[k, 1], X[k, 2])
            uv[i, k, 0], uv[i, k, 1], z[i, k] = pu, pv, pz
            if hull[i] and out < 0 and _outside(cams, crops, i, maps, starts, hull_px, pu, pv, pz):
                out = i
        moved[k] = 0
        keep[k] = True
        if out < 0:
            continue
        found = -1
        for j in range(steps.shape[0]):
            px, py, pz = X[k, 0] + d[k, 0] * steps[j], X[k, 1] + d[k, 1] * steps[j], X[k, 2] + d[k, 2] * steps[j]
            inside = True
            # the camera that rejected the last step first: it mostly rejects the next too
            for q in range(m):
                i = out if q == 0 else (q - 1 if q - 1 < out else q)
                if hull[i]:
                    qu, qv, qz = _project_point(cams, i, px, py, pz)
                    if _outside(cams, crops, i, maps, starts, hull_px, qu, qv, qz):
                        inside = False
                        out = i
                        break
            if inside:
                found = j
                X[k, 0], X[k, 1], X[k, 2] = px, py, pz
                break
        if found < 0:
            keep[k] = False
            continue
        moved[k] = steps[found]
        for i in range(m):
            pu, pv, pz = _project_point(cams, i, X[k, 0], X[k, 1], X[k, 2])
            uv[i, k, 0], uv[i, k, 1], z[i, k] = pu, pv, pz


def _hull_grow_loop(o: np.ndarray, d: np.ndarray, t0: np.ndarray, steps: np.ndarray, cams: np.ndarray,
                    crops: np.ndarray, hull: np.ndarray, maps: np.ndarray, starts: np.ndarray, residual: np.ndarray,
                    inside_px: Any, masks: Any, images: Any, k: int, lo: int, hi: int, t_out: np.ndarray,
                    col: np.ndarray) -> None:
    """The visual-hull growth of :meth:`ViewTexturer._grow` for the rays ``lo..hi - 1`` of
    ``o + t d``: ``t_out[r]`` is the first ``t = t0[r] + steps[j]`` whose point lies at
    least ``inside_px`` inside every silhouette (of the cameras ``hull`` marks) and, to the
    nearest pixel, on the ``residual`` of at least one of them (stored flat as ``maps``,
    from ``starts``), inf if none; ``col[r]`` its colour ``(3,)``: the ULR blend
    (:func:`_blend_row_loop`, ``k`` cameras, the angle penalty alone) of the cameras whose
    residual holds the point, each sampled bilinearly from the taps on its silhouette."""
    m = cams.shape[0]
    pen = np.empty(m, np.float32)
    ones = np.ones(m, np.float32)
    w = np.empty(m, np.float32)
    scratch = np.empty(m, np.float32)
    cc = np.zeros((m, 3), np.float32)
    last = 0  # the camera that rejected the last point: it mostly rejects the next too
    for r in range(lo, hi):
        t_out[r] = np.inf
        col[r, 0] = col[r, 1] = col[r, 2] = 0.0
        for j in range(steps.shape[0]):
            t = t0[r] + steps[j]
            if not t > 0:
                continue
            px = np.float32(o[0] + np.float64(d[r, 0] * t))
            py = np.float32(o[1] + np.float64(d[r, 1] * t))
            pz = np.float32(o[2] + np.float64(d[r, 2] * t))
            inside = True
            seen = False  # on some camera's residual
            for q in range(m):
                i = last if q == 0 else (q - 1 if q - 1 < last else q)
                if not hull[i]:
                    continue
                qu, qv, qz = _project_point(cams, i, px, py, pz)
                if _outside(cams, crops, i, maps, starts, -inside_px, qu, qv, qz):
                    inside = False
                    last = i
                    break
                if not seen:
                    seen = _on_residual(residual, starts[i], int(crops[i, 7]), int(crops[i, 8]), qu - crops[i, 0],
                                        qv - crops[i, 1])
            if not (inside and seen):
                continue
            # the point's colour from the cameras whose residual holds it
            for i in range(m):
                pen[i] = np.inf
                if not hull[i]:
                    continue
                qu, qv, qz = _project_point(cams, i, px, py, pz)
                hb, wb = int(crops[i, 7]), int(crops[i, 8])
                lu, lv = qu - crops[i, 0], qv - crops[i, 1]
                if not _on_residual(residual, starts[i], hb, wb, lu, lv):
                    continue
                # the silhouette's taps of the bilinear sample, renormalised
                i00, fx, fy = _tap_base(hb, wb, lu, lv)
                msk, img = masks[i], images[i]
                sw = 0.0
                c0 = c1 = c2 = 0.0
                for q in range(4):
                    ti = _tap_index(i00, q, hb, wb)
                    if msk[ti]:
                        wq = _tap_weight(fx, fy, q)
                        sw += wq
                        c0 += wq * img[ti, 0]
                        c1 += wq * img[ti, 1]
                        c2 += wq * img[ti, 2]
                if not sw > 0:
                    continue
                cc[i, 0], cc[i, 1], cc[i, 2] = c0 / sw, c1 / sw, c2 / sw
                tx, ty, tz = crops[i, 3] - px, crops[i, 4] - py, crops[i, 5] - pz
                dc = np.sqrt(tx * tx + ty * ty + tz * tz)
                dot = -(d[r, 0] * tx + d[r, 1] * ty + d[r, 2] * tz) / dc
                pen[i] = np.arccos(min(max(dot, np.float32(-1.0)), np.float32(1.0)))
            t_out[r] = t
            _blend_row(pen, ones, k, w, scratch)
            for i in range(m):
                if w[i] > 0:
                    for ch in range(3):
                        col[r, ch] += w[i] * cc[i, ch]
            break


def _pairwise_sum_loop(a: np.ndarray, lo: int, n: int) -> Any:
    """``a[lo:lo + n].sum()`` in float32 in NumPy's order (pairwise, 8 accumulators) for
    ``n <= 128``."""
    if n < 8:
        r = np.float32(0.0)
        for i in range(lo, lo + n):
            r += a[i]
        return r
    if n <= 128:
        r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
        r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
        i = 8
        while i < n - n % 8:
            r0 += a[lo + i]
            r1 += a[lo + i + 1]
            r2 += a[lo + i + 2]
            r3 += a[lo + i + 3]
            r4 += a[lo + i + 4]
            r5 += a[lo + i + 5]
            r6 += a[lo + i + 6]
            r7 += a[lo + i + 7]
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += a[lo + i]
            i += 1
        return res
    # NumPy splits longer sums in halves; no rig has more than 128 cameras: a plain sum
    r = np.float32(0.0)
    for i in range(lo, lo + n):
        r += a[i]
    return r


def _footprint_at_loop(depth: np.ndarray, hb: int, wb: int, x: Any, y: Any, z: Any, tol: Any
                       ) -> tuple[int, float, float, int, Any]:
    """:func:`_footprint` of one point at ``(x, y)`` [px] of the ``(hb, wb)`` depth map
    ``depth`` (flat), at depth ``z`` with tolerance ``tol`` (float32): the flat index of
    the top-left tap, the fractions ``fx, fy`` (float64), a bit per tap whose depth
    agrees (:func:`_tap_weight_loop`) and the support (float32)."""
    i00, fx, fy = _tap_base(hb, wb, x, y)
    bits = 0
    support = np.float32(0.0)
    for j in range(4):
        if abs(depth[_tap_index(i00, j, hb, wb)] - z) <= tol:
            bits |= 1 << j
            support = np.float32(np.float64(support) + _tap_weight(fx, fy, j))
        else:
            support = np.float32(np.float64(support) + 0.0)
    return i00, fx, fy, bits, support


def _tap_base_loop(hb: int, wb: int, x: Any, y: Any) -> tuple[int, float, float]:
    """The bilinear sample at ``(x, y)`` [px] of an ``(hb, wb)`` image, clamped to it: the
    flat index of its top-left tap and the fractions ``fx, fy`` (float64)."""
    x = min(max(x, np.float32(0.0)), np.float32(wb - 1))
    y = min(max(y, np.float32(0.0)), np.float32(hb - 1))
    u0 = min(int(x), max(wb - 2, 0))
    v0 = min(int(y), max(hb - 2, 0))
    return v0 * wb + u0, np.float64(x) - u0, np.float64(y) - v0


def _on_residual_loop(residual: np.ndarray, start: int, hb: int, wb: int, x: Any, y: Any) -> bool:
    """Whether ``(x, y)`` [px], to the nearest pixel, lies on a camera's ``(hb, wb)``
    residual (stored flat from ``start`` in ``residual``)."""
    ru, rv = int(np.rint(x)), int(np.rint(y))
    return ru >= 0 and ru < wb and rv >= 0 and rv < hb and residual[start + rv * wb + ru] != 0


def _tap_index_loop(i00: int, j: int, hb: int, wb: int) -> int:
    """The flat index of bilinear tap ``j`` (0 top-left, 1 top-right, 2 bottom-left, 3
    bottom-right) of :func:`_footprint_at_loop`."""
    du = 1 if wb > 1 else 0
    dv = wb if hb > 1 else 0
    return i00 + (du if j & 1 else 0) + (dv if j & 2 else 0)


def _tap_weight_loop(fx: float, fy: float, j: int) -> float:
    """The bilinear weight (float64) of tap ``j`` at fractions ``fx, fy``."""
    wx = fx if j & 1 else 1 - fx
    wy = fy if j & 2 else 1 - fy
    return wx * wy


def _gather_at_loop(img: np.ndarray, hb: int, wb: int, i00: int, fx: float, fy: float, bits: int, support: Any,
                    out: np.ndarray) -> None:
    """The depth-aware colour ``out`` ``(c,)`` float32 of the taps of
    :func:`_footprint_at_loop` in ``img`` ``(hb * wb, c)`` float32: the agreeing taps'
    bilinear weights, renormalised by ``support``."""
    div = max(support, np.float32(1e-12))
    for ch in range(img.shape[1]):
        c = np.float32(0.0)
        for j in range(4):
            wj = _tap_weight(fx, fy, j) if bits & (1 << j) else 0.0
            c = np.float32(np.float64(c) + wj * np.float64(img[_tap_index(i00, j, hb, wb), ch]))
        out[ch] = c / div


def _blend_row_loop(pen: np.ndarray, edge: np.ndarray, k: int, w: np.ndarray, scratch: np.ndarray) -> None:
    """:meth:`ViewTexturer._blend` of one sample: the ULR weights ``w`` ``(m,)`` float32
    from the penalties ``pen`` ``(m,)`` (inf = not visible) and rim ramps ``edge``;
    ``scratch`` is ``(m,)`` float32 work space."""
    m = pen.shape[0]
    kk = min(k, m)
    thresh = np.float32(np.inf)
    if kk < m:
        scratch[:] = pen
        scratch.sort()
        thresh = scratch[kk]
    one = np.float32(1.0)
    for i in range(m):
        p = pen[i]
        if np.isfinite(p):
            ramp = one - p / thresh if np.isfinite(thresh) else one
            w[i] = max(ramp, np.float32(0.0)) / (p + np.float32(1e-6))
        else:
            w[i] = 0.0
    if not _pairwise_sum(w, 0, m) > 0:
        # the (k+1)-th itself gets 0; a tie at the threshold would give an all-zero row
        best = 0
        for i in range(1, m):
            if pen[i] < pen[best]:
                best = i
        w[best] = 1.0 if np.isfinite(pen[best]) else 0.0
    for i in range(m):
        scratch[i] = w[i] * edge[i]
    if _pairwise_sum(scratch, 0, m) > np.float32(1e-9) * max(_pairwise_sum(w, 0, m), np.float32(1e-30)):
        w[:] = scratch
    s = _pairwise_sum(w, 0, m)
    for i in range(m):
        w[i] = w[i] / s if s > 0 else np.float32(0.0)


def _blend_loop(pen: np.ndarray, edge: np.ndarray, k: int, W: np.ndarray) -> None:
    """:func:`_blend_row_loop` of every row of ``pen``, ``edge`` ``(n, m)`` into ``W``."""
    scratch = np.empty(pen.shape[1], np.float32)
    for r in range(pen.shape[0]):
        _blend_row(pen[r], edge[r], k, W[r], scratch)


def _texture_loop(X: np.ndarray, N: np.ndarray, to_view: np.ndarray, foot: np.ndarray, moved: np.ndarray,
                  uv: np.ndarray, z: np.ndarray, cams: np.ndarray, crops: np.ndarray, depths: Any, edges: Any,
                  masks: Any, images: Any, params: np.ndarray, k: int, lo: int, hi: int,
                  W: np.ndarray, col: np.ndarray, colours: np.ndarray, keep_colours: bool) -> None:
    """Visibility, ULR weights and blended colour of the samples ``lo..hi - 1``
    (:meth:`ViewTexturer._texture`): fills ``W`` ``(n, m)``, ``col`` ``(n, 3)`` and, with
    ``keep_colours``, each camera's colour ``colours`` ``(n, m, 3)`` where it is blended.

    ``cams``, ``crops`` are :func:`_camera_rows`, :func:`_crop_rows`; ``depths``, ``edges``,
    ``masks`` (tuples) each camera's crops of the depth, rim distance and silhouette, flat,
    ``images`` its colours ``(hb * wb, 3)``; ``params``: depth tolerance [m], resolution
    weight, rim ramp width [px] (0: off). Camera by camera (each crop fetched once), then
    sample by sample for the weights, then camera by camera for the colours (summed in
    camera order, as NumPy's per-camera passes did)."""
    m = cams.shape[0]
    n = hi - lo
    # per camera and sample (camera-major: the first pass writes rows)
    pen = np.full((m, n), np.inf, np.float32)
    edge = np.ones((m, n), np.float32)
    sup = np.zeros((m, n), np.float32)
    tap = np.zeros((m, n), np.int64)
    frac = np.zeros((m, n, 2), np.float64)
    bits = np.zeros((m, n), np.uint8)
    dtol, resw, ramp_px = params[0], params[1], params[2]
    for i in range(m):
        depth, ed, msk = depths[i], edges[i], masks[i]
        hb, wb = int(crops[i, 7]), int(crops[i, 8])
        cx, cy, cz, f = crops[i, 3], crops[i, 4], crops[i, 5], crops[i, 6]
        umax, vmax = cams[i, 21], cams[i, 22]
        u0, v0, has_mask = crops[i, 0], crops[i, 1], crops[i, 2] != 0
        for s in range(lo, hi):
            r = s - lo
            tx, ty, tz = cx - X[s, 0], cy - X[s, 1], cz - X[s, 2]
            cos = N[s, 0] * tx + N[s, 1] * ty + N[s, 2] * tz
            u, v, zz = uv[i, s, 0], uv[i, s, 1], z[i, s]
            if not (u >= -0.5 and u <= umax and v >= -0.5 and v <= vmax and cos > 0 and zz > 0):
                continue
            lu = u - u0
            lv = v - v0
            if has_mask:
                ru, rv = int(np.rint(lu)), int(np.rint(lv))
                if not (ru >= 0 and ru < wb and rv >= 0 and rv < hb and msk[rv * wb + ru]):
                    continue
            dc = np.sqrt(tx * tx + ty * ty + tz * tz)
            tx, ty, tz = tx / dc, ty / dc, tz / dc
            cc = max(cos / dc, np.float32(0.1))
            tol = dtol + np.float32(0.005) * zz + np.float32(1.5) * zz / f / cc + moved[s]
            i00, fx, fy, b, support = _footprint_at(depth, hb, wb, lu, lv, zz, tol)
            if not support >= 0.25:
                continue
            dot = to_view[s, 0] * tx + to_view[s, 1] * ty + to_view[s, 2] * tz
            ang = np.arccos(min(max(dot, np.float32(-1.0)), np.float32(1.0)))
            res = max(np.float32(0.0), dc / f - foot[s]) / foot[s]
            pen[i, r] = ang + resw * res
            if ramp_px > 0:
                edge[i, r] = min(np.float32(1.0), _bilinear_at(ed, 0, hb, wb, lu, lv) / ramp_px)
            sup[i, r] = support
            tap[i, r] = i00
            frac[i, r, 0], frac[i, r, 1] = fx, fy
            bits[i, r] = b
    scratch = np.empty(m, np.float32)
    p_row = np.empty(m, np.float32)
    e_row = np.empty(m, np.float32)
    c3 = np.empty(3, np.float32)
    for s in range(lo, hi):
        for i in range(m):
            p_row[i], e_row[i] = pen[i, s - lo], edge[i, s - lo]
        _blend_row(p_row, e_row, k, W[s], scratch)
        col[s, 0] = col[s, 1] = col[s, 2] = 0.0
    for i in range(m):
        img = images[i]
        hb, wb = int(crops[i, 7]), int(crops[i, 8])
        for s in range(lo, hi):
            wi = W[s, i]
            if not wi > 0:
                continue
            r = s - lo
            _gather_at(img, hb, wb, tap[i, r], frac[i, r, 0], frac[i, r, 1], bits[i, r], sup[i, r], c3)
            for ch in range(3):
                col[s, ch] += wi * c3[ch]
                if keep_colours:
                    colours[s, i, ch] = c3[ch]


#: The compiled kernels; the small helpers are inlined into them at numba's IR level.
_project_point = numba.njit(cache=True, nogil=True, inline="always")(_project_point_loop)
_lerp = numba.njit(cache=True, nogil=True, inline="always")(_lerp_loop)
_bilinear_at = numba.njit(cache=True, nogil=True, inline="always")(_bilinear_at_loop)
_outside = numba.njit(cache=True, nogil=True, inline="always")(_outside_loop)
_footprint_at = numba.njit(cache=True, nogil=True, inline="always")(_footprint_at_loop)
_tap_base = numba.njit(cache=True, nogil=True, inline="always")(_tap_base_loop)
_on_residual = numba.njit(cache=True, nogil=True, inline="always")(_on_residual_loop)
_tap_index = numba.njit(cache=True, nogil=True, inline="always")(_tap_index_loop)
_tap_weight = numba.njit(cache=True, nogil=True, inline="always")(_tap_weight_loop)
_gather_at = numba.njit(cache=True, nogil=True, inline="always")(_gather_at_loop)
_pairwise_sum = numba.njit(cache=True, nogil=True)(_pairwise_sum_loop)
_blend_row = numba.njit(cache=True, nogil=True)(_blend_row_loop)
_blend_kernel = numba.njit(cache=True, nogil=True)(_blend_loop)
_hull_trim_kernel = numba.njit(cache=True, nogil=True)(_hull_trim_loop)
_texture_kernel = numba.njit(cache=True, nogil=True)(_texture_loop)
_hull_grow_kernel = numba.njit(cache=True, nogil=True)(_hull_grow_loop)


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
                 moved: np.ndarray, uv: np.ndarray, z: np.ndarray, *, keep_colours: bool = False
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
        colours : (n, 3) float32
            The blended colours.
        per_camera : (n, n_cam, 3) float32 or None
            With ``keep_colours``, each camera's depth-aware colour where it is blended.
        """
        n, m = len(X), len(self._views)
        W = np.zeros((n, m), np.float32)
        col = np.zeros((n, 3), np.float32)
        per_camera = np.zeros((n, m, 3) if keep_colours else (0, m, 3), np.float32)
        params = np.array([self.depth_tol_m, self.resolution_weight, self.edge_px], np.float32)
        depths, edges, masks, images = self._flat
        X, N = np.ascontiguousarray(X, np.float32), np.ascontiguousarray(N, np.float32)
        to_view = np.ascontiguousarray(to_view, np.float32)
        foot_view, moved = np.ascontiguousarray(foot_view, np.float32), np.ascontiguousarray(moved, np.float32)
        uv, z = np.ascontiguousarray(uv, np.float32), np.ascontiguousarray(z, np.float32)

        def part(r: tuple[int, int]) -> None:
            _texture_kernel(X, N, to_view, foot_view, moved, uv, z, self._cam_rows, self._crops, depths, edges,
                            masks, images, params, self.k, r[0], r[1], W, col, per_camera, keep_colours)

        self._map(part, _chunks(n, self.threads))
        return W, col, per_camera if keep_colours else None

    def _blend(self, pen: np.ndarray, edge: np.ndarray) -> np.ndarray:
        """ULR weights ``(n, n_cam)`` float32 from penalties (inf = invisible) and rim ramps
        ``(n, n_cam)``, normalised per row (:func:`_blend_row_loop`)."""
        pen = np.ascontiguousarray(pen, np.float32)
        W = np.zeros(pen.shape, np.float32)
        _blend_kernel(pen, np.ascontiguousarray(edge, np.float32), self.k, W)
        return W

    def surface_colours(self, X: Any, N: Any) -> tuple[np.ndarray, np.ndarray]:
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
        colours : (n, 3) float32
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
                W, col, colours = self._texture(smp.X, smp.N, to_view, d_view / np.float32(view.K[0, 0]), smp.moved,
                                                smp.uv, smp.z, keep_colours=self.float_textures)
                if colours is not None:
                    per_camera = []
                    for i in range(W.shape[1]):
                        rows = np.flatnonzero(W[:, i] > 0)
                        per_camera.append((rows, colours[rows, i], W[rows, i]))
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


def _floating_textures(image: np.ndarray, smp: _Samples, per_camera: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                       box: tuple[int, int, int, int], width: int, *, max_cameras: int = 3,
                       min_share: float = 0.02) -> np.ndarray:
    """Floating Textures (Eisemann et al. 2008): the projective texture of each of the
    ``max_cameras`` cameras with the largest share of the box is warped towards the
    weighted consensus of all of them before blending.

    ``T_i`` is camera ``i``'s texture alone in the view (its colours where it is blended,
    the blended ``image`` elsewhere, so the flow sees no holes), ``w_j(x)`` the blending
    weights renormalised over these cameras, and ``f_ij`` the optical flow (OpenCV's DIS)
    with ``T_j(x) ~ T_i(x + f_ij(x))``. The warped texture is
    ``T_i'(x) = T_i(x + sum_j w_j(x) f_ij(x))`` and the result
    ``image + sum_i W_i(x) (T_i' - T_i)``: cameras left out keep their unwarped share.

    Parameters
    ----------
    image : (hb, wb, 3) float32
        The blended render inside ``box``.
    smp, per_camera
        The view's samples and, per input camera, the samples it is blended at, its colours
        ``(r, 3)`` and weights ``(r,)`` there.
    box : (u0, u1, v0, v1)
    width : int
        The view's width [px] (``smp.pix`` are flat indices in it).

    Returns
    -------
    (hb, wb, 3) float32
    """
    u0, u1, v0, v1 = box
    hb, wb = v1 - v0, u1 - u0
    vy, ux = np.divmod(smp.pix, width)
    local = (vy - v0) * wb + (ux - u0)
    cover = np.bincount(local, weights=smp.weight, minlength=hb * wb)
    share: list[float] = []
    tex: list[np.ndarray | None] = []
    wimg: list[np.ndarray | None] = []
    for rows, c, wi in per_camera:
        if rows.size == 0:
            share.append(0.0)
            tex.append(None)
            wimg.append(None)
            continue
        lw = smp.weight[rows] * wi
        pix = local[rows]
        wsum = np.bincount(pix, weights=lw, minlength=hb * wb)
        t = np.stack([np.bincount(pix, weights=lw * c[:, ch], minlength=hb * wb) for ch in range(3)],
                     axis=1).astype(np.float64)
        has = wsum > 0
        t[has] /= wsum[has, None]
        t[~has] = image.reshape(-1, 3)[~has]
        tex.append(t.reshape(hb, wb, 3).astype(np.float32))
        wimg.append(np.divide(wsum, cover, out=np.zeros_like(wsum), where=cover > 0).reshape(hb, wb).astype(np.float32))
        share.append(float(lw.sum()))
    total = sum(share)
    order = [i for i in np.argsort(share)[::-1][:max_cameras] if total > 0 and share[i] >= min_share * total]
    if len(order) < 2:
        return image
    grey = {i: cv2.cvtColor(np.clip(np.rint(tex[i]), 0, 255).astype(np.uint8), cv2.COLOR_RGB2GRAY) for i in order}
    wsel = sum(wimg[i] for i in order)
    norm = {i: np.divide(wimg[i], wsel, out=np.zeros_like(wsel), where=wsel > 0) for i in order}
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)  # type: ignore[attr-defined]
    flows = {}
    for i in order:
        for j in order:
            if i != j:
                flows[i, j] = dis.calc(grey[j], grey[i], None)  # T_j(x) ~ T_i(x + f_ij(x))
    gx, gy = np.meshgrid(np.arange(wb, dtype=np.float32), np.arange(hb, dtype=np.float32))
    out = image.copy()
    for i in order:
        D = np.zeros((hb, wb, 2), np.float32)
        for j in order:
            if j != i:
                D += norm[j][..., None] * flows[i, j]
        warped = cv2.remap(tex[i], gx + D[..., 0], gy + D[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        out += wimg[i][..., None] * (warped - tex[i])
    return out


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
