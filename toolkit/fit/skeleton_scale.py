"""Skeleton adaptation on the initialization frames (Sect. 6.1), and the first pose.

The template's bone scales (``BodyShape.bone_scales``, one uniform scale per segment)
are fitted to the init frames (the actor standing in the init pose) by alternating,
for several iterations,

1. bone-scale fitting: the scales, block by block in hierarchy order (pelvis, torso,
   head, upper arms, thighs, forearms, shanks, hands, feet), minimizing the sum of EF
   over the init frames with their poses held;
2. pose fitting: every init frame's pose with the new scales (:func:`.pose.fit_pose`).

:func:`initial_pose` finds the start without user input: the visual hull of the first
init frame (:func:`.init.locate_actor`) gives position, height (a uniform first guess
of the scales) and two candidate facings; both are fitted and the one with the lower
EF is kept.

:func:`fit_shape_block` is the shared engine for shape parameters fitted over several
frames at once (bone scales here, the spatio-temporal FFD in :mod:`.stc`): the energy
is the sum of EF over the frames, rendering only the segments the block changes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import is_dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from ..body.skeleton import (
    JOINT_NAMES,
    JOINT_PARENTS,
    SEGMENT_JOINT,
    SEGMENT_MIRROR,
    SEGMENT_NAMES,
    check_pose,
)
from ..checks import check_int, check_positive, check_rng
from .energy import SilhouetteEnergy
from .init import ActorPlacement, locate_actor
from .optimize import minimize
from .pose import (
    SegmentSplit,
    evaluate_segments,
    fit_pose,
    fit_pose_block,
    moved_segments,
    param_indices,
)

__all__ = [
    "SCALE_BLOCKS",
    "SCALE_BOUNDS",
    "BoneScaleFit",
    "InitialPose",
    "ShapeBlockFit",
    "SkeletonFit",
    "adapt_skeleton",
    "fit_bone_scales",
    "fit_shape_block",
    "initial_pose",
    "replace_shape",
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


def replace_shape(shape: Any, **changes: Any) -> Any:
    """A copy of a ``BodyShape`` with some fields replaced (NamedTuple or dataclass)."""
    if hasattr(shape, "_replace"):
        return shape._replace(**changes)
    if is_dataclass(shape):
        return replace(shape, **changes)
    raise TypeError(f"shape must be a BodyShape, got {type(shape).__name__}")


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

    shape: Any
    poses: np.ndarray
    xor_px: float
    n_evals: int


class ShapeBlockFit(NamedTuple):
    """Result of :func:`fit_shape_block`.

    Attributes
    ----------
    x : (k,) float64
        The block's fitted values.
    xor_px : float
        Sum of EF over the frames at the level used [px].
    n_evals : int
    """

    x: np.ndarray
    xor_px: float
    n_evals: int


def fit_shape_block(
    model: Any,
    shape: Any,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    x0: Any,
    apply: Callable[[Any, np.ndarray], Any],
    segments: Sequence[int],
    *,
    lower: Any,
    upper: Any,
    step: Any,
    level: int = 0,
    method: str = "bobyqa",
    max_evals: int = 100,
    pose_indices: Sequence[int] = (),
    pose_step: Any = None,
) -> ShapeBlockFit:
    """Fit a block of shape values against the sum of EF over several frames.

    Parameters
    ----------
    model : BodyModel
    shape : BodyShape
        The current shape; ``apply(shape, x)`` must return it with the block set to ``x``.
    poses : sequence of (35,) float
        One pose per frame, held.
    energies : sequence of SilhouetteEnergy
        The frames' energies, same order.
    x0 : (k,) float
        Start values of the block.
    apply : callable ``(shape, x) -> shape``
    segments : sequence of int
        Segments whose geometry the block changes (only these are re-rendered).
    lower, upper, step, method, max_evals
        As :func:`toolkit.fit.optimize.minimize`; ``'lbfgs'`` uses the
        distance-weighted XOR.
    level : int
        Pyramid level.
    pose_indices : sequence of int
        Pose parameters fitted together with the block, separately in every frame
        (e.g. the root height with a leg's scale: a longer thigh with the root held
        pushes the feet into the floor, so alternating alone stalls). Their values are
        appended to ``x`` frame after frame.
    pose_step : (len(pose_indices),) float, optional
        Their steps (default one pixel-sized step of ``step[0]`` units).

    Returns
    -------
    ShapeBlockFit
        ``x`` holds the block's values, then the fitted pose values per frame.
    """
    if len(poses) != len(energies) or not energies:
        raise ValueError(f"poses and energies must be non-empty and of equal length, got {len(poses)} and {len(energies)}")
    pidx = np.asarray(pose_indices, dtype=np.int64)
    nb = len(np.atleast_1d(np.asarray(x0, float)))
    if pidx.size:
        from ..body.skeleton import PARAM_BOUNDS, PARAM_NAMES

        base_poses = [np.asarray(p, float) for p in poses]
        ps = np.broadcast_to(np.asarray(step, float)[:1] if pose_step is None else np.asarray(pose_step, float), (pidx.size,))
        x0 = np.concatenate([np.atleast_1d(np.asarray(x0, float))] + [p[pidx] for p in base_poses])
        lower = np.concatenate([np.broadcast_to(np.asarray(lower, float), (nb,))]
                               + [np.maximum(PARAM_BOUNDS[pidx, 0], p[pidx] - 0.2) for p in base_poses])
        upper = np.concatenate([np.broadcast_to(np.asarray(upper, float), (nb,))]
                               + [np.minimum(PARAM_BOUNDS[pidx, 1], p[pidx] + 0.2) for p in base_poses])
        step = np.concatenate([np.broadcast_to(np.asarray(step, float), (nb,))] + [ps] * len(poses))
        if pidx.min() < 6:
            segments = list(range(len(SEGMENT_NAMES)))  # a root parameter moves everything
        else:
            joints = sorted({PARAM_NAMES[i].rsplit("_", 1)[0] for i in pidx})
            segments = sorted(set(np.asarray(segments).tolist()) | set(moved_segments(joints).tolist()))

        def frame_poses(x: np.ndarray) -> list[np.ndarray]:
            out = []
            for k, p in enumerate(base_poses):
                q = p.copy()
                q[pidx] = x[nb + k * pidx.size: nb + (k + 1) * pidx.size]
                out.append(q)
            return out
    else:
        def frame_poses(x: np.ndarray) -> list[np.ndarray]:
            return list(poses)

    inner_apply = apply

    def apply_block(sh: Any, x: np.ndarray) -> Any:
        return inner_apply(sh, x[:nb])

    split = SegmentSplit(model.faces, model.vertex_segment, segments)
    partial = np.asarray(segments) if len(segments) < len(SEGMENT_NAMES) else None
    bases = []
    for p, e in zip(poses, energies):
        V = np.asarray(model.evaluate(shape, p).V)
        bases.append(e.render(V, split.faces_fixed, level=level))
    smooth = method == "lbfgs"

    def f(x: np.ndarray) -> float:
        s = apply_block(shape, x)
        tot = 0.0
        for p, e, b in zip(frame_poses(x), energies, bases):
            V, F = evaluate_segments(model, s, p, partial)
            tot += e.value(V, F, level=level, base=b, smooth=smooth)
        return tot

    res = minimize(f, x0, lower=lower, upper=upper, step=step, method=method, max_evals=max_evals, stop_value=0.0)
    xor = res.fun
    n = res.n_evals
    if smooth:
        s = apply_block(shape, res.x)
        xor = float(sum(e.xor(model.evaluate(s, p).V, model.faces, level=level).total
                        for p, e in zip(frame_poses(res.x), energies)))
        s0 = float(sum(e.xor(model.evaluate(shape, p).V, model.faces, level=level).total for p, e in zip(poses, energies)))
        n += 2
        if s0 < xor:
            return ShapeBlockFit(np.asarray(x0, float), s0, n)
    return ShapeBlockFit(res.x, float(xor), n)


def fit_bone_scales(
    model: Any,
    shape: Any,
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

        def apply(s: Any, x: np.ndarray, segs: list[int] = segs) -> Any:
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
    """

    shape: Any
    pose: np.ndarray
    xor_px: int
    placement: ActorPlacement
    yaw_xor_px: np.ndarray


