"""Silhouettes cleaned to the person: components consistent across cameras (paper Sect. 4).

Background subtraction (:mod:`ingest.background`) and person segmentation
(:mod:`ingest.segmentation`) leave stray blobs: a moved chair, a reflection, another
person at the edge of the studio, compression noise. The person is what every camera
sees at one place in space. Three selections of a frame's connected components, from
the most to the least informed:

- :func:`keep_consistent_components`: a coarse visual hull is carved from all cameras'
  masks of the frame (a voxel is kept when it projects into the mask of every camera
  that sees it but ``misses``), around the point where the cameras' largest components
  meet; a camera keeps the components that the hull's projection covers. A blob that
  only one camera sees has no support in the others and goes.
- :func:`keep_near_keypoints`: the components that hold (or lie within a few pixels of)
  a confident body keypoint (``ingest.keypoints``, where the keypoint extra is
  installed).
- :func:`keep_largest_and_near`: the largest component and those within ``near_px`` of
  it (one camera alone, or a rig without geometry).

:func:`clean_take_masks` runs one of them over a take's ``masks/`` in place.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.camera import Camera, check_cameras
from toolkit.checks import check_image_mask, check_int, check_nonnegative, check_positive, check_progress
from toolkit.silhouette import mask_at_points

__all__ = [
    "components",
    "keep_largest_and_near",
    "keep_near_keypoints",
    "keep_consistent_components",
    "CleanSummary",
    "clean_take_masks",
    "PERSON_MODES",
]

#: The selections :func:`clean_take_masks` offers (``ingest --person``).
PERSON_MODES = ("hull", "largest", "keypoints", "none")


def components(mask: Any, *, min_px: int = 1) -> tuple[int, np.ndarray, np.ndarray]:
    """8-connected components of ``mask``.

    Returns
    -------
    n : int
        Number of labels including the background 0.
    labels : (h, w) int32
    areas : (n,) int64
        Pixels per label; components below ``min_px`` have area 0 here (never kept).
    """
    m = check_image_mask(mask, name="mask").astype(np.uint8)
    n, lab, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    areas = stats[:, cv2.CC_STAT_AREA].astype(np.int64)
    areas[0] = 0
    areas[areas < check_int(min_px, name="min_px", minimum=1)] = 0
    return n, lab, areas


def _grow(mask: np.ndarray, r: float) -> np.ndarray:
    """``mask`` dilated by a disc of radius ``r`` [px] (a distance transform: linear in the pixels)."""
    m = np.asarray(mask, bool)
    if r < 0.5 or not m.any():
        return m.copy()
    d = cv2.distanceTransform((~m).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return d <= r


def _select(lab: np.ndarray, keep: np.ndarray) -> np.ndarray:
    keep = np.asarray(keep, bool).copy()
    keep[0] = False
    return keep[lab]


def keep_largest_and_near(mask: Any, *, near_px: float | None = None, min_px: int = 30) -> np.ndarray:
    """The largest component of ``mask`` and the components within ``near_px`` of it.

    Parameters
    ----------
    mask : (h, w) bool or uint8
    near_px : float, optional
        Gap [px] a component may leave to the largest one and still be kept (a hand
        separated from the arm by a thin miss). Default 2 % of the image diagonal.
    min_px : int
        Components smaller than this are never kept.

    Returns
    -------
    (h, w) bool
    """
    m = check_image_mask(mask, name="mask")
    n, lab, areas = components(m, min_px=max(1, int(min_px)))
    if n <= 1 or areas.max() == 0:
        return np.zeros(m.shape, bool)
    h, w = m.shape
    r = float(0.02 * np.hypot(h, w) if near_px is None else check_nonnegative(near_px, name="near_px"))
    big = int(np.argmax(areas))
    touching = np.unique(lab[_grow(lab == big, r)])
    keep = np.zeros(n, bool)
    keep[touching] = True
    keep &= areas > 0
    keep[big] = True
    return _select(lab, keep)


def keep_near_keypoints(mask: Any, uv: Any, confidence: Any, *, min_confidence: float = 0.5,
                        near_px: float | None = None, min_px: int = 30) -> np.ndarray:
    """The components of ``mask`` that hold, or lie within ``near_px`` of, a confident keypoint.

    Parameters
    ----------
    mask : (h, w) bool or uint8
    uv : (k, 2) float
        Keypoints [px] (NaN where missing).
    confidence : (k,) float
    min_confidence : float
        Keypoints below this confidence are ignored.
    near_px : float, optional
        Default 1.5 % of the image diagonal (a keypoint on the mask's border may fall
        just outside it).
    min_px : int
        Components smaller than this are never kept.

    Returns
    -------
    (h, w) bool
        Falls back to :func:`keep_largest_and_near` when no keypoint is confident.
    """
    m = check_image_mask(mask, name="mask")
    p = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(confidence, dtype=np.float64).reshape(-1)
    if len(c) != len(p):
        raise ValueError(f"confidence must have one value per keypoint ({len(p)}), got {len(c)}")
    h, w = m.shape
    ok = (c >= min_confidence) & np.isfinite(p).all(axis=1)
    p = p[ok]
    p = p[(p[:, 0] > -0.5) & (p[:, 0] < w - 0.5) & (p[:, 1] > -0.5) & (p[:, 1] < h - 0.5)]
    if len(p) == 0:
        return keep_largest_and_near(m, min_px=min_px)
    r = float(0.015 * np.hypot(h, w) if near_px is None else check_nonnegative(near_px, name="near_px"))
    n, lab, areas = components(m, min_px=max(1, int(min_px)))
    seeds = np.zeros((h, w), np.uint8)
    for u, v in np.rint(p).astype(int):
        cv2.circle(seeds, (int(u), int(v)), max(int(r), 0), 1, thickness=-1)
    keep = np.zeros(n, bool)
    keep[np.unique(lab[seeds.astype(bool)])] = True
    keep &= areas > 0
    if not keep[1:].any():
        return keep_largest_and_near(m, min_px=min_px)
    return _select(lab, keep)


def _meeting_point(cameras: Sequence[Camera], points: Sequence[np.ndarray | None]) -> np.ndarray | None:
    """Least-squares point closest to the rays through ``points`` (one per camera or None)."""
    A = np.zeros((3, 3))
    b = np.zeros(3)
    used = 0
    for cam, uv in zip(cameras, points):
        if uv is None:
            continue
        o, d = cam.rays(np.asarray(uv, dtype=np.float64).reshape(1, 2))
        o = np.asarray(o, dtype=np.float64).reshape(-1, 3)[0]
        d = np.asarray(d, dtype=np.float64).reshape(-1, 3)[0]
        d = d / np.linalg.norm(d)
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ o
        used += 1
    if used < 2 or np.linalg.cond(A) > 1e8:
        return None
    return np.linalg.solve(A, b)


def keep_consistent_components(
    masks: Sequence[Any],
    cameras: Sequence[Camera],
    *,
    voxel_size: float = 0.04,
    half_extent_m: float = 1.4,
    misses: int | None = None,
    min_support: float = 0.3,
    min_px: int = 30,
) -> list[np.ndarray]:
    """Per camera, the components of its mask that the other cameras' masks support.

    Parameters
    ----------
    masks : sequence of (h, w) bool or uint8
        One frame's silhouettes, one per camera, in each camera's image size.
    cameras : sequence of Camera
        Same order; calibrated (world frame of the rig, metres).
    voxel_size : float
        Edge of the carving voxels [m]; masks are dilated by a voxel's projected radius
        so that thin limbs survive the coarse grid.
    half_extent_m : float
        The carving box reaches this far [m] along each axis from the point where the
        cameras' largest components meet (a standing person fits in 2.8 m).
    misses : int, optional
        Cameras a voxel may project outside the mask of and still be kept (a limb one
        camera missed). Default 1 with 4 or more cameras, else 0.
    min_support : float
        A component is kept when at least this fraction of its pixels lies in the hull's
        projection.
    min_px : int
        Components smaller than this are never kept.

    Returns
    -------
    list of (h, w) bool
        The cleaned masks. Where the hull cannot be built (fewer than 2 cameras with a
        component, rays that do not meet, an empty hull) a camera falls back to
        :func:`keep_largest_and_near`.
    """
    cams = check_cameras(cameras)
    if len(masks) != len(cams):
        raise ValueError(f"masks must hold one mask per camera ({len(cams)}), got {len(masks)}")
    ms = [check_image_mask(m, name=f"masks[{i}]", shape=(c.height, c.width)) for i, (m, c) in enumerate(zip(masks, cams))]
    s = check_positive(voxel_size, name="voxel_size")
    ext = check_positive(half_extent_m, name="half_extent_m")
    miss = (1 if len(cams) >= 4 else 0) if misses is None else check_int(misses, name="misses", minimum=0)
    sup = check_nonnegative(min_support, name="min_support")
    comps = [components(m, min_px=max(1, int(min_px))) for m in ms]

    def fallback_all() -> list[np.ndarray]:
        return [keep_largest_and_near(m, min_px=min_px) for m in ms]
    centres: list[np.ndarray | None] = []
    for n, lab, areas in comps:
        if n <= 1 or areas.max() == 0:
            centres.append(None)
            continue
        vv, uu = np.nonzero(lab == int(np.argmax(areas)))
        centres.append(np.array([uu.mean(), vv.mean()]))
    X0 = _meeting_point(cams, centres)
    if X0 is None or len(cams) < 2:
        return fallback_all()
    axes = [np.arange(X0[k] - ext + s / 2, X0[k] + ext, s) for k in range(3)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    bad = np.zeros(len(X), np.int32)
    seen = np.zeros(len(X), np.int32)
    dil = []
    for m, cam in zip(ms, cams):
        z0 = float(cam.depth(X0[None])[0])
        r = int(np.ceil(0.87 * s * float(cam.K[0, 0]) / max(z0, 1e-6)))  # half diagonal of a voxel
        dil.append((_grow(m, r), r))
    for (d, _), cam in zip(dil, cams):
        idx = np.flatnonzero(bad <= miss)
        inside, hit = mask_at_points(d, cam, X[idx])
        bad[idx[inside & ~hit]] += 1
        seen[idx[inside]] += 1
    hull = X[(bad <= miss) & (seen - bad >= 2)]
    if len(hull) == 0:
        return fallback_all()
    out = []
    for (n, lab, areas), cam, (_, r), m in zip(comps, cams, dil, ms):
        if n <= 1 or areas.max() == 0:
            out.append(np.zeros(m.shape, bool))
            continue
        uv = cam.project(hull)
        z = cam.depth(hull)
        u = np.rint(uv[:, 0]).astype(np.int64)
        v = np.rint(uv[:, 1]).astype(np.int64)
        ok = (z > 0) & (u >= 0) & (u < cam.width) & (v >= 0) & (v < cam.height)
        region = np.zeros((cam.height, cam.width), np.uint8)
        region[v[ok], u[ok]] = 1
        region = _grow(region.astype(bool), r)
        inside = np.bincount(lab[region], minlength=n)[:n]
        total = np.bincount(lab.ravel(), minlength=n)[:n]
        frac = inside / np.maximum(total, 1)
        keep = (frac >= sup) & (areas > 0)
        if not keep[1:].any():
            out.append(keep_largest_and_near(m, min_px=min_px))
            continue
        out.append(_select(lab, keep))
    return out


class CleanSummary(NamedTuple):
    """What :func:`clean_take_masks` did.

    Attributes
    ----------
    frames : int
        Frames cleaned.
    removed_px : dict of str to int
        Per camera, mask pixels removed over the take.
    """

    frames: int
    removed_px: dict[str, int]


def clean_take_masks(
    take: Any,
    *,
    mode: str = "hull",
    keypoints: Any = None,
    progress: bool | Callable[[str], None] = False,
    **options: Any,
) -> CleanSummary:
    """Clean every mask of a take to the person, rewriting ``masks/`` in place.

    Parameters
    ----------
    take : ingest.take.Take or path
    mode : {'hull', 'largest', 'keypoints', 'none'}
        See :data:`PERSON_MODES` and the module docstring. 'hull' needs 2 or more
        cameras; with one it is 'largest'.
    keypoints : ingest.keypoints.KeypointSource, optional
        Needed by 'keypoints' (``keypoints(cam, frame) -> Keypoints2D or None``).
    progress : bool or callable
    **options
        Passed to the selection (e.g. ``voxel_size``, ``misses``, ``near_px``).

    Returns
    -------
    CleanSummary
    """
    from .take import Take, write_mask

    if mode not in PERSON_MODES:
        raise ValueError(f"mode must be one of {PERSON_MODES}, got {mode!r}")
    if mode == "keypoints" and keypoints is None:
        raise ValueError("mode 'keypoints' needs keypoints (a keypoint source of the take)")
    t = take if isinstance(take, Take) else Take.open(take)
    say = check_progress(progress)
    removed = {c: 0 for c in t.cameras}
    if mode == "none":
        return CleanSummary(frames=0, removed_px=removed)
    if mode == "hull" and len(t.cameras) < 2:
        mode = "largest"
    cams = [t.rig[c] for c in t.cameras]
    for f in range(t.frames):
        got_masks = {c: t.mask(c, f) for c in t.cameras}
        raw = {c: m for c, m in got_masks.items() if m is not None}
        have = list(raw)
        if not have:
            continue
        if mode == "hull" and len(have) >= 2:
            sub = [cams[t.cameras.index(c)] for c in have]
            got = keep_consistent_components([raw[c] for c in have], sub, **options)
            new = dict(zip(have, got))
        elif mode == "keypoints":
            new = {}
            for c in have:
                kp = keypoints.keypoints(c, f)
                new[c] = (keep_largest_and_near(raw[c]) if kp is None
                          else keep_near_keypoints(raw[c], kp.uv, kp.confidence, **options))
        else:
            new = {c: keep_largest_and_near(raw[c], **options) for c in have}
        for c in have:
            d = int(raw[c].sum() - new[c].sum())
            if d:
                removed[c] += d
                write_mask(t, c, f, new[c])
    say(f"masks cleaned to the person ({mode}): removed " + ", ".join(f"{c} {n} px" for c, n in removed.items()))
    return CleanSummary(frames=t.frames, removed_px=removed)
