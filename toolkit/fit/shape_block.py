"""Shape parameters fitted over several frames at once (Sect. 6.1, 6.2).

:func:`fit_shape_block` is the shared engine of the shape fits: a block of shape
values (bone scales in :mod:`.skeleton_scale`, a segment's B-spline control values in
:mod:`.spatio_temporal`) is fitted against the sum of EF over several frames with
their poses held, rendering only the segments the block changes; optionally some pose
parameters of every frame are fitted with it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import PARAM_BOUNDS, PARAM_NAMES, SEGMENT_NAMES
from .blocks import SegmentSplit, evaluate_segments, moved_segments
from .energy import SilhouetteEnergy
from .optimize import minimize

__all__ = ["ShapeBlockFit", "fit_shape_block", "replace_shape"]


def replace_shape(shape: BodyShape, **changes: Any) -> BodyShape:
    """A copy of ``shape`` with some fields replaced (e.g. ``bone_scales=...``)."""
    if not isinstance(shape, BodyShape):
        raise TypeError(f"shape must be a BodyShape, got {type(shape).__name__}")
    return shape._replace(**changes)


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
    model: BodyModel,
    shape: BodyShape,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    x0: Any,
    apply: Callable[[BodyShape, np.ndarray], BodyShape],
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
    penalty: Callable[[np.ndarray], float] | None = None,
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
        As :func:`.optimize.minimize`; ``'lbfgs'`` uses the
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
    penalty : callable ``x_block -> float``, optional
        A prior on the block's values [px], added to the sum of EF (e.g. keeping joint
        offsets small); ``xor_px`` of the result leaves it out.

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

    def apply_block(sh: BodyShape, x: np.ndarray) -> BodyShape:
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
        return tot if penalty is None else tot + float(penalty(np.asarray(x[:nb])))

    res = minimize(f, x0, lower=lower, upper=upper, step=step, method=method, max_evals=max_evals,
                   stop_value=0.0 if penalty is None else None)
    xor = res.fun if penalty is None else res.fun - float(penalty(np.asarray(res.x[:nb])))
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
