"""Floating Textures (Eisemann et al. 2008): projective textures aligned by optical flow before blending.

The option ``float_textures`` of :class:`~toolkit.freeview.texturer.ViewTexturer`; off by
default (docs/EXPERIMENTS.md: +0.02-0.04 dB on the simulated studio for half as much CPU again).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from .texturer import _Samples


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
