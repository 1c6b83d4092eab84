"""Dynamic shape refinement of one frame and of a sequence (Sect. 7).

Per frame (:func:`refine_surface`), as the paper's list in Sect. 7:

1. colour consistency E_I of every vertex over the cameras that see it (Eqs. 1-2,
   :func:`toolkit.consistency.color_consistency`) and the T_LOD classification;
2. region growing of the inconsistent vertices into patches, per body segment when
   ``vertex_segment`` is given (:func:`toolkit.regions.grow_regions`);
3. ``M = seed_fraction * N`` random seed vertices per patch of ``N`` vertices (at
   least one), drawn with the ``rng`` passed in;
4. each seed's displacement along its normal minimizing Eq. 3
   (:func:`toolkit.refine.displace.seed_displacements`);
5. Laplace interpolation of each patch from its seeds with the patch's outer ring
   held (Eqs. 6-11, :class:`toolkit.laplacian.LaplaceInterpolator`), per segment.

The result is expressed, like the body model's own refinement parameters (Sect. 5),
as one scalar displacement per vertex along its unit normal: the normal component of
the Laplace solution, zero outside the patches.

Over a sequence (:func:`refine_sequence`) the per-frame displacements are then
Gaussian-filtered over time (end of Sect. 7.3, :func:`toolkit.temporal.gaussian_filter_time`)
and re-applied along each frame's normals.

Where the defaults go past the paper, and why (figures from ``bench/bench_refine.py``
on a simulated 8-camera session at 512 x 512, where a pixel is about 8 mm on the
actor and the body model's edges are about 3 cm long):

- **Silhouette classification and the rim term.** A vertex is also refined where it
  lies more than ``t_rim_px`` off the image outline in a camera that grazes it
  (relative to its offset from the surface's own outline), and its seed search adds
  the rim term E_R (:mod:`toolkit.refine.seed_energy`). With 8 cameras the outline
  measures most of the body's vertices to a fraction of a pixel, which colour at
  this resolution does not. ``t_rim_px=inf, accept_rim=False,
  weights=DisplacementWeights(rim=0)`` is the paper's colour-only Sect. 7.
- **Every patch vertex a seed** (``seed_fraction=1.0``; the paper's 0.1 suits its
  much denser mesh). Cloth ripples of 11 cm wavelength span under four edges of the
  model's mesh: a tenth of the vertices as seeds cannot represent them, and the
  Laplace interpolation then only blends the seeds' displacements into the held
  patch border.
- **Robust acceptance**: a seed keeps its displacement if the outline measures it
  (``accept_rim``) or its energy fell by ``min_relative_gain`` (and ``min_gain``);
  otherwise it is held at 0.
- **E_I over a tangent-plane window** (``stencil_radius_m``, 8 mm: about a pixel)
  instead of a single pixel per camera, far less ambiguous on textured cloth.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..camera import Camera, check_cameras, check_per_camera
from ..checks import check_array, check_mesh, check_nonnegative, check_rng
from ..consistency import color_consistency, inconsistent_vertices
from ..laplacian import LaplaceInterpolator
from ..mesh import displace_along_normals, per_vertex_normals
from ..regions import grow_regions
from ..render import render_silhouette, vertex_visibility
from ..silhouette import distance_fields, signed_distance
from ..temporal import gaussian_filter_time
from .displace import seed_displacements
from .options import DEFAULT_T_LOD, RefineOptions, refine_options
from .rim import rim_cameras

__all__ = ["DEFAULT_T_LOD", "RefineResult", "SequenceResult", "refine_sequence", "refine_surface"]

class RefineResult(NamedTuple):
    """The refinement of one frame.

    Attributes
    ----------
    V : (n, 3) float64
        Refined vertex positions [m]: ``V_in + displacement * normals``.
    displacement : (n,) float64
        Displacement of each vertex along its unit normal [m] (positive outwards);
        0 outside the patches.
    inconsistent : (n,) bool
        The vertices classified for refinement before it: E_I > t_lod (the T_LOD
        classification, Sect. 7.1) or more than ``t_rim_px`` off the outline in a rim
        camera.
    labels : (n,) int64
        Patch of each vertex (0 .. k-1, numbered across segments), -1 outside.
    stats : dict
        Figures of the run: ``n_inconsistent``, ``n_patches``, ``n_seeds``,
        ``seed_energy_before``/``seed_energy_after`` (sums of Eq. 3 over the seeds),
        ``n_inconsistent_color`` (E_I > t_lod), ``n_inconsistent_rim`` (off the
        outline), ``mean_abs_displacement_m``, ``max_abs_displacement_m``, ``energy`` (E_I per
        vertex before refinement, (n,)), ``seeds`` (vertex indices), ``seed_r`` [m]
        (0 for seeds not accepted), ``n_seeds_accepted`` and ``timings_s`` (seconds
        per stage).
    """

    V: np.ndarray
    displacement: np.ndarray
    inconsistent: np.ndarray
    labels: np.ndarray
    stats: dict


class SequenceResult(NamedTuple):
    """The refinement of a sequence.

    Attributes
    ----------
    V : (T, n, 3) float64
        Refined positions per frame [m], with the temporally filtered displacements.
    displacement : (T, n) float64
        Filtered displacements along the normals [m].
    raw_displacement : (T, n) float64
        Per-frame displacements before the temporal filter [m].
    frames : list of RefineResult
        The per-frame results (before filtering).
    """

    V: np.ndarray
    displacement: np.ndarray
    raw_displacement: np.ndarray
    frames: list


def _check_views(images: Any, cameras: Any, masks: Any) -> tuple[list, list[Camera], list]:
    cams = list(check_cameras(cameras))
    imgs = check_per_camera(images, cams, name="images", what="image")
    msks = check_per_camera(masks, cams, name="masks", what="mask")
    for i, (m, c) in enumerate(zip(msks, cams)):
        if np.shape(m) != (c.height, c.width):
            raise ValueError(f"masks[{i}] must have shape ({c.height}, {c.width}) for camera {c.name!r}, got {np.shape(m)}")
    return imgs, cams, msks


def refine_surface(
    V: Any,
    F: Any,
    images: Sequence[Any],
    cameras: Sequence[Camera],
    masks: Sequence[Any],
    *,
    vertex_segment: Any = None,
    options: RefineOptions | None = None,
    rng: np.random.Generator | int | None = None,
    **changes: Any,
) -> RefineResult:
    """Refine one frame's surface by colour and silhouette consistency (Sect. 7).

    Parameters
    ----------
    V : (n, 3) float
        The surface before refinement (the silhouette fit) [m].
    F : (m, 3) int
        Triangles, counter-clockwise seen from outside.
    images : sequence of (h, w, 3) uint8
        One RGB image per camera, **colour-corrected** to the rig's reference space
        (:meth:`toolkit.camera.Camera.apply_color_transform`).
    cameras : sequence of Camera
        In the order of ``images``.
    masks : sequence of (h, w) bool or uint8
        The person's silhouette in each camera (uint8: > 127 is person).
    vertex_segment : (n,) int, optional
        Body segment of each vertex; patches then never cross segments and each
        segment is interpolated on its own (the paper works per segment).
    options : RefineOptions, optional
        Every option of the refinement (default :class:`RefineOptions`, the pipeline's):
        ``t_lod`` (the T_LOD classification), ``t_rim_px`` (the silhouette
        classification), ``seed_fraction``, ``min_region_size``, the seed energy's and
        search's options, the acceptance of seed displacements (``min_relative_gain``,
        ``min_gain``, ``accept_rim``) and the Laplace interpolation (``laplacian``,
        ``constraint_weight``).
    rng : numpy Generator, int or None
        Draws the seeds.
    **changes
        Fields of :class:`RefineOptions` that replace those of ``options``
        (``refine_surface(..., t_lod=300.0)``).

    Returns
    -------
    RefineResult
    """
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    V, F = check_mesh(V, F)
    n = len(V)
    imgs, cams, msks = _check_views(images, cameras, masks)
    opt = refine_options(options, **changes)
    t_rim = opt.t_rim_px
    gen = check_rng(rng)
    seg = None
    if vertex_segment is not None:
        seg = check_array(vertex_segment, name="vertex_segment", shape=(n,), dtype=np.int64)

    N = per_vertex_normals(V, F, degenerate="zero")
    occ = vertex_visibility(V, F, cams)
    vis = vertex_visibility(V, F, cams, normals=N)
    cos_min = opt.min_view_cos
    for i, c in enumerate(cams):
        to_c = c.centre - V
        vis[i] &= np.einsum("ij,ij->i", N, to_c) > cos_min * np.linalg.norm(to_c, axis=1)
    timings["visibility"] = time.perf_counter() - t0

    t = time.perf_counter()
    fields = [distance_fields(m) for m in msks]
    # the surface's own silhouettes: E_R measures a rim vertex's offset from the image's
    # outline against its offset from these (see toolkit.refine.rim.rim_cameras)
    use_rim = opt.uses_rim
    model_fields = [distance_fields(render_silhouette(V, F, c)) for c in cams] if use_rim else None
    timings["distance_fields"] = time.perf_counter() - t

    t = time.perf_counter()
    cons = color_consistency(V, imgs, cams, vis, min_cameras=opt.min_cameras)
    inc = inconsistent_vertices(cons.energy, opt.t_lod)
    if model_fields is not None:
        rims = rim_cameras(V, N, cams, [signed_distance(f) for f in fields], occ,
                           model_sdfs=[signed_distance(f) for f in model_fields], rim_cos=opt.rim_cos, rim_max_px=opt.rim_max_px)
        with np.errstate(invalid="ignore"):
            off_rim = np.where(rims.rim, np.abs(rims.distance_px - rims.target_px), 0.0).max(axis=0, initial=0.0)
    else:
        off_rim = np.zeros(n)
    inc_color = inc.copy()
    inc |= off_rim > t_rim
    timings["consistency"] = time.perf_counter() - t

    t = time.perf_counter()
    labels = np.full(n, -1, dtype=np.int64)
    groups = [np.arange(n)] if seg is None else [np.flatnonzero(seg == s) for s in np.unique(seg)]
    seg_faces = []
    n_patches = 0
    for members in groups:
        in_seg = np.zeros(n, bool)
        in_seg[members] = True
        Fs = F if seg is None else F[in_seg[F].all(axis=1)]
        lab = grow_regions(Fs, inc & in_seg, n_vertices=n, min_size=opt.min_region_size)
        labels[lab >= 0] = lab[lab >= 0] + n_patches
        n_patches += int(lab.max()) + 1 if np.any(lab >= 0) else 0
        seg_faces.append((in_seg, Fs))
    seeds_list = []
    for p in range(n_patches):
        members = np.flatnonzero(labels == p)
        m = max(1, int(round(opt.seed_fraction * len(members))))
        seeds_list.append(np.sort(gen.choice(members, size=m, replace=False)))
    seeds = np.concatenate(seeds_list) if seeds_list else np.zeros(0, dtype=np.int64)
    timings["regions"] = time.perf_counter() - t

    t = time.perf_counter()
    sd = seed_displacements(V, F, seeds, imgs, cams, fields, normals=N, occlusion=occ, model_fields=model_fields, options=opt)
    timings["seed_displacements"] = time.perf_counter() - t

    t = time.perf_counter()
    accepted = (sd.energy <= (1.0 - opt.min_relative_gain) * sd.energy_zero) & (sd.energy_zero - sd.energy >= opt.min_gain)
    if opt.accept_rim:
        accepted |= sd.n_rim_cameras > 0
    seed_r = np.where(accepted, sd.r, 0.0)
    d = np.zeros(n)
    r_of = dict(zip(seeds.tolist(), seed_r.tolist()))
    for in_seg, Fs in seg_faces:
        region = (labels >= 0) & in_seg
        if not region.any():
            continue
        con = np.flatnonzero(region & np.isin(np.arange(n), seeds))
        r = np.array([r_of[i] for i in con])
        solver = LaplaceInterpolator(V, Fs, region, con, weight=opt.constraint_weight, laplacian=opt.laplacian)
        Vn = solver.solve(r[:, None] * N[con])
        d[region] = np.einsum("ij,ij->i", Vn[region] - V[region], N[region])
    timings["laplace"] = time.perf_counter() - t
    Vout = displace_along_normals(V, F, d, normals=N)
    timings["total"] = time.perf_counter() - t0
    stats = {
        "n_vertices": n,
        "n_inconsistent": int(inc.sum()),
        "n_inconsistent_color": int(inc_color.sum()),
        "n_inconsistent_rim": int((off_rim > t_rim).sum()),
        "n_patches": n_patches,
        "n_seeds": len(seeds),
        "seed_energy_before": float(sd.energy_zero.sum()),
        "seed_energy_after": float(np.where(accepted, sd.energy, sd.energy_zero).sum()),
        "mean_abs_displacement_m": float(np.abs(d[labels >= 0]).mean()) if n_patches else 0.0,
        "max_abs_displacement_m": float(np.abs(d).max()) if n else 0.0,
        "energy": cons.energy,
        "seeds": seeds,
        "seed_r": seed_r,
        "n_seeds_accepted": int(accepted.sum()),
        "timings_s": timings,
    }
    return RefineResult(V=Vout, displacement=d, inconsistent=inc, labels=labels, stats=stats)


def refine_sequence(
    V_frames: Any,
    F: Any,
    images: Sequence[Sequence[Any]],
    cameras: Sequence[Camera],
    masks: Sequence[Sequence[Any]],
    *,
    vertex_segment: Any = None,
    options: RefineOptions | None = None,
    sigma_frames: float = 1.0,
    rng: np.random.Generator | int | Sequence[np.random.Generator] | None = None,
    **changes: Any,
) -> SequenceResult:
    """Refine every frame of a sequence, then filter the displacements over time.

    Each frame is refined by :func:`refine_surface`; the per-vertex normal
    displacements are Gaussian-filtered along the frame axis
    (:func:`toolkit.temporal.gaussian_filter_time`, boundary mode 'nearest') and
    applied along each frame's own vertex normals. All frames share one topology
    (the body model's): only the positions change.

    Parameters
    ----------
    V_frames : (T, n, 3) float
        The surface before refinement in each frame (the silhouette fit) [m].
    F : (m, 3) int
        The shared triangles, counter-clockwise seen from outside.
    images : sequence of T sequences of (h, w, 3) uint8
        ``images[t][i]``: frame ``t`` seen by camera ``i``, colour-corrected
        (:meth:`toolkit.camera.Camera.apply_color_transform`).
    cameras : sequence of Camera
        The rig, in the order of ``images[t]``.
    masks : sequence of T sequences of (h, w) bool or uint8
        ``masks[t][i]``: the person's silhouette.
    vertex_segment : (n,) int, optional
        Body segment of each vertex, as for :func:`refine_surface`.
    options : RefineOptions, optional
        The options of every frame's :func:`refine_surface` (default
        :class:`RefineOptions`).
    sigma_frames : float, default 1.0
        Standard deviation of the temporal Gaussian [frames]; 0 disables the filter.
    rng : numpy Generator, int, None, or a sequence of T numpy Generators
        Draws the seeds: one generator used frame after frame, or one generator per
        frame (the pipeline gives frame ``f`` ``numpy.random.default_rng([seed, f])``,
        so that a frame's result does not depend on the others; see
        :mod:`studiocap.scaleout`).
    **changes
        Fields of :class:`RefineOptions` that replace those of ``options``
        (``t_lod``, ``seed_fraction``, ``weights``, ...).

    Returns
    -------
    SequenceResult
        ``V`` (T, n, 3) refined and filtered, ``displacement`` (T, n) filtered [m],
        ``raw_displacement`` (T, n) [m], ``frames`` (the per-frame results).

    Examples
    --------
    >>> res = refine_sequence(fit_vertices, faces, images, rig.cameras, masks,
    ...                       vertex_segment=model.vertex_segment, t_lod=300.0, rng=0)
    >>> res.V[t]            # the refined mesh of frame t, with faces
    """
    Vs = check_array(V_frames, name="V_frames", shape=(None, None, 3))
    T = len(Vs)
    if T == 0:
        raise ValueError("V_frames must hold at least one frame")
    if len(images) != T:
        raise ValueError(f"images must hold one list of images per frame ({T}), got {len(images)}")
    if len(masks) != T:
        raise ValueError(f"masks must hold one list of masks per frame ({T}), got {len(masks)}")
    sigma = check_nonnegative(sigma_frames, name="sigma_frames")
    if isinstance(rng, Sequence):
        gens = list(rng)
        if not all(isinstance(g, np.random.Generator) for g in gens):
            raise TypeError("rng must be a numpy Generator, an int seed, None or one numpy Generator per frame")
        if len(gens) != T:
            raise ValueError(f"rng must hold one generator per frame ({T}), got {len(gens)}")
    else:
        gens = [check_rng(rng)] * T
    opt = refine_options(options, **changes)
    frames = [refine_surface(Vs[t], F, images[t], cameras, masks[t], vertex_segment=vertex_segment, options=opt, rng=gens[t])
              for t in range(T)]
    raw = np.stack([f.displacement for f in frames])
    filt = gaussian_filter_time(raw, sigma_frames=sigma, axis=0)
    Vout = np.stack([displace_along_normals(Vs[t], F, filt[t], normals=per_vertex_normals(Vs[t], F, degenerate="zero")) for t in range(T)])
    return SequenceResult(V=Vout, displacement=filt, raw_displacement=raw, frames=frames)
