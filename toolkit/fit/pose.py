"""Pose estimation of one frame by silhouette analysis-by-synthesis (Sect. 6, 6.2).

For one frame, :func:`fit_pose` minimizes EF (the silhouette XOR, :mod:`.energy`) over
the 35 pose parameters of the skeleton, block by block in the skeleton's hierarchy
(:data:`.blocks.POSE_BLOCKS`: the root first, then the torso, the head, upper arms and
thighs, forearms and shanks, hands and feet), coarse to fine over the image pyramid.
While a block is optimized only the segments it moves are evaluated and rasterized:
the silhouettes of the other segments are rendered once per block and ORed in
(:class:`.blocks.SegmentSplit`).

Steps are matched to the pyramid level: a translation step of one pixel at the actor
[m], an angle step of one pixel at the lever arm of the moved segments [rad]. The
derivative-free method (BOBYQA by default) minimizes the XOR count itself; the
quasi-Newton one (L-BFGS with central differences) minimizes the distance-weighted
XOR (:meth:`SilhouetteEnergy.smooth`), whose gradient still points the right way when
a limb is several pixels off (measured comparison in ``docs/EXPERIMENTS.md``; BOBYQA
is the default).

The limb-twist prior (:func:`.priors.twist_penalty`) is added to EF in every block
that moves a twist (``twist_weight``); ``xor_px`` stays EF itself. Tracking over
frames is :mod:`.tracking`.

Keypoints (issue 14): when the frame's energy holds 2D keypoints
(:attr:`SilhouetteEnergy.keypoints`), every block that moves one of the 13 keypoint
joints also minimizes :meth:`SilhouetteEnergy.keypoint_cost`, the weighted, robust
reprojection error of the model's joints, in pixels of EF; ``keypoint_px`` of the
result is that term. It keeps the fit off the silhouette's blind spots: a body seen
from behind, legs exchanged, an arm in front of the trunk.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import SEGMENT_JOINT, SEGMENT_NAMES, check_pose, forward_kinematics
from ..checks import check_array, check_int, check_rng
from .blocks import POSE_BLOCKS, SegmentSplit, block_bounds, block_steps, evaluate_segments, moved_segments, param_indices
from .energy import SilhouetteEnergy
from .optimize import minimize
from .priors import TWIST_INDICES, twist_penalty

__all__ = ["PoseFit", "fit_pose", "fit_pose_block"]

#: Blocks of these joints move none of the 13 keypoint joints (the keypoint term is a constant there).
_NO_KEYPOINT_JOINTS = frozenset({"wrist_l", "wrist_r", "ankle_l", "ankle_r"})


class PoseFit(NamedTuple):
    """Result of :func:`fit_pose` and :func:`fit_pose_block`.

    Attributes
    ----------
    pose : (35,) float64
        The fitted pose [m], [rad].
    xor_px : int
        EF at the finest level used [px], summed over cameras.
    n_evals : int
        Energy evaluations spent.
    keypoint_px : float
        The keypoint term at that level [px of EF] (:meth:`SilhouetteEnergy.keypoint_cost`;
        0 without keypoints).
    """

    pose: np.ndarray
    xor_px: int
    n_evals: int
    keypoint_px: float = 0.0

    @property
    def objective(self) -> float:
        """EF plus the keypoint term [px]: what a fit with keypoints minimizes (priors aside)."""
        return float(self.xor_px) + float(self.keypoint_px)


def fit_pose_block(
    model: BodyModel,
    shape: BodyShape,
    pose: Any,
    energy: SilhouetteEnergy,
    joints: Sequence[str],
    *,
    level: int = 0,
    method: str = "bobyqa",
    max_evals: int = 120,
    n_restarts: int = 0,
    twist_weight: float = 0.0,
    rng: np.random.Generator | int | None = None,
) -> PoseFit:
    """Optimize the parameters of ``joints`` only, the rest of the pose held.

    Parameters
    ----------
    model : BodyModel
    shape : BodyShape
    pose : (35,) float
        The start, also the value of every parameter not in the block.
    energy : SilhouetteEnergy
        The frame's silhouettes.
    joints : sequence of str
        The block, e.g. ``('shoulder_l',)``.
    level : int
        Pyramid level (0 = full resolution).
    method : {'bobyqa', 'sbplx', 'neldermead', 'lbfgs'}
        ``'lbfgs'`` minimizes the distance-weighted XOR, the others EF itself.
    max_evals, n_restarts, rng
        Budget, restarts and their randomness (:func:`toolkit.fit.optimize.minimize`).
    twist_weight : float
        Weight of the twist prior added to the energy (:func:`.priors.twist_penalty`,
        [1 / rad**2]); 0 fits EF alone. ``xor_px`` is EF without it.

    Returns
    -------
    PoseFit
        With ``xor_px`` at ``level``.
    """
    if not isinstance(energy, SilhouetteEnergy):
        raise TypeError(f"energy must be a SilhouetteEnergy, got {type(energy).__name__}")
    p0 = check_pose(pose)
    idx = param_indices(joints)
    segs = moved_segments(joints)
    split = SegmentSplit(model.faces, model.vertex_segment, segs)
    body = model.evaluate(shape, p0)
    V0, J0 = np.asarray(body.V), np.asarray(body.joints)
    base = energy.render(V0, split.faces_fixed, level=level)
    px = energy.pixel_size_m(J0[0], level=level)
    steps = block_steps(idx, V0, J0, split, px)
    smooth = method == "lbfgs"
    partial = segs if len(segs) < len(SEGMENT_NAMES) else None
    tw = float(check_array(twist_weight, name="twist_weight", shape=()))
    if not tw >= 0:
        raise ValueError(f"twist_weight must be >= 0, got {twist_weight!r}")
    if not np.isin(idx, TWIST_INDICES).any():
        tw = 0.0  # the block holds every twist: the prior is a constant
    kp = energy.has_keypoints and not set(joints) <= _NO_KEYPOINT_JOINTS

    def kp_cost(p: np.ndarray, positions: np.ndarray | None = None, rotations: np.ndarray | None = None) -> float:
        if not energy.has_keypoints:
            return 0.0
        if positions is None or rotations is None:
            kin = forward_kinematics(model.skeleton, p, bone_scales=shape.bone_scales, joint_offsets=shape.joint_offsets)
            positions, rotations = kin.positions, kin.rotations[list(SEGMENT_JOINT)]
        return energy.keypoint_cost(positions, rotations=rotations, level=level)

    def f(x: np.ndarray) -> float:
        p = p0.copy()
        p[idx] = x
        if kp:
            body = model.evaluate(shape, p) if partial is None else model.evaluate(shape, p, segments=partial)
            V, F = np.asarray(body.V), np.asarray(body.F)
            extra = energy.keypoint_cost(body.joints, rotations=body.segment_transforms[:, :3, :3], level=level)
        else:
            V, F = evaluate_segments(model, shape, p, partial)
            extra = 0.0
        return (energy.value(V, F, level=level, base=base, smooth=smooth) + twist_penalty(p, energy, level=level, weight=tw)
                + extra)

    lo, hi = block_bounds(idx, p0[idx])
    res = minimize(f, p0[idx], lower=lo, upper=hi, step=steps, method=method, max_evals=max_evals, stop_value=0.0,
                   n_restarts=n_restarts, perturbation=6 * steps, rng=rng)
    out = p0.copy()
    out[idx] = res.x
    if smooth:
        xor = int(energy.xor(model.evaluate(shape, out).V, model.faces, level=level).total)
        n = res.n_evals + 1
        # Keep the start if the block made things worse (possible with the smoothed energy).
        x0 = int(energy.xor(V0, model.faces, level=level).total)
        k_out, k0 = kp_cost(out), kp_cost(p0, J0, np.asarray(body.segment_transforms)[:, :3, :3])
        if x0 + k0 < xor + k_out:
            return PoseFit(p0, x0, n + 1, k0)
        return PoseFit(out, xor, n, k_out)
    k_out = kp_cost(out)
    return PoseFit(out, int(round(res.fun - twist_penalty(out, energy, level=level, weight=tw) - k_out)), res.n_evals,
                   k_out)


def fit_pose(
    model: BodyModel,
    shape: BodyShape,
    pose0: Any,
    energy: SilhouetteEnergy,
    *,
    levels: Sequence[int] | None = None,
    blocks: Sequence[Sequence[str]] = POSE_BLOCKS,
    method: str = "bobyqa",
    max_evals: int = 80,
    n_restarts: int = 0,
    sweeps: int = 2,
    twist_weight: float = 0.0,
    rng: np.random.Generator | int | None = None,
) -> PoseFit:
    """Fit all 35 pose parameters to one frame, hierarchically and coarse to fine.

    Parameters
    ----------
    model : BodyModel
    shape : BodyShape
    pose0 : (35,) float
        Start (a prediction).
    energy : SilhouetteEnergy
        The frame's silhouettes.
    levels : sequence of int, optional
        Pyramid levels to run, coarse first; default all levels of ``energy`` from the
        coarsest down to 1 (or 0 with a single level).
    blocks : sequence of sequence of str
        Joint blocks in order (:data:`.blocks.POSE_BLOCKS`).
    method, max_evals, n_restarts, rng
        Per block, see :func:`fit_pose_block`.
    sweeps : int
        Passes over all blocks per level (a later pass corrects the root and torso
        once the limbs are in place).
    twist_weight : float
        The twist prior's weight (:func:`.priors.twist_penalty`); 0 (default) fits EF alone.

    Returns
    -------
    PoseFit
        ``xor_px`` at the last level of ``levels``.
    """
    if not isinstance(energy, SilhouetteEnergy):
        raise TypeError(f"energy must be a SilhouetteEnergy, got {type(energy).__name__}")
    gen = check_rng(rng)
    if levels is None:
        levels = list(range(energy.n_levels - 1, 0, -1)) or [0]
    pose = check_pose(pose0, name="pose0")
    total = 0
    xor = -1
    kp = 0.0
    sweeps = check_int(sweeps, name="sweeps", minimum=1)
    for lev in levels:
        for _ in range(sweeps):
            for blk in blocks:
                r = fit_pose_block(model, shape, pose, energy, blk, level=lev, method=method, max_evals=max_evals,
                                   n_restarts=n_restarts, twist_weight=twist_weight, rng=gen)
                pose, xor, total, kp = r.pose, r.xor_px, total + r.n_evals, r.keypoint_px
            if xor == 0 and not energy.has_keypoints:
                break
    if xor < 0:
        body = model.evaluate(shape, pose)
        xor = int(energy.xor(body.V, model.faces, level=levels[-1]).total)
        kp = energy.keypoint_cost(body.joints, rotations=body.segment_transforms[:, :3, :3], level=levels[-1])
    return PoseFit(pose, xor, total, kp)
