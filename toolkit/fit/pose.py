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
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import SEGMENT_NAMES, check_pose
from ..checks import check_array, check_int, check_rng
from .blocks import POSE_BLOCKS, SegmentSplit, block_bounds, block_steps, evaluate_segments, moved_segments, param_indices
from .energy import SilhouetteEnergy
from .optimize import minimize
from .priors import TWIST_INDICES, twist_penalty

__all__ = ["PoseFit", "fit_pose", "fit_pose_block"]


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
    """

    pose: np.ndarray
    xor_px: int
    n_evals: int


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

    def f(x: np.ndarray) -> float:
        p = p0.copy()
        p[idx] = x
        V, F = evaluate_segments(model, shape, p, partial)
        return energy.value(V, F, level=level, base=base, smooth=smooth) + twist_penalty(p, energy, level=level, weight=tw)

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
        if x0 < xor:
            return PoseFit(p0, x0, n + 1)
        return PoseFit(out, xor, n)
    return PoseFit(out, int(round(res.fun - twist_penalty(out, energy, level=level, weight=tw))), res.n_evals)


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
    sweeps = check_int(sweeps, name="sweeps", minimum=1)
    for lev in levels:
        for _ in range(sweeps):
            for blk in blocks:
                r = fit_pose_block(model, shape, pose, energy, blk, level=lev, method=method, max_evals=max_evals,
                                   n_restarts=n_restarts, twist_weight=twist_weight, rng=gen)
                pose, xor, total = r.pose, r.xor_px, total + r.n_evals
            if xor == 0:
                break
    if xor < 0:
        xor = int(energy.xor(model.evaluate(shape, pose).V, model.faces, level=levels[-1]).total)
    return PoseFit(pose, xor, total)
