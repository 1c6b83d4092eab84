"""A static normal-displacement layer fitted to the silhouette outlines of the key frames.

Beyond the paper (issue 13): the FFD of Sect. 6.2 widens and narrows each segment along
its bone with four curves, which cannot follow a body the template was not made from
(a flatter chest, a rounder shoulder, a calf). This fit uses the model's
``BodyShape.displacements`` (a per-vertex displacement along the template's outward
normal, carried by the segments) and sets it, once for the whole take, from the K key
frames of the spatio-temporal fit:

1. In every key frame and camera, the *rim vertices* of the posed model are found as in
   the refinement's rim term (:func:`toolkit.refine.rim.rim_cameras`): vertices the camera
   sees at a grazing angle on the outline of the model's own silhouette. There the
   image's outline measures the surface's error along the normal: the vertex should be
   ``r = d_image - d_model`` pixels further in (the signed distances to the image's and
   to the model's outlines at the vertex's projection), i.e. ``-r * z / f`` metres along
   its normal (``z`` its depth, ``f`` the focal length at the level used, divided by the
   normal's share across the viewing ray).
2. The measurements of a vertex over all frames and cameras are averaged (the static
   part of the body; pose errors and the dynamic detail of single frames average out).
3. The layer solves the sparse least-squares problem
   ``min_d sum_i w_i (d_i - t_i)^2 + lambda |L d|^2 + mu |d|^2`` with ``t`` the measured
   targets (current layer plus the averaged correction), ``w_i`` the number of
   measurements of vertex ``i`` (clipped), ``L`` the umbrella Laplacian of the template
   (:func:`toolkit.laplacian.umbrella_laplacian`; per segment, since the segments are
   separate surfaces): vertices no camera measures follow their neighbours.
4. Repeated ``rounds`` times (the rim moves with the surface), each step damped.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import check_pose
from ..checks import check_int, check_nonnegative, check_positive
from ..laplacian import umbrella_laplacian
from ..mesh import per_vertex_normals
from ..refine.rim import rim_cameras
from ..render import vertex_visibility
from ..silhouette import distance_fields, signed_distance
from .energy import SilhouetteEnergy
from .shape_block import replace_shape

__all__ = ["SurfaceOffsetFit", "fit_surface_offsets"]


class SurfaceOffsetFit(NamedTuple):
    """Result of :func:`fit_surface_offsets`.

    Attributes
    ----------
    shape : BodyShape
        With the fitted ``displacements`` (n,) [m].
    xor_px : (rounds + 1,) float64
        Sum of EF over the frames before the first round and after each round.
    measured : (n,) int64
        How many (frame, camera) rim measurements each vertex had in the last round.
    """

    shape: BodyShape
    xor_px: np.ndarray
    measured: np.ndarray


def _rim_corrections(model: BodyModel, shape: BodyShape, pose: np.ndarray, energy: SilhouetteEnergy, level: int,
                     rim_cos: float, rim_max_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex the sum of the measured corrections along the displacement direction
    [m] over the cameras, and their count (one frame)."""
    posed = model.evaluate(shape, pose)
    V, F = np.asarray(posed.V), model.faces
    lev = energy.level(level)
    cams = list(lev.cameras)
    N = per_vertex_normals(V, F, degenerate="zero")
    occ = vertex_visibility(V, F, cams)
    sils = energy.render(V, F, level=level)
    img_sdf = [signed_distance(distance_fields(m)) for m in lev.masks]
    mod_sdf = [signed_distance(distance_fields(s)) for s in sils]
    rims = rim_cameras(V, N, cams, img_sdf, occ, model_sdfs=mod_sdf, rim_cos=rim_cos, rim_max_px=rim_max_px)
    # the displacement direction: the template's rest normal carried by its segment
    Q = posed.segment_transforms[model.vertex_segment, :3, :3]
    D = np.einsum("nij,nj->ni", Q, model.rest_normals)
    tot = np.zeros(len(V))
    cnt = np.zeros(len(V), np.int64)
    for i, cam in enumerate(cams):
        sel = np.flatnonzero(rims.rim[i])
        if not sel.size:
            continue
        z = cam.depth(V[sel])
        f = 0.5 * (cam.K[0, 0] + cam.K[1, 1])
        ray = V[sel] - cam.centre
        ray /= np.linalg.norm(ray, axis=1, keepdims=True)
        across = np.sqrt(np.clip(1.0 - np.einsum("ij,ij->i", D[sel], ray) ** 2, 0.0, 1.0))
        r = rims.distance_px[i, sel] - rims.target_px[i, sel]
        tot[sel] += -r * z / f / np.maximum(across, 0.5)
        cnt[sel] += 1
    return tot, cnt


