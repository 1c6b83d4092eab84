"""Initialization without clicking: find the actor and its facing in the init frames.

The paper's initialization frames show the actor standing upright with both arms
raised sideways (FORMATS.md); where in the capture volume and which way the actor
faces are unknown. This module carves a visual hull from the silhouettes (voxel
carving: a voxel centre is kept if it projects into the person's mask in every camera
that sees it), and reads off it:

- the position: the centroid of the hull on the floor plane;
- the height: the top of the hull [m];
- the left-right axis: the major horizontal principal axis of the hull's upper body
  (the arms' plane, since the arms are raised sideways);
- two candidate facings 180 degrees apart. A hull cannot tell front from back, so the
  caller tries both and keeps the one with the lower silhouette energy
  (:func:`toolkit.fit.skeleton_scale.initial_pose`).

World frame +Z up, metres. The body model's convention (DESIGN.md): with zero root
rotation the actor faces +Y and the actor's right is +X, so the root yaw that puts the
actor's right along ``right_axis`` is ``atan2(right_axis[1], right_axis[0])``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..camera import Camera, check_cameras
from ..checks import check_array, check_image_mask, check_int, check_positive
from ..silhouette import mask_at_points

__all__ = ["DEFAULT_VOLUME", "ActorPlacement", "VisualHull", "locate_actor", "visual_hull"]

#: Default carving volume: the 4 x 4 m capture area, 2.4 m high [m] (min corner, max corner).
DEFAULT_VOLUME = ((-2.0, -2.0, 0.0), (2.0, 2.0, 2.4))


class VisualHull(NamedTuple):
    """Occupied voxels of a visual hull.

    Attributes
    ----------
    points : (k, 3) float64
        Centres of the occupied voxels, world [m].
    voxel_size : float
        Edge length of a voxel [m].
    """

    points: np.ndarray
    voxel_size: float


class ActorPlacement(NamedTuple):
    """Where the actor stands and which way it may face.

    Attributes
    ----------
    position : (3,) float64
        Hull centroid on the floor (z = 0) [m].
    height_m : float
        Top of the hull above the floor [m] (a visual hull slightly overestimates).
    right_axis : (3,) float64
        Unit horizontal left-right axis (sign arbitrary: front/back is ambiguous).
    yaw_candidates : (2,) float64
        The two root yaws [rad] that put the actor's right along ``+right_axis`` and
        ``-right_axis``, i.e. the two facings.
    hull : VisualHull
    """

    position: np.ndarray
    height_m: float
    right_axis: np.ndarray
    yaw_candidates: np.ndarray
    hull: VisualHull


def visual_hull(
    masks: Sequence[Any],
    cameras: Sequence[Camera],
    *,
    volume: Any = DEFAULT_VOLUME,
    voxel_size: float = 0.03,
    min_views: int = 2,
) -> VisualHull:
    """Carve the visual hull of the silhouettes ``masks`` seen by ``cameras``.

    Parameters
    ----------
    masks : sequence of (h, w) bool or uint8
        One silhouette per camera, in each camera's image size.
    cameras : sequence of Camera
        Same length and order as ``masks``.
    volume : (2, 3) float
        Carving box ``(min corner, max corner)`` [m].
    voxel_size : float
        Voxel edge [m].
    min_views : int
        A voxel must project inside at least this many images; in each image it
        projects inside (and in front of the camera) it must land on the mask.

    Returns
    -------
    VisualHull
    """
    if len(masks) != len(cameras):
        raise ValueError(f"masks and cameras must have the same length, got {len(masks)} and {len(cameras)}")
    cameras = check_cameras(cameras)
    ms = [check_image_mask(m, name=f"masks[{i}]", shape=(c.height, c.width)) for i, (m, c) in enumerate(zip(masks, cameras))]
    box = check_array(volume, name="volume", shape=(2, 3))
    if np.any(box[1] <= box[0]):
        raise ValueError(f"volume must be (min corner, max corner) with min < max, got {box.tolist()}")
    s = check_positive(voxel_size, name="voxel_size")
    min_views = check_int(min_views, name="min_views", minimum=1)
    axes = [np.arange(box[0, k] + s / 2, box[1, k], s) for k in range(3)]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    keep = np.ones(len(X), dtype=bool)
    seen = np.zeros(len(X), dtype=np.int32)
    for m, cam in zip(ms, cameras):
        idx = np.flatnonzero(keep)
        if idx.size == 0:
            break
        inside, hit = mask_at_points(m, cam, X[idx])
        keep[idx[inside & ~hit]] = False
        seen[idx[inside]] += 1
    keep &= seen >= min_views
    return VisualHull(points=X[keep], voxel_size=s)


def locate_actor(
    masks: Sequence[Any],
    cameras: Sequence[Camera],
    *,
    volume: Any = DEFAULT_VOLUME,
    voxel_size: float = 0.03,
    upper_body: tuple[float, float] = (0.6, 0.9),
) -> ActorPlacement:
    """Position, height and the two candidate facings of an actor in the init pose.

    Parameters
    ----------
    masks, cameras, volume, voxel_size
        As :func:`visual_hull`.
    upper_body : (lo, hi) float
        The band of heights, as fractions of the hull height, whose horizontal
        principal axis gives the arms' plane (shoulders and raised arms).

    Returns
    -------
    ActorPlacement

    Raises
    ------
    ValueError
        If the hull is empty (no camera sees a person where the others do).
    """
    lo, hi = upper_body
    if not 0 <= lo < hi <= 1:
        raise ValueError(f"upper_body must satisfy 0 <= lo < hi <= 1, got {upper_body}")
    # Coarse to fine: carve the whole volume with voxels up to 4 times larger (at most
    # 8 cm, so that the limbs survive), then only the box around what survived (grown by
    # three coarse voxels) at the requested size.
    s = check_positive(voxel_size, name="voxel_size")
    big = min(4 * s, max(s, 0.08))
    coarse = visual_hull(masks, cameras, volume=volume, voxel_size=big)
    if len(coarse.points) and big > s:
        box = check_array(volume, name="volume", shape=(2, 3))
        box_lo = np.maximum(coarse.points.min(axis=0) - 3 * big, box[0])
        box_hi = np.minimum(coarse.points.max(axis=0) + 3 * big, box[1])
        hull = visual_hull(masks, cameras, volume=(box_lo, box_hi), voxel_size=s)
    else:
        hull = coarse
    P = hull.points
    if len(P) < 10:
        raise ValueError(f"masks: the visual hull holds {len(P)} voxels; no actor found in the capture volume")
    top = float(P[:, 2].max() + hull.voxel_size / 2)
    # Largest connected blob only would be more robust to clutter; masks of a studio
    # take hold one person, so the whole hull is used.
    band = P[(P[:, 2] >= lo * top) & (P[:, 2] <= hi * top)]
    if len(band) < 3:
        band = P
    xy = band[:, :2] - band[:, :2].mean(axis=0)
    _, vecs = np.linalg.eigh(xy.T @ xy)
    axis2 = vecs[:, -1]
    right = np.array([axis2[0], axis2[1], 0.0])
    right /= np.linalg.norm(right)
    yaw = float(np.arctan2(right[1], right[0]))
    yaws = np.array([yaw, yaw + np.pi])
    yaws = (yaws + np.pi) % (2 * np.pi) - np.pi
    centre = P.mean(axis=0)
    return ActorPlacement(
        position=np.array([centre[0], centre[1], 0.0]),
        height_m=top,
        right_axis=right,
        yaw_candidates=yaws,
        hull=hull,
    )
