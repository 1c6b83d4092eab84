"""Pose tracking over the frames of a take (Sect. 6.2), and the final re-posing.

Sect. 6.2 of the paper tracks the pose frame after frame, each frame's fit starting
from its neighbour's, and after the spatio-temporal FFD fits every frame again with
the final shape. This module is that one home:

- :func:`predict_pose`: the constant-velocity start of a frame;
- :func:`track_poses`: the fit frame after frame in one direction; a frame whose
  energy jumps (above ``retry_ratio`` of the silhouette area and ``retry_factor``
  times the frames before) is refitted from other hypotheses (the previous pose, the
  first result with random restarts, and with keypoints the pose re-initialized from
  the frame's own 3D keypoints, ``reinit``) and the best result is kept. With
  keypoints in the frames' energies (:class:`~toolkit.fit.energy.SilhouetteEnergy`)
  the energy compared is EF plus the keypoint term (:attr:`~.pose.PoseFit.objective`).
  A frame whose pose contradicts its own keypoints (``doubt``: e.g. the hip line turned
  from theirs, a slow drift in a turn that no single frame's energy shows as a jump) is
  refitted from its re-initialization too. The frame after a re-initialized one starts
  from that pose alone (no velocity across the jump);
- :func:`track_from`: forward from a start frame to the end of a span, then backward
  to its beginning (the start frame is the init frame, the only pose located without a
  prediction);
- :func:`repose_frames`: the final pass with the final shape, each frame starting from
  the better (lower EF) of its first-pass pose and the prediction from the final poses
  before it, one sweep at the coarser level and ``sweeps`` at the finest.

The options every fit of a pass shares are one :class:`PoseOptions`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import PARAM_BOUNDS, PARAM_NAMES, check_pose
from ..checks import Progress, check_int, check_rng, say
from .energy import SilhouetteEnergy
from .pose import PoseFit, fit_pose

__all__ = ["PoseOptions", "TrackResult", "predict_pose", "repose_frames", "track_from", "track_poses"]

#: A frame's energy, looked up by frame index (read lazily, e.g. through a cache).
EnergyOf = Callable[[int], SilhouetteEnergy]

#: A frame's pose re-initialized from its own keypoints, by frame index (None: none).
ReinitOf = Callable[[int], "np.ndarray | None"]

#: Whether a fitted pose ``(35,)`` of a frame contradicts that frame's own observations.
DoubtOf = Callable[[int, np.ndarray], bool]


@dataclass(frozen=True)
class PoseOptions:
    """Options of every pose fit of a tracking pass (see :func:`toolkit.fit.pose.fit_pose`).

    Attributes
    ----------
    method : str
        Optimizer ('bobyqa', 'sbplx', 'neldermead' or 'lbfgs').
    max_evals : int
        Evaluation budget per pose block.
    sweeps : int
        Passes over the pose blocks per level (in :func:`repose_frames`: at the finest
        level only, one at the levels above).
    twist_weight : float
        Weight of the limb-twist prior [1 / rad**2] (:func:`toolkit.fit.priors.twist_penalty`).
    """

    method: str = "bobyqa"
    max_evals: int = 80
    sweeps: int = 2
    twist_weight: float = 0.0

    def fit(self, model: BodyModel, shape: BodyShape, pose0: np.ndarray, energy: SilhouetteEnergy, *,
            levels: Sequence[int], rng: np.random.Generator, sweeps: int | None = None,
            n_restarts: int = 0) -> PoseFit:
        """:func:`toolkit.fit.pose.fit_pose` with these options (``sweeps`` overrides)."""
        return fit_pose(model, shape, pose0, energy, levels=levels, method=self.method, max_evals=self.max_evals,
                        sweeps=self.sweeps if sweeps is None else sweeps, twist_weight=self.twist_weight,
                        n_restarts=n_restarts, rng=rng)


class TrackResult(NamedTuple):
    """Result of :func:`track_poses`, :func:`track_from` and :func:`repose_frames`.

    Attributes
    ----------
    poses : (m, 35) float64
        One pose per frame, in the order of ``frames``.
    xor_px : (m,) int64
        EF per frame at the last fitting level [px].
    retried : (m,) bool
        Frames refitted from other hypotheses.
    n_evals : int
    frames : (m,) int64
        The frame indices of the rows.
    reinitialized : (m,) bool or None
        Frames whose kept pose came from the re-initialization from their own
        keypoints (None where the pass had no ``reinit``).
    """

    poses: np.ndarray
    xor_px: np.ndarray
    retried: np.ndarray
    n_evals: int
    frames: np.ndarray
    reinitialized: np.ndarray | None = None


def predict_pose(previous: Sequence[np.ndarray]) -> np.ndarray:
    """Constant-velocity prediction from the earlier frames' poses (last one last).

    One earlier pose: that pose. Two or more: ``2 p[-1] - p[-2]``, clipped to the joint
    limits.
    """
    if len(previous) == 0:
        raise ValueError("previous must hold at least one pose")
    p1 = check_pose(previous[-1], name="previous[-1]")
    if len(previous) == 1:
        return p1
    p2 = check_pose(previous[-2], name="previous[-2]")
    return np.clip(2 * p1 - p2, PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1])


def _objective(model: BodyModel, shape: BodyShape, pose: np.ndarray, energy: SilhouetteEnergy, level: int) -> float:
    """EF of a pose plus its keypoint term (none without keypoints) at ``level``."""
    body = model.evaluate(shape, pose)
    kp = energy.keypoint_cost(body.joints, rotations=body.segment_transforms[:, :3, :3], level=level)
    return float(energy.xor(body.V, model.faces, level=level).total) + kp


def _silhouette_area(energy: SilhouetteEnergy, level: int) -> int:
    return int(sum(int(m.sum()) for m in energy.level(level).masks))


def track_poses(
    model: BodyModel,
    shape: BodyShape,
    energies: Sequence[SilhouetteEnergy] | EnergyOf,
    start_pose: np.ndarray,
    *,
    frames: Sequence[int] | None = None,
    levels: Sequence[int] | None = None,
    options: PoseOptions = PoseOptions(),
    retry_ratio: float = 0.05,
    retry_factor: float = 1.5,
    reinit: ReinitOf | None = None,
    doubt: DoubtOf | None = None,
    rng: np.random.Generator | int | None = None,
    progress: Progress | None = None,
    history: Sequence[np.ndarray] | None = None,
) -> TrackResult:
    """Fit a pose to every frame in turn, each starting from a prediction.

    Parameters
    ----------
    model : BodyModel
    shape : BodyShape
    energies : sequence of SilhouetteEnergy, or callable ``frame -> SilhouetteEnergy``
        The frames' energies in tracking order, or a lookup by frame index (loaded
        lazily; give ``frames`` with it).
    start_pose : (35,) float
        The pose the first frame starts from (e.g. the init-frame fit).
    frames : sequence of int, optional
        The frame indices in tracking order (any direction); default
        ``range(len(energies))``. Required with a callable.
    levels : sequence of int, optional
        Pyramid levels, coarse first (default: :func:`toolkit.fit.pose.fit_pose`'s).
    options : PoseOptions
    retry_ratio, retry_factor : float
        A frame is retried from the other hypotheses (the previous pose, and the first
        result refitted with random restarts of every block) when its XOR exceeds both
        ``retry_ratio`` times its silhouette area and ``retry_factor`` times the median
        XOR of the frames before it (what this scene and model reach when tracking
        goes well; the first frame compares with the area only). With keypoints in the
        energies, EF plus the keypoint term is compared instead of EF.
    reinit : callable ``frame -> (35,) float or None``, optional
        The frame's pose from its own keypoints (e.g.
        :func:`toolkit.fit.keypoint_start.pose_from_keypoints`): one more hypothesis of
        a retried frame, the re-initialization. Called only for retried frames.
    doubt : callable ``(frame, pose) -> bool``, optional
        Whether a frame's fitted pose contradicts the frame's own keypoints (e.g.
        :func:`toolkit.fit.keypoint_checks.hip_line_turn_deg` above a limit). Such a frame,
        when its energy did not jump, is refitted from ``reinit`` alone, and the result
        kept if its energy is lower (counted as retried). Used only with ``reinit``.
    rng : Generator, int or None
        For the restarts.
    progress : Progress, optional
        One line per frame.
    history : sequence of (35,) float, optional
        The poses of the frames tracked just before ``frames`` (tracking order, last one
        last; a chunk continuing another's track, :mod:`toolkit.fit.chunks`): the first
        frames are then predicted from them as in one unbroken track, and
        ``start_pose`` is not used.

    Returns
    -------
    TrackResult
    """
    gen = check_rng(rng)
    past = [] if history is None else [check_pose(p, name="history") for p in history][-2:]
    if callable(energies) and not isinstance(energies, Sequence):
        if frames is None:
            raise ValueError("frames is required when energies is a callable")
        order = [check_int(f, name="frames", minimum=0) for f in frames]
        get = energies
    else:
        order = list(range(len(energies))) if frames is None else [int(f) for f in frames]
        if len(order) != len(energies):
            raise ValueError(f"frames must give one index per energy, got {len(order)} for {len(energies)}")
        by_frame = dict(zip(order, energies))
        get = by_frame.__getitem__
    m = len(order)
    poses: list[np.ndarray] = []
    xors = np.zeros(m, dtype=np.int64)
    objectives = np.zeros(m)
    retried = np.zeros(m, dtype=bool)
    reinitialized = np.zeros(m, dtype=bool)
    total = 0
    start = check_pose(start_pose, name="start_pose")
    for i, frame in enumerate(order):
        e = get(frame)
        lv = (list(range(e.n_levels - 1, 0, -1)) or [0]) if levels is None else list(levels)
        # after a re-initialization the previous frames give no velocity: predict from the last pose
        pred = predict_pose((past + poses)[-(1 if i and reinitialized[i - 1] else 2):]) if past or poses else start
        r = options.fit(model, shape, pred, e, levels=lv, rng=gen)
        total += r.n_evals
        area = max(_silhouette_area(e, lv[-1]), 1)
        typical = float(np.median(objectives[:i])) if i else 0.0
        jumped = r.objective > retry_ratio * area and r.objective > retry_factor * typical
        doubted = not jumped and reinit is not None and doubt is not None and bool(doubt(frame, r.pose))
        if jumped or doubted:
            retried[i] = True
            hyps = []
            if jumped:
                hyps = [((past + poses)[-1], 2)] if past or poses else []
                hyps.append((r.pose, 2))  # the first result itself, refitted with restarts
            p_kp = reinit(frame) if reinit is not None else None
            if p_kp is not None:
                hyps.append((check_pose(p_kp, name=f"reinit({frame})"), 0))
            for j, (h, restarts) in enumerate(hyps):
                r2 = options.fit(model, shape, h, e, levels=lv, n_restarts=restarts, rng=gen)
                total += r2.n_evals
                if r2.objective < r.objective:
                    r = r2
                    reinitialized[i] = p_kp is not None and j == len(hyps) - 1
            if reinitialized[i]:
                why = "its pose disagreed with them" if doubted else f"energy {typical:.0f} px typical"
                say(progress, f"frame {frame}: re-initialized from its keypoints ({why}; energy now "
                               f"{r.objective:.0f} px)")
        poses.append(r.pose)
        xors[i] = r.xor_px
        objectives[i] = r.objective
        say(progress, f"pose frame {frame}: EF {r.xor_px} px" + (f", keypoints {r.keypoint_px:.0f} px"
                                                                  if e.has_keypoints else ""))
    P = np.array(poses) if poses else np.zeros((0, len(PARAM_NAMES)))
    return TrackResult(P, xors, retried, total, np.asarray(order, dtype=np.int64),
                       reinitialized if reinit is not None else None)


def track_from(
    model: BodyModel,
    shape: BodyShape,
    energies: EnergyOf,
    start_pose: np.ndarray,
    *,
    start_frame: int,
    span: tuple[int, int],
    levels: Sequence[int] | None = None,
    options: PoseOptions = PoseOptions(),
    reinit: ReinitOf | None = None,
    doubt: DoubtOf | None = None,
    rng: np.random.Generator | int | None = None,
    progress: Progress | None = None,
) -> TrackResult:
    """Track forward from ``start_frame`` to the end of ``span``, then backward to its start.

    Callable on a chunk of a take: ``start_frame`` and ``start_pose`` may be any frame
    and its pose (an init frame's fit, a pose from keypoints, a neighbouring chunk's
    last pose), ``span`` the chunk's frames.

    Parameters
    ----------
    model, shape, energies, levels, options, reinit, doubt, rng, progress
        As :func:`track_poses` (``energies`` by frame index).
    start_pose : (35,) float
        The pose of ``start_frame`` before tracking (the init-frame fit).
    start_frame : int
        Where tracking starts (an init frame).
    span : (a, b) int
        Half-open range of frames to track. Forward runs over ``start_frame .. b - 1``
        from ``start_pose``; backward over ``start_frame - 1`` down to ``a``, from the
        forward pass's pose of ``start_frame`` (``start_pose`` if it has none).

    Returns
    -------
    TrackResult
        Rows sorted by frame.
    """
    a, b = span
    gen = check_rng(rng)
    fwd = list(range(start_frame, b))
    bwd = list(range(start_frame - 1, a - 1, -1))
    parts = []
    if fwd:
        parts.append(track_poses(model, shape, energies, start_pose, frames=fwd, levels=levels, options=options,
                                 reinit=reinit, doubt=doubt, rng=gen, progress=progress))
    if bwd:
        back_start = parts[0].poses[0] if parts else start_pose
        parts.append(track_poses(model, shape, energies, back_start, frames=bwd, levels=levels, options=options,
                                 reinit=reinit, doubt=doubt, rng=gen, progress=progress))
    if not parts:
        return TrackResult(np.zeros((0, len(PARAM_NAMES))), np.zeros(0, np.int64), np.zeros(0, bool), 0,
                           np.zeros(0, np.int64))
    frames = np.concatenate([p.frames for p in parts])
    o = np.argsort(frames, kind="stable")
    re = None if reinit is None else np.concatenate([p.reinitialized for p in parts])[o]
    return TrackResult(np.concatenate([p.poses for p in parts])[o], np.concatenate([p.xor_px for p in parts])[o],
                       np.concatenate([p.retried for p in parts])[o], sum(p.n_evals for p in parts), frames[o], re)


def repose_frames(
    model: BodyModel,
    shape: BodyShape,
    energies: EnergyOf,
    first_pass: Mapping[int, np.ndarray],
    *,
    frames: Sequence[int],
    levels: Sequence[int],
    options: PoseOptions = PoseOptions(),
    rng: np.random.Generator | int | None = None,
    progress: Progress | None = None,
) -> TrackResult:
    """The final pose pass with the final shape (after the spatio-temporal FFD).

    Each frame, in the order given, starts from the better of two starts at
    ``levels[0]``: its first-pass pose (fitted with the shape before the FFD) and the
    constant-velocity prediction from the final poses of the two frames before it
    (where already re-posed). It is fitted with one sweep at every level but the last,
    then ``options.sweeps`` at the last.

    Parameters
    ----------
    model, shape, energies, options, rng, progress
        As :func:`track_poses` (``energies`` by frame index).
    first_pass : mapping of frame index to (35,) float
        The tracked poses; must hold every frame of ``frames``.
    frames : sequence of int
        The frames to re-pose, in order.
    levels : sequence of int
        Pyramid levels, coarse first.

    Returns
    -------
    TrackResult
        ``retried`` all False.
    """
    gen = check_rng(rng)
    levels = list(levels)
    if not levels:
        raise ValueError("levels must not be empty")
    final: dict[int, np.ndarray] = {}
    xors, total = [], 0
    for f in frames:
        e = energies(f)
        starts = [first_pass[f]]
        prev = [final[g] for g in (f - 2, f - 1) if g in final]
        if prev:
            starts.append(predict_pose(prev))
        ef = [_objective(model, shape, p, e, levels[0]) for p in starts]
        p = starts[int(np.argmin(ef))]
        if len(levels) > 1:  # one sweep at the coarser levels, the full count at the finest
            r = options.fit(model, shape, p, e, levels=levels[:-1], sweeps=1, rng=gen)
            p, total = r.pose, total + r.n_evals
        r = options.fit(model, shape, p, e, levels=levels[-1:], rng=gen)
        total += r.n_evals
        final[f] = r.pose
        xors.append(r.xor_px)
        say(progress, f"final pose frame {f}: EF {r.xor_px} px")
    m = len(final)
    P = np.array([final[f] for f in frames]) if m else np.zeros((0, len(PARAM_NAMES)))
    return TrackResult(P, np.asarray(xors, dtype=np.int64), np.zeros(m, bool), total, np.asarray(list(frames), np.int64))