def _template_height(model: Any, shape: Any) -> float:
    return float(np.asarray(model.evaluate(shape, model.rest_pose(shape)).V)[:, 2].max())


def initial_pose(
    model: Any,
    energy: SilhouetteEnergy,
    *,
    shape: Any = None,
    level: int | None = None,
    voxel_size: float = 0.03,
    scale_from_height: bool = True,
    method: str = "bobyqa",
) -> InitialPose:
    """Locate the actor in an init frame and fit a first pose, both facings tried.

    Parameters
    ----------
    model : BodyModel
    energy : SilhouetteEnergy
        An init frame; its coarsest-but-one level carves the hull.
    shape : BodyShape, optional
        Start shape; default ``BodyShape.identity(model)`` from ``model``'s module.
    level : int, optional
        Pyramid level of the facing test; default the coarsest.
    voxel_size : float
        Hull voxel [m].
    scale_from_height : bool
        Scale all bones uniformly by (hull height / template height) first.

    Returns
    -------
    InitialPose
    """
    if not isinstance(energy, SilhouetteEnergy):
        raise TypeError(f"energy must be a SilhouetteEnergy, got {type(energy).__name__}")
    if shape is None:
        from ..body.model import BodyShape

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

    shape: Any
    poses: np.ndarray
    xor_px: np.ndarray
    n_evals: int


