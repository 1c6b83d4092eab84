"""The per-sample work of a free-viewpoint render, compiled (steps 2 to 5 of :mod:`toolkit.freeview`).

Projection into the input cameras, the visual-hull trim and growth along a view ray, the
depth-aware bilinear footprint of a point in an input image, the ULR blending weights and
the texture gather, as numba kernels over float32 arrays, with the plain Python functions
they are compiled from (``*_loop``) kept for the tests. :func:`_project` and
:func:`_depth_aware_sample` are the NumPy formulation the kernels repeat step for step.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numba
import numpy as np

from ..camera import Camera
from .input_views import _InputView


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
    color : (k, c) float32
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
                  W: np.ndarray, col: np.ndarray, colors: np.ndarray, keep_colors: bool) -> None:
    """Visibility, ULR weights and blended colour of the samples ``lo..hi - 1``
    (:meth:`ViewTexturer._texture`): fills ``W`` ``(n, m)``, ``col`` ``(n, 3)`` and, with
    ``keep_colors``, each camera's colour ``colours`` ``(n, m, 3)`` where it is blended.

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
                if keep_colors:
                    colors[s, i, ch] = c3[ch]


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
