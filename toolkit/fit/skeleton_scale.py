"""Skeleton adaptation on the initialization frames (Sect. 6.1), and the first pose.

The template's bone scales (``BodyShape.bone_scales``, one uniform scale per segment)
are fitted to the init frames (the actor standing in the init pose) by alternating,
for several iterations,

1. bone-scale fitting: the scales, block by block in hierarchy order (pelvis, torso,
   head, upper arms, thighs, forearms, shanks, hands, feet), minimizing the sum of EF
   over the init frames with their poses held;
2. pose fitting: every init frame's pose with the new scales (:func:`.pose.fit_pose`).

:func:`initial_pose` finds the start without user input: the visual hull of the first
init frame (:func:`.placement.locate_actor`) gives position, height (a uniform first
guess of the scales) and two candidate facings; both are fitted and the one with the
lower EF is kept.

Each block is fitted by :func:`.shape_block.fit_shape_block`, the engine shared with
the spatio-temporal FFD (:mod:`.spatio_temporal`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import JOINT_NAMES, JOINT_PARENTS, SEGMENT_JOINT, SEGMENT_NAMES, check_pose, forward_kinematics
from ..checks import Progress, check_int, check_nonnegative, check_positive, check_rng
from .blocks import moved_segments, param_indices
from .energy import SilhouetteEnergy
from .keypoint_checks import hip_line_turn_deg
from .placement import ActorPlacement, locate_actor
from .pose import fit_pose, fit_pose_block
from .shape_block import fit_shape_block, replace_shape

__all__ = [
    "SCALE_BLOCKS",
    "SCALE_BOUNDS",
    "OFFSET_BLOCKS",
    "OFFSET_BOUND_M",
    "OFFSET_SIGMA_M",
    "BoneScaleFit",
    "InitialPose",
    "SkeletonFit",
    "adapt_skeleton",
    "fit_bone_scales",
    "fit_joint_offsets",
    "initial_pose",
]

#: Bone-scale blocks in hierarchy order (segment names).
SCALE_BLOCKS: tuple[tuple[str, ...], ...] = (
    ("pelvis",),
    ("abdomen", "thorax"),
    ("head",),
    ("upper_arm_l", "upper_arm_r"),
    ("thigh_l", "thigh_r"),
    ("forearm_l", "forearm_r"),
    ("shank_l", "shank_r"),
    ("hand_l", "hand_r"),
    ("foot_l", "foot_r"),
)

#: Allowed range of a bone scale relative to the template.
SCALE_BOUNDS = (0.7, 1.4)


#: Segments whose scale moves the feet relative to the root (fitted with the root height).
_VERTICAL = ("pelvis", "thigh_l", "thigh_r", "shank_l", "shank_r", "foot_l", "foot_r")


#: Segments whose scale is fitted with their joints' angles when ``couple_joints``.
_LIMB_BONES = ("upper_arm", "forearm", "thigh", "shank")


class BoneScaleFit(NamedTuple):
    """Result of :func:`fit_bone_scales`.

    Attributes
    ----------
    shape : BodyShape
    poses : (k, 35) float64
        The frames' poses (root heights refitted with the vertical blocks).
    xor_px : float
    n_evals : int
    """

    shape: BodyShape
    poses: np.ndarray
    xor_px: float
    n_evals: int


def fit_bone_scales(
    model: BodyModel,
    shape: BodyShape,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    *,
    level: int = 1,
    blocks: Sequence[Sequence[str]] = SCALE_BLOCKS,
    method: str = "bobyqa",
    max_evals: int = 60,
    couple_root: bool = True,
    couple_joints: bool = False,
) -> BoneScaleFit:
    """Fit the bone scales block by block, poses held (step 1 of Sect. 6.1).

    With ``couple_root`` the blocks that change the body's height above the feet
    (pelvis, thighs, shanks, feet) are fitted together with every frame's root height,
    which they move; the other pose parameters stay held. With ``couple_joints`` each
    block is also fitted together with, in every frame, the angles of its segments'
    joints and of their child joints, for the long limb bones (upper arms, forearms,
    thighs, shanks): in frames with bent limbs a bone's length and a joint angle trade
    against each other. Give one-segment blocks then: the unknowns grow by 3-6 per
    frame and segment.

    Returns
    -------
    BoneScaleFit
        ``shape`` with new ``bone_scales``, the ``poses`` (root heights updated),
        ``xor_px`` (sum of EF over the frames after the last block) and ``n_evals``.
    """
    poses = [check_pose(p, name="poses") for p in poses]
    total, xor = 0, float("nan")
    for blk in blocks:
        segs = [SEGMENT_NAMES.index(s) for s in blk]
        moved = sorted(set(np.concatenate([moved_segments([JOINT_NAMES[SEGMENT_JOINT[s]]]) for s in segs]).tolist()))
        # Lever: a scale change of d moves the bone end by d * bone length; the template's
        # bone lengths are about 0.1-0.45 m; use one pixel at 0.3 m.
        px = energies[0].pixel_size_m(model.evaluate(shape, poses[0]).joints[0], level=level)
        step = np.full(len(segs), max(px / 0.3, 0.01))
        x0 = np.asarray(shape.bone_scales, float)[segs]

        def apply(s: BodyShape, x: np.ndarray, segs: list[int] = segs) -> BodyShape:
            b = np.array(s.bone_scales, dtype=float)
            b[segs] = x
            return replace_shape(s, bone_scales=b)

        vertical = couple_root and any(SEGMENT_NAMES[s] in _VERTICAL for s in segs)
        pidx: list[int] = [2] if vertical else []
        psteps: list[float] = [px] if vertical else []
        if couple_joints:
            # The segment's own joint and its child joints: their angles trade against
            # the bone's length (a longer shank with a less bent knee looks alike).
            for sgi in segs:
                j = SEGMENT_JOINT[sgi]
                if not SEGMENT_NAMES[sgi].startswith(_LIMB_BONES):
                    continue
                kids = [k for k in range(len(JOINT_NAMES)) if JOINT_PARENTS[k] == j]
                for jj in [j] + kids:
                    for i in param_indices([JOINT_NAMES[jj]]):
                        if i not in pidx:
                            pidx.append(int(i))
                            psteps.append(px / 0.3)
        n_coupled = len(pidx) * len(poses)
        r = fit_shape_block(model, shape, poses, energies, x0, apply, moved, lower=np.full(len(segs), SCALE_BOUNDS[0]),
                            upper=np.full(len(segs), SCALE_BOUNDS[1]), step=step, level=level, method=method,
                            max_evals=max_evals + 6 * n_coupled, pose_indices=pidx, pose_step=psteps)
        shape = apply(shape, r.x[: len(segs)])
        if pidx:
            new_poses = []
            for k, p in enumerate(poses):
                q = p.copy()
                q[pidx] = r.x[len(segs) + k * len(pidx): len(segs) + (k + 1) * len(pidx)]
                new_poses.append(q)
            poses = new_poses
        total += r.n_evals
        xor = r.xor_px
    return BoneScaleFit(shape, np.array(poses), float(xor), total)


#: Joint pairs whose pivots :func:`fit_joint_offsets` moves, in this order; the two sides
#: of a pair share one offset (mirrored in x).
OFFSET_BLOCKS: tuple[tuple[str, str], ...] = (
    ("knee_l", "knee_r"),
    ("hip_l", "hip_r"),
    ("shoulder_l", "shoulder_r"),
    ("elbow_l", "elbow_r"),
)

#: Largest joint offset per axis [m] and the prior's scale [m] (:func:`fit_joint_offsets`).
OFFSET_BOUND_M = 0.08
OFFSET_SIGMA_M = 0.03


def fit_joint_offsets(
    model: BodyModel,
    shape: BodyShape,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    *,
    level: int = 1,
    blocks: Sequence[Sequence[str]] = OFFSET_BLOCKS,
    method: str = "bobyqa",
    max_evals: int = 40,
    sigma_m: float = OFFSET_SIGMA_M,
    prior_px: float = 0.5,
) -> BoneScaleFit:
    """Fit the pivots of joint pairs (``BodyShape.joint_offsets``), poses held but for the
    pair's own angles (beyond the paper).

    A pivot moved by ``o`` leaves the rest surface as it is and moves the segments it
    drives by ``(Q_parent - Q_joint) o`` in a frame: only bent joints show it, so fit on
    frames with bent limbs (the key frames of :mod:`.spatio_temporal`, not the init
    frames). Each pair (:data:`OFFSET_BLOCKS`) has three unknowns, the right side's
    offset in the world at rest (the left side's is its mirror image, x negated), within
    ``+-OFFSET_BOUND_M``; they are fitted together with, in every frame, the two joints'
    angles (which trade against the pivot) against the sum of EF over the frames plus
    the prior ``prior_px * n_frames * n_cameras * |o / sigma_m|^2`` [px].

    Returns
    -------
    BoneScaleFit
        ``shape`` with new ``joint_offsets``, the ``poses`` (the pairs' angles updated),
        ``xor_px`` (sum of EF after the last block, the prior left out) and ``n_evals``.
    """
    poses = [check_pose(p, name="poses") for p in poses]
    sigma = check_positive(sigma_m, name="sigma_m")
    weight = check_nonnegative(prior_px, name="prior_px") * len(energies) * energies[0].n_cameras
    total, xor = 0, float("nan")
    mirror = np.array([-1.0, 1.0, 1.0])
    for blk in blocks:
        jl, jr = (JOINT_NAMES.index(j) for j in blk)
        moved = moved_segments(list(blk)).tolist()
        px = energies[0].pixel_size_m(model.evaluate(shape, poses[0]).joints[0], level=level)
        base = np.zeros((len(JOINT_NAMES), 3)) if shape.joint_offsets is None else np.array(shape.joint_offsets, float)
        x0 = base[jr].copy()

        def apply(s: BodyShape, x: np.ndarray, jl: int = jl, jr: int = jr, base: np.ndarray = base) -> BodyShape:
            o = base.copy()
            o[jr] = x
            o[jl] = x * mirror
            return replace_shape(s, joint_offsets=o)

        def prior(x: np.ndarray) -> float:
            return weight * float(np.sum((x / sigma) ** 2))

        pidx = [int(i) for i in param_indices(list(blk))]
        r = fit_shape_block(model, shape, poses, energies, x0, apply, moved, lower=np.full(3, -OFFSET_BOUND_M),
                            upper=np.full(3, OFFSET_BOUND_M), step=np.full(3, max(px, 0.002)), level=level,
                            method=method, max_evals=max_evals + 4 * len(pidx) * len(poses), pose_indices=pidx,
                            pose_step=[px / 0.3] * len(pidx), penalty=prior)
        shape = apply(shape, r.x[:3])
        new_poses = []
        for k, p in enumerate(poses):
            q = p.copy()
            q[pidx] = r.x[3 + k * len(pidx): 3 + (k + 1) * len(pidx)]
            new_poses.append(q)
        poses = new_poses
        total += r.n_evals
        xor = r.xor_px
    return BoneScaleFit(shape, np.array(poses), float(xor), total)


class InitialPose(NamedTuple):
    """Result of :func:`initial_pose`.

    Attributes
    ----------
    shape : BodyShape
        The template with bone scales set uniformly to the hull's height ratio.
    pose : (35,) float64
        The fitted pose of the better facing.
    xor_px : int
        Its EF at the level used.
    placement : ActorPlacement
    yaw_xor_px : (2,) int64
        EF of each candidate facing (``placement.yaw_candidates`` order).
    facing_from : {'silhouettes', 'keypoints'}
        What decided the facing: the lower EF, or the keypoints' hip line.
    """

    shape: BodyShape
    pose: np.ndarray
    xor_px: int
    placement: ActorPlacement
    yaw_xor_px: np.ndarray
    facing_from: str = "silhouettes"


def _template_height(model: BodyModel, shape: BodyShape) -> float:
    return float(np.asarray(model.evaluate(shape, model.rest_pose(shape)).V)[:, 2].max())


def initial_pose(
    model: BodyModel,
    energy: SilhouetteEnergy,
    *,
    shape: BodyShape | None = None,
    level: int | None = None,
    voxel_size: float = 0.03,
    scale_from_height: bool = True,
    method: str = "bobyqa",
    keypoints: tuple[np.ndarray, np.ndarray] | None = None,
) -> InitialPose:
    """Locate the actor in an init frame and fit a first pose, both facings tried.

    The facing with the lower EF wins; with ``keypoints`` whose hips are seen, the facing
    whose fitted hip line lies nearer to the keypoints' does (front and back outlines of
    a standing body differ by a few per cent of EF, the keypoints tell them apart).

    Parameters
    ----------
    model : BodyModel
    energy : SilhouetteEnergy
        An init frame; its coarsest-but-one level carves the hull.
    shape : BodyShape, optional
        Start shape; default ``BodyShape.identity(model)``.
    level : int, optional
        Pyramid level of the facing test; default the coarsest.
    voxel_size : float
        Hull voxel [m].
    scale_from_height : bool
        Scale all bones uniformly by (hull height / template height) first.
    method : str
        nlopt algorithm (:func:`~.pose.fit_pose`).
    keypoints : ((13, 3) float, (13,) float), optional
        The frame's 3D keypoints [m] (:data:`~.landmarks.KEYPOINT_JOINTS` order, NaN where
        missing) and their confidences; only the hips are used
        (:func:`~.keypoint_checks.hip_line_turn_deg`).

    Returns
    -------
    InitialPose
    """
    if not isinstance(energy, SilhouetteEnergy):
        raise TypeError(f"energy must be a SilhouetteEnergy, got {type(energy).__name__}")
    if shape is None:
        shape = BodyShape.identity(model)
    lev = energy.n_levels - 1 if level is None else check_int(level, name="level", minimum=0, maximum=energy.n_levels - 1)
    hull_level = energy.level(min(1, energy.n_levels - 1))
    place = locate_actor(hull_level.masks, hull_level.cameras, voxel_size=check_positive(voxel_size, name="voxel_size"))
    if scale_from_height:
        ratio = float(np.clip(place.height_m / _template_height(model, shape), *SCALE_BOUNDS))
        shape = replace_shape(shape, bone_scales=np.asarray(shape.bone_scales, float) * ratio)
    rest = check_pose(model.rest_pose(shape))
    results = []
    for yaw in place.yaw_candidates:
        p = rest.copy()
        p[0:2] = place.position[:2]
        p[5] = yaw
        # Root alone first (position, heading), then the whole hierarchy, coarse level.
        p = fit_pose_block(model, shape, p, energy, ("root",), level=lev, method=method, max_evals=150).pose
        r = fit_pose(model, shape, p, energy, levels=[lev], method=method)
        results.append(r)
    xors = np.array([r.xor_px for r in results], dtype=np.int64)
    best = int(np.argmin(xors))
    if keypoints is not None:
        turns = [hip_line_turn_deg(forward_kinematics(model.skeleton, r.pose, bone_scales=shape.bone_scales,
                                                      joint_offsets=shape.joint_offsets).positions, *keypoints)
                 for r in results]
        if all(np.isfinite(turns)):
            best = int(np.argmin(turns))
            return InitialPose(shape, results[best].pose, int(xors[best]), place, xors, "keypoints")
    return InitialPose(shape, results[best].pose, int(xors[best]), place, xors)


class SkeletonFit(NamedTuple):
    """Result of :func:`adapt_skeleton`.

    Attributes
    ----------
    shape : BodyShape
        Adapted bone scales (FFD untouched).
    poses : (k, 35) float64
        Pose of each init frame.
    xor_px : (iterations,) float64
        Sum of EF over the init frames after each iteration (at the finest level used).
    n_evals : int
    """

    shape: BodyShape
    poses: np.ndarray
    xor_px: np.ndarray
    n_evals: int


def adapt_skeleton(
    model: BodyModel,
    shape: BodyShape,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    *,
    iterations: int = 3,
    levels: Sequence[int] | None = None,
    method: str = "bobyqa",
    max_evals: int = 60,
    blocks: Sequence[Sequence[str]] = SCALE_BLOCKS,
    progress: Progress | None = None,
    rng: np.random.Generator | int | None = None,
) -> SkeletonFit:
    """Alternate bone-scale fitting and pose fitting on the init frames (Sect. 6.1).

    Parameters
    ----------
    model : BodyModel
    shape : BodyShape
        The start shape.
    poses : sequence of (35,) float
        Start pose of every init frame (e.g. :func:`initial_pose` for each).
    energies : sequence of SilhouetteEnergy
        The init frames' energies.
    iterations : int
        Number of (scales, poses) rounds.
    levels : sequence of int, optional
        Pyramid levels, coarse first; each iteration uses
        ``levels[min(i, len - 1)]`` for the scales and poses. Default: coarsest level
        for the first iteration, then down to level 1.
    method, max_evals
        As :func:`fit_bone_scales` / :func:`toolkit.fit.pose.fit_pose`.
    blocks : sequence of sequence of str
        Bone-scale blocks (:data:`SCALE_BLOCKS`).
    progress : Progress, optional
        One line after every iteration: the summed EF and the image width of its level
        (EF is counted in that level's pixels, so it grows from a coarse level to a finer one).
    rng : Generator, int or None
        For the pose fits.

    Returns
    -------
    SkeletonFit
    """
    iterations = check_int(iterations, name="iterations", minimum=1)
    if len(poses) != len(energies) or not energies:
        raise ValueError(f"poses and energies must be non-empty and of equal length, got {len(poses)} and {len(energies)}")
    gen = check_rng(rng)
    n_lev = energies[0].n_levels
    if levels is None:
        fine = min(1, n_lev - 1)
        levels = [n_lev - 1] + [max(fine, n_lev - 1 - i) for i in range(1, iterations)]
    P = [check_pose(p, name=f"poses[{i}]") for i, p in enumerate(poses)]
    total, hist = 0, []
    for it in range(iterations):
        lev = int(levels[min(it, len(levels) - 1)])
        bs = fit_bone_scales(model, shape, P, energies, level=lev, method=method, max_evals=max_evals, blocks=blocks)
        shape, P, total = bs.shape, list(bs.poses), total + bs.n_evals
        fits = [fit_pose(model, shape, p, e, levels=[lev], method=method, rng=gen) for p, e in zip(P, energies)]
        total += sum(f.n_evals for f in fits)
        P = [f.pose for f in fits]
        hist.append(float(sum(f.xor_px for f in fits)))
        if progress is not None:
            w = max(c.width for c in energies[0].level(lev).cameras)
            progress(f"skeleton adaptation iteration {it + 1}: EF {hist[-1]:.0f} px in {w} px images")
    return SkeletonFit(shape, np.array(P), np.array(hist), total)