def adapt_skeleton(
    model: Any,
    shape: Any,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    *,
    iterations: int = 3,
    levels: Sequence[int] | None = None,
    method: str = "bobyqa",
    max_evals: int = 60,
    blocks: Sequence[Sequence[str]] = SCALE_BLOCKS,
    n_starts: int = 1,
    keep: int = 2,
    start_spread: float = 0.05,
    progress: Callable[[int, float], None] | None = None,
    rng: np.random.Generator | int | None = None,
) -> SkeletonFit:
    """Alternate bone-scale fitting and pose fitting on the init frames (Sect. 6.1).

    Parameters
    ----------
    model, shape
        Body model and start shape.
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
    n_starts : int
        Starts of the alternation: ``shape`` itself and ``n_starts - 1`` random ones,
        its bone scales each multiplied by ``1 + d``, ``d`` uniform in
        ``[-start_spread, start_spread]`` and equal for a segment and its mirror
        image. Every start runs the first iteration; the ``keep`` with the lowest EF
        run the others, and the lowest EF at the end wins. The alternation is a local
        search whose blocks trade against each other (a shorter thorax under longer
        upper arms, a longer pelvis over shorter shanks), so from the uniform scales
        of :func:`initial_pose` it can stop in the wrong trade; measured on a
        simulated actor (init frames, 8 cameras at 512 px), four random starts ended
        at EF 2696-4209 px where the uniform start ended at 2971 and the true scales
        at 2433.
    keep : int
        Starts carried past the first iteration.
    start_spread : float
        Relative spread of the random starts.
    progress : callable ``(iteration, xor_px)``, optional
        After the first iteration of every start, then after every later iteration
        (the lowest EF of the starts kept).
    rng : Generator, int or None
        For the pose fits and the random starts.

    Returns
    -------
    SkeletonFit
        ``n_evals`` counts every start.
    """
    iterations = check_int(iterations, name="iterations", minimum=1)
    if len(poses) != len(energies) or not energies:
        raise ValueError(f"poses and energies must be non-empty and of equal length, got {len(poses)} and {len(energies)}")
    gen = check_rng(rng)
    n_lev = energies[0].n_levels
    if levels is None:
        fine = min(1, n_lev - 1)
        levels = [n_lev - 1] + [max(fine, n_lev - 1 - i) for i in range(1, iterations)]
    n_starts = check_int(n_starts, name="n_starts", minimum=1)
    keep = check_int(keep, name="keep", minimum=1)
    spread = float(start_spread)
    if not 0 <= spread < 1:
        raise ValueError(f"start_spread must be in [0, 1), got {start_spread!r}")
    P0 = [check_pose(p, name=f"poses[{i}]") for i, p in enumerate(poses)]
    mirror = np.asarray(SEGMENT_MIRROR)
    b0 = np.asarray(shape.bone_scales, float)
    starts = [shape]
    for _ in range(n_starts - 1):
        d = gen.uniform(-spread, spread, len(b0))
        starts.append(replace_shape(shape, bone_scales=np.clip(b0 * (1 + 0.5 * (d + d[mirror])), *SCALE_BOUNDS)))
    total = 0

    def iteration(it: int, shape: Any, P: list[np.ndarray]) -> tuple[Any, list[np.ndarray], float]:
        nonlocal total
        lev = int(levels[min(it, len(levels) - 1)])
        bs = fit_bone_scales(model, shape, P, energies, level=lev, method=method, max_evals=max_evals, blocks=blocks)
        shape, P, total = bs.shape, list(bs.poses), total + bs.n_evals
        fits = [fit_pose(model, shape, p, e, levels=[lev], method=method, rng=gen) for p, e in zip(P, energies)]
        total += sum(f.n_evals for f in fits)
        return shape, [f.pose for f in fits], float(sum(f.xor_px for f in fits))

    runs = []
    for sh in starts:
        sh, P, x = iteration(0, sh, P0)
        runs.append((x, sh, P, [x]))
        if progress is not None:
            progress(0, x)
    runs = sorted(runs, key=lambda r: r[0])[:keep]
    for it in range(1, iterations):
        nxt = []
        for _, sh, P, hist in runs:
            sh, P, x = iteration(it, sh, P)
            nxt.append((x, sh, P, hist + [x]))
        runs = nxt
        if progress is not None:
            progress(it, min(r[0] for r in runs))
    _, shape, P, hist = min(runs, key=lambda r: r[0])
    return SkeletonFit(shape, np.array(P), np.array(hist), total)