def fit_surface_offsets(
    model: BodyModel,
    shape: BodyShape,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    *,
    level: int = 0,
    rounds: int = 3,
    smoothness: float = 4.0,
    damping: float = 0.02,
    max_m: float = 0.04,
    step: float = 0.8,
    rim_cos: float = 0.5,
    rim_max_px: float = 4.0,
) -> SurfaceOffsetFit:
    """Fit the static normal-displacement layer to the key frames' outlines (module docstring).

    Parameters
    ----------
    model : BodyModel
    shape : BodyShape
        The current shape (its displacements, if any, are the start).
    poses : sequence of (35,) float
        The key frames' poses (held).
    energies : sequence of SilhouetteEnergy
        Their energies, same order.
    level : int
        Pyramid level of the measurements.
    rounds : int
        Measure-and-solve rounds (>= 1).
    smoothness : float
        ``lambda`` of the Laplacian term (relative to one measurement's weight).
    damping : float
        ``mu``, the pull of every vertex towards zero displacement.
    max_m : float
        Largest displacement either way [m].
    step : float
        Fraction of each round's correction applied (in (0, 1]).
    rim_cos, rim_max_px
        The rim test (:func:`toolkit.refine.rim.rim_cameras`), ``rim_max_px`` at ``level``.

    Returns
    -------
    SurfaceOffsetFit
    """
    if len(poses) != len(energies) or not energies:
        raise ValueError(f"poses and energies must be non-empty and of equal length, got {len(poses)} and {len(energies)}")
    P = [check_pose(p, name="poses") for p in poses]
    rounds = check_int(rounds, name="rounds", minimum=1)
    lam = check_nonnegative(smoothness, name="smoothness")
    mu = check_positive(damping, name="damping")
    lim = check_positive(max_m, name="max_m")
    stp = check_positive(step, name="step")
    n = model.n_vertices
    L = umbrella_laplacian(model.faces, n)
    LtL = (L.T @ L).tocsc()
    d = np.zeros(n) if shape.displacements is None else np.array(shape.displacements, dtype=float)

    def ef(s: BodyShape) -> float:
        return float(sum(e.xor(model.evaluate(s, p).V, model.faces, level=level).total for p, e in zip(P, energies)))

    hist = [ef(shape)]
    cnt = np.zeros(n, np.int64)
    for _ in range(rounds):
        tot = np.zeros(n)
        cnt = np.zeros(n, np.int64)
        for p, e in zip(P, energies):
            t, c = _rim_corrections(model, shape, p, e, level, rim_cos, rim_max_px)
            tot += t
            cnt += c
        w = np.minimum(cnt, 4).astype(float)
        corr = np.where(cnt > 0, tot / np.maximum(cnt, 1), 0.0)
        target = d + stp * corr
        A = (sp.diags(w + mu) + lam * LtL).tocsc()
        d_new = spla.spsolve(A, w * target + mu * 0.0)
        d_new = np.clip(d_new, -lim, lim)
        trial = replace_shape(shape, displacements=d_new)
        x = ef(trial)
        if x > hist[-1]:
            break
        d, shape = d_new, trial
        hist.append(x)
    return SurfaceOffsetFit(shape, np.array(hist), cnt)
