"""Pose estimation by silhouette analysis-by-synthesis (Sect. 6, 6.2), and tracking.

For one frame, :func:`fit_pose` minimizes EF (the silhouette XOR, :mod:`.energy`) over
the 35 pose parameters of the skeleton, block by block in the skeleton's hierarchy
(:data:`POSE_BLOCKS`: the root first, then the torso, the head, upper arms and thighs,
forearms and shanks, hands and feet), coarse to fine over the image pyramid. While a
block is optimized only the segments it moves are evaluated and rasterized: the
silhouettes of the other segments are rendered once per block and ORed in
(:class:`SegmentSplit`).

Steps are matched to the pyramid level: a translation step of one pixel at the actor
[m], an angle step of one pixel at the lever arm of the moved segments [rad]. The
derivative-free method (BOBYQA by default) minimizes the XOR count itself; the
quasi-Newton one (L-BFGS with central differences) minimizes the distance-weighted
XOR (:meth:`SilhouetteEnergy.smooth`), whose gradient still points the right way when
a limb is several pixels off. Measured on a synthetic frame (8 cameras at 256 px,
root off by 6 cm and 0.1 rad, four joints off by 0.2-0.3 rad, levels 2-1-0): BOBYQA
ended at 370 XOR pixels after 810 evaluations (1.0 s), L-BFGS at 355 after 4530
(5.3 s); BOBYQA is the default.

A silhouette hardly shows a limb's twist about its own long axis, so EF alone lets
the upper arms' and legs' twists drift while their neighbours compensate (on the
simulated walk, a root heading 0.2 rad off with the hips twisted 0.2 rad back). An
optional prior, :func:`twist_penalty`, holds those twists near neutral as the pose
priors of body trackers do; it is added to EF in every block that moves a twist
(``twist_weight``), and ``xor_px`` stays EF itself.

:func:`track_poses` runs the fit frame after frame, starting each frame from a
constant-velocity prediction; a frame whose XOR stays above ``retry_ratio`` of the
silhouette area is refitted from other hypotheses (the previous pose, zero velocity,
limbs perturbed) and the best result is kept.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

from ..body.skeleton import (
    JOINT_NAMES,
    JOINT_PARENTS,
    PARAM_BOUNDS,
    PARAM_NAMES,
    SEGMENT_JOINT,
    SEGMENT_NAMES,
    check_pose,
)
from ..checks import check_array, check_int, check_rng
from .energy import SilhouetteEnergy
from .optimize import minimize, minimize_with_restarts

__all__ = [
    "POSE_BLOCKS",
    "TWIST_PARAMS",
    "PoseFit",
    "SegmentSplit",
    "TrackResult",
    "evaluate_segments",
    "fit_pose",
    "fit_pose_block",
    "moved_segments",
    "param_indices",
    "predict_pose",
    "track_poses",
    "turn_heading",
    "twist_penalty",
]

#: Blocks of joints whose parameters are optimized together, in hierarchy order.
POSE_BLOCKS: tuple[tuple[str, ...], ...] = (
    ("root",),
    ("spine", "chest"),
    ("neck",),
    ("shoulder_l", "elbow_l"),
    ("shoulder_r", "elbow_r"),
    ("hip_l", "knee_l"),
    ("hip_r", "knee_r"),
    ("wrist_l",),
    ("wrist_r",),
    ("ankle_l",),
    ("ankle_r",),
)
"""Root, torso, head, then each arm (upper arm with forearm: the elbow's hinge and the
shoulder's twist are only observable together), each leg (thigh with shank), then the
hands and feet. Measured on a synthetic frame, pairing a limb's two joints lowered the
XOR left after the fit by about 20 % against one block per joint."""

#: The limbs' twists about their own long axes (upper arm, leg). A silhouette barely
#: shows them: a round limb looks the same however it is turned, so the fit drifts
#: along them and the neighbours compensate (a tracked heading off while the hips
#: twist the other way to make up for it). ``twist_weight`` of :func:`fit_pose`
#: holds them near neutral, as pose priors of body trackers do.
TWIST_PARAMS: tuple[str, ...] = ("shoulder_l_rz", "shoulder_r_rz", "hip_l_rz", "hip_r_rz")

#: The root translation is not limited by anatomy: a fit may move it this far [m]
#: from its start (the actor cannot jump further between frames).
ROOT_RANGE_M = 0.5


def param_indices(joints: Sequence[str]) -> np.ndarray:
    """Indices in :data:`PARAM_NAMES` of the degrees of freedom of ``joints``.

    ``'root'`` gives its translation and rotation (6 parameters).
    """
    out = []
    for j in joints:
        if j not in JOINT_NAMES:
            raise ValueError(f"joints: unknown joint {j!r} (expected one of {JOINT_NAMES})")
        out += [i for i, n in enumerate(PARAM_NAMES) if n.rsplit("_", 1)[0] == j]
    return np.asarray(out, dtype=np.int64)


def _descendants(joint: int) -> set[int]:
    out = {joint}
    for j in range(len(JOINT_NAMES)):
        p = j
        while p >= 0:
            if p == joint:
                out.add(j)
                break
            p = JOINT_PARENTS[p]
    return out


def moved_segments(joints: Sequence[str]) -> np.ndarray:
    """Segments (indices into :data:`SEGMENT_NAMES`) that the joints' parameters move."""
    js: set[int] = set()
    for j in joints:
        if j not in JOINT_NAMES:
            raise ValueError(f"joints: unknown joint {j!r}")
        js |= _descendants(JOINT_NAMES.index(j))
    return np.asarray([s for s, j in enumerate(SEGMENT_JOINT) if j in js], dtype=np.int64)


class SegmentSplit:
    """The template split into moving segments and the fixed rest.

    Parameters
    ----------
    faces : (m, 3) int
        The body's triangles.
    vertex_segment : (n,) int
        Segment index of every vertex.
    segments : sequence of int
        The moving segments.

    Attributes
    ----------
    vertices : (k,) int64
        Indices of the moving segments' vertices.
    faces_moving : (m1, 3) int64
        Their triangles, indexing ``V[vertices]``.
    faces_fixed : (m2, 3) int64
        The other triangles, indexing the full ``V``.
    """

    def __init__(self, faces: Any, vertex_segment: Any, segments: Sequence[int]) -> None:
        F = np.asarray(faces, dtype=np.int64)
        seg = np.asarray(vertex_segment, dtype=np.int64)
        moving_v = np.isin(seg, np.asarray(segments, dtype=np.int64))
        moving_f = moving_v[F].all(axis=1)
        self.segments = np.asarray(segments, dtype=np.int64)
        self.vertices = np.flatnonzero(moving_v)
        remap = np.full(len(seg), -1, dtype=np.int64)
        remap[self.vertices] = np.arange(len(self.vertices))
        self.faces_moving = remap[F[moving_f]]
        self.faces_fixed = F[~moving_f]


def evaluate_segments(model: Any, shape: Any, pose: np.ndarray, segments: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Posed ``(V, F)`` of ``segments`` only (the body model's partial evaluation); all if None."""
    body = model.evaluate(shape, pose) if segments is None else model.evaluate(shape, pose, segments=segments)
    return np.asarray(body.V), np.asarray(body.F)


class _HeldChildren:
    """Recompute child joints' angles so their world orientation survives a root turn.

    The root's children here have the world as their frame (``A = I``), so a child's
    world rotation is ``R_root @ L_child``; keeping it under a new root rotation
    ``R'`` means ``L' = R'^T R_root L_child``, read back as the joint's x-y-z Euler
    angles (:func:`toolkit.body.skeleton.joint_rotations` conventions).
    """

    def __init__(self, pose: np.ndarray, joints: Sequence[str]) -> None:
        from ..body.skeleton import joint_rotations

        for j in joints:
            if j not in ("hip_l", "hip_r", "spine"):
                raise ValueError(f"hold_world: {j!r} is not a child joint of the root with 3 angles")
        R = joint_rotations(pose)
        self.R_root = R[0]
        self.children = [(param_indices([j]), R[JOINT_NAMES.index(j)]) for j in joints]

    def apply(self, pose: np.ndarray) -> np.ndarray:
        from scipy.spatial.transform import Rotation

        from ..body.skeleton import joint_rotations

        out = pose.copy()
        D = joint_rotations(pose)[0].T @ self.R_root
        for idx, L in self.children:
            out[idx] = Rotation.from_matrix(D @ L).as_euler("XYZ")
        return np.clip(out, PARAM_BOUNDS[:, 0], PARAM_BOUNDS[:, 1])


def turn_heading(pose: Any, delta: float, *, hold: Sequence[str] = ("hip_l", "hip_r")) -> np.ndarray:
    """The pose with the root turned by ``delta`` about the vertical, children of the
    root in ``hold`` keeping their world orientation.

    ``R_root = Rz Ry Rx``, so a world turn about z adds ``delta`` to ``root_rz``; the
    held joints' angles are recomputed (as for ``hold_world`` of
    :func:`fit_pose_block`), so the pelvis turns over planted legs: a heading
    hypothesis for a frame whose tracked heading drifted while the hips compensated.

    Parameters
    ----------
    pose : (35,) float
        Pose [m], [rad].
    delta : float
        Turn about the world's vertical (z) axis [rad], counter-clockwise from above.
    hold : sequence of str
        Child joints of the root held in world orientation (``'hip_l'``, ``'hip_r'``,
        ``'spine'``); empty turns the whole body.

    Returns
    -------
    (35,) float64
        Clipped to the parameter bounds.
    """
    p0 = check_pose(pose)
    d = float(check_array(delta, name="delta", shape=()))
    out = p0.copy()
    out[PARAM_NAMES.index("root_rz")] += d
    if hold:
        out = _HeldChildren(p0, tuple(hold)).apply(out)
    return out


class PoseFit(NamedTuple):
    """Result of :func:`fit_pose`.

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


def twist_penalty(pose: Any, energy: SilhouetteEnergy, *, level: int = 0, weight: float = 0.0) -> float:
    """The twist prior of a pose at ``level`` [px]: ``weight * outline_px * sum(twist**2)``.

    Parameters
    ----------
    pose : (35,) float
        Pose [m], [rad]; only the :data:`TWIST_PARAMS` count.
    energy : SilhouetteEnergy
        Gives the outline length at ``level`` (:meth:`SilhouetteEnergy.outline_px`).
    level : int
    weight : float
        [1 / rad**2]: a twist of 1 rad costs as much as ``weight`` pixels of error
        along every outline; 0 disables the prior.

    Returns
    -------
    float
        [px], comparable with EF at ``level``.
    """
    if weight == 0.0:
        return 0.0
    p = np.asarray(pose, dtype=float)
    return float(weight) * energy.outline_px(level) * float(np.sum(p[_TWIST_IDX] ** 2))


_TWIST_IDX = np.asarray([PARAM_NAMES.index(n) for n in TWIST_PARAMS], dtype=np.int64)


def _block_bounds(idx: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = PARAM_BOUNDS[idx, 0].copy()
    hi = PARAM_BOUNDS[idx, 1].copy()
    for k, i in enumerate(idx):
        if i < 3:
            lo[k] = max(lo[k], start[k] - ROOT_RANGE_M)
            hi[k] = min(hi[k], start[k] + ROOT_RANGE_M)
    return lo, hi


def _block_steps(idx: np.ndarray, joints: Sequence[str], V: np.ndarray, J: np.ndarray, split: SegmentSplit, px_m: float) -> np.ndarray:
    """One pixel of image motion per parameter: [m] for translations, [rad] for angles."""
    Vm = V[split.vertices]
    steps = np.empty(len(idx))
    for k, i in enumerate(idx):
        if i < 3:
            steps[k] = px_m
            continue
        joint = PARAM_NAMES[i].rsplit("_", 1)[0]
        centre = J[JOINT_NAMES.index(joint)]
        lever = float(np.max(np.linalg.norm(Vm - centre, axis=1))) if len(Vm) else 0.3
        steps[k] = px_m / max(lever, 0.05)
    return steps


def fit_pose_block(
    model: Any,
    shape: Any,
    pose: Any,
    energies: Sequence[SilhouetteEnergy] | SilhouetteEnergy,
    joints: Sequence[str],
    *,
    level: int = 0,
    method: str = "bobyqa",
    max_evals: int = 120,
    n_restarts: int = 0,
    step_scale: float = 1.0,
    only_segments: Sequence[int] | None = None,
    hold_world: Sequence[str] = (),
    twist_weight: float = 0.0,
    rng: np.random.Generator | int | None = None,
) -> PoseFit:
    """Optimize the parameters of ``joints`` only, the rest of the pose held.

    Parameters
    ----------
    model : toolkit.body.model.BodyModel
    shape : toolkit.body.model.BodyShape
    pose : (35,) float
        The start, also the value of every parameter not in the block.
    energies : SilhouetteEnergy or a sequence of one
        The frame's energy (a sequence of several would need as many poses: use
        :func:`fit_pose` per frame).
    joints : sequence of str
        The block, e.g. ``('shoulder_l',)``.
    level : int
        Pyramid level (0 = full resolution).
    method : {'bobyqa', 'sbplx', 'neldermead', 'lbfgs'}
        ``'lbfgs'`` minimizes the distance-weighted XOR, the others EF itself.
    max_evals, n_restarts, rng
        Budget, restarts and their randomness (:func:`minimize_with_restarts`).
    step_scale : float
        Multiplies the one-pixel steps (initial trust region / difference step).
    only_segments : sequence of int, optional
        Render only these segments (nothing else) against the image silhouettes: e.g.
        the root's heading from the torso alone, without the limbs, whose held angles
        otherwise pin the root where they were fitted. ``xor_px`` is then that of the
        whole body at the result.
    hold_world : sequence of str
        With the root block: child joints of the root (``'hip_l'``, ``'hip_r'``) whose
        world orientation is kept while the root turns (their angles are recomputed),
        so the pelvis can turn over planted legs, a move that the root alone (turning
        the feet too) and the hips alone cannot make.
    twist_weight : float
        Weight of the twist prior added to the energy (:func:`twist_penalty`,
        [1 / rad**2]); 0 fits EF alone. ``xor_px`` is EF without it.

    Returns
    -------
    PoseFit
        With ``xor_px`` at ``level``.
    """
    energy = energies[0] if isinstance(energies, Sequence) else energies
    if not isinstance(energy, SilhouetteEnergy):
        raise TypeError(f"energies must be a SilhouetteEnergy, got {type(energy).__name__}")
    p0 = check_pose(pose)
    idx = param_indices(joints)
    if only_segments is None:
        segs = moved_segments(joints)
    else:
        segs = np.asarray(sorted(set(int(s) for s in only_segments)), dtype=np.int64)
    split = SegmentSplit(model.faces, model.vertex_segment, segs)
    body = model.evaluate(shape, p0)
    V0, J0 = np.asarray(body.V), np.asarray(body.joints)
    base = energy.render(V0, split.faces_fixed, level=level) if only_segments is None else None
    px = energy.pixel_size_m(J0[0], level=level)
    steps = _block_steps(idx, joints, V0, J0, split, px) * float(step_scale)
    smooth = method == "lbfgs"
    partial = segs if len(segs) < len(SEGMENT_NAMES) else None
    tw = float(check_array(twist_weight, name="twist_weight", shape=()))
    if not tw >= 0:
        raise ValueError(f"twist_weight must be >= 0, got {twist_weight!r}")
    if not np.isin(idx, _TWIST_IDX).any() and not hold_world:
        tw = 0.0  # the block holds every twist: the prior is a constant

    held = _HeldChildren(p0, hold_world) if hold_world else None
    if held is not None:
        if tuple(joints) != ("root",):
            raise ValueError(f"hold_world needs the root block, got joints {tuple(joints)}")
        # Held children move with the root's rotation: render everything.
        split = SegmentSplit(model.faces, model.vertex_segment, np.arange(len(SEGMENT_NAMES)))
        base, partial = None, None

    def f(x: np.ndarray) -> float:
        p = p0.copy()
        p[idx] = x
        if held is not None:
            p = held.apply(p)
        V, F = evaluate_segments(model, shape, p, partial)
        return energy.value(V, F, level=level, base=base, smooth=smooth) + twist_penalty(p, energy, level=level, weight=tw)

    lo, hi = _block_bounds(idx, p0[idx])
    if n_restarts:
        res = minimize_with_restarts(f, p0[idx], lower=lo, upper=hi, step=steps, method=method, max_evals=max_evals,
                                     n_restarts=n_restarts, perturbation=6 * steps, good_enough=0.0, rng=rng)
    else:
        res = minimize(f, p0[idx], lower=lo, upper=hi, step=steps, method=method, max_evals=max_evals, stop_value=0.0)
    out = p0.copy()
    out[idx] = res.x
    if held is not None:
        out = held.apply(out)
    if only_segments is not None:
        full = int(energy.xor(model.evaluate(shape, out).V, model.faces, level=level).total)
        return PoseFit(out, full, res.n_evals + 1)
    if smooth:
        xor = int(energy.xor(model.evaluate(shape, out).V, model.faces, level=level).total)
        n = res.n_evals + 1
    else:
        xor, n = int(round(res.fun - twist_penalty(out, energy, level=level, weight=tw))), res.n_evals
    # Keep the start if the block made things worse (possible with the smoothed energy).
    x0 = int(energy.xor(V0, model.faces, level=level).total) if smooth else None
    if x0 is not None and x0 < xor:
        return PoseFit(p0, x0, n + 1)
    return PoseFit(out, xor, n)


def fit_pose(
    model: Any,
    shape: Any,
    pose0: Any,
    energy: SilhouetteEnergy,
    *,
    levels: Sequence[int] | None = None,
    blocks: Sequence[Sequence[str]] = POSE_BLOCKS,
    method: str = "bobyqa",
    max_evals: int = 80,
    n_restarts: int = 0,
    sweeps: int = 2,
    pelvis_twist: bool = False,
    pelvis_hold: Sequence[str] = ("hip_l", "hip_r"),
    twist_weight: float = 0.0,
    rng: np.random.Generator | int | None = None,
) -> PoseFit:
    """Fit all 35 pose parameters to one frame, hierarchically and coarse to fine.

    Parameters
    ----------
    model, shape
        The body model and its shape.
    pose0 : (35,) float
        Start (a prediction).
    energy : SilhouetteEnergy
        The frame's silhouettes.
    levels : sequence of int, optional
        Pyramid levels to run, coarse first; default all levels of ``energy`` from the
        coarsest down to 1 (or 0 with a single level).
    blocks : sequence of sequence of str
        Joint blocks in order (:data:`POSE_BLOCKS`).
    method, max_evals, n_restarts, rng
        Per block, see :func:`fit_pose_block`.
    sweeps : int
        Passes over all blocks per level (a later pass corrects the root and torso
        once the limbs are in place).
    pelvis_twist : bool
        After the root block, fit the root's rotation again with the hips held in
        their world orientation (the actor turning over planted feet), and keep it if
        EF drops (see ``hold_world`` of :func:`fit_pose_block`). Off by default: on the
        simulated take it lowered EF by 1-3 % at 30 % more time per frame.
    pelvis_hold : sequence of str
        The joints held in world orientation by ``pelvis_twist``: the hips (the body
        above turns with the pelvis), or the hips and ``'spine'`` (the pelvis alone
        turns, between legs and trunk that stay: a heading split wrongly between the
        root and the spine's twist is corrected without moving anything else).
    twist_weight : float
        The twist prior's weight (:func:`twist_penalty`); 0 (default) fits EF alone.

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
                if pelvis_twist and tuple(blk) == ("root",):
                    r = fit_pose_block(model, shape, pose, energy, blk, level=lev, method=method, max_evals=max_evals,
                                       hold_world=tuple(pelvis_hold), twist_weight=twist_weight, rng=gen)
                    pen = lambda q: twist_penalty(q, energy, level=lev, weight=twist_weight)  # noqa: E731
                    if r.xor_px + pen(r.pose) < xor + pen(pose):
                        pose, xor = r.pose, r.xor_px
                    total += r.n_evals
            if xor == 0:
                break
    if xor < 0:
        xor = int(energy.xor(model.evaluate(shape, pose).V, model.faces, level=levels[-1]).total)
    return PoseFit(pose, xor, total)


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


class TrackResult(NamedTuple):
    """Result of :func:`track_poses`.

    Attributes
    ----------
    poses : (m, 35) float64
        One pose per frame, in the order of the energies given.
    xor_px : (m,) int64
        EF per frame at the last fitting level [px].
    retried : (m,) bool
        Frames refitted from other hypotheses.
    n_evals : int
    """

    poses: np.ndarray
    xor_px: np.ndarray
    retried: np.ndarray
    n_evals: int


def _silhouette_area(energy: SilhouetteEnergy, level: int) -> int:
    return int(sum(int(m.sum()) for m in energy.level(level).masks))


def track_poses(
    model: Any,
    shape: Any,
    energies: Sequence[SilhouetteEnergy] | Callable[[int], SilhouetteEnergy],
    start_pose: Any,
    *,
    n_frames: int | None = None,
    levels: Sequence[int] | None = None,
    method: str = "bobyqa",
    max_evals: int = 80,
    sweeps: int = 2,
    retry_ratio: float = 0.05,
    retry_factor: float = 1.5,
    twist_weight: float = 0.0,
    pelvis_twist: bool = False,
    pelvis_hold: Sequence[str] = ("hip_l", "hip_r"),
    rng: np.random.Generator | int | None = None,
    progress: Callable[[int, PoseFit], None] | None = None,
) -> TrackResult:
    """Fit a pose to every frame in turn, each starting from a prediction.

    Parameters
    ----------
    model, shape
        Body model and shape.
    energies : sequence of SilhouetteEnergy, or callable ``i -> SilhouetteEnergy``
        The frames' energies in time order (a callable loads them lazily; give
        ``n_frames`` with it).
    start_pose : (35,) float
        The pose the first frame starts from (e.g. the init-frame fit).
    levels, method, max_evals, sweeps, twist_weight, pelvis_twist, pelvis_hold
        See :func:`fit_pose`.
    retry_ratio, retry_factor : float
        A frame is retried from the other hypotheses (the previous pose, and the first
        result refitted with random restarts of every block) when its XOR exceeds both
        ``retry_ratio`` times its silhouette area and ``retry_factor`` times the median
        XOR of the frames before it (what this scene and model reach when tracking
        goes well; the first frame compares with the area only).
    rng : Generator, int or None
        For the perturbed hypotheses.
    progress : callable ``(i, PoseFit)``, optional
        Called after every frame.

    Returns
    -------
    TrackResult
    """
    gen = check_rng(rng)
    if callable(energies) and not isinstance(energies, Sequence):
        if n_frames is None:
            raise ValueError("n_frames is required when energies is a callable")
        m = check_int(n_frames, name="n_frames", minimum=0)
        get = energies
    else:
        m = len(energies)
        get = energies.__getitem__  # type: ignore[union-attr]
    poses: list[np.ndarray] = []
    xors = np.zeros(m, dtype=np.int64)
    retried = np.zeros(m, dtype=bool)
    total = 0
    start = check_pose(start_pose, name="start_pose")
    for i in range(m):
        e = get(i)
        lv = (list(range(e.n_levels - 1, 0, -1)) or [0]) if levels is None else list(levels)
        pred = predict_pose(poses[-2:]) if poses else start
        opts = dict(method=method, max_evals=max_evals, sweeps=sweeps, twist_weight=twist_weight,
                    pelvis_twist=pelvis_twist, pelvis_hold=pelvis_hold)
        r = fit_pose(model, shape, pred, e, levels=lv, rng=gen, **opts)
        total += r.n_evals
        area = max(_silhouette_area(e, lv[-1]), 1)
        typical = float(np.median(xors[:i])) if i else 0.0
        if r.xor_px > retry_ratio * area and r.xor_px > retry_factor * typical:
            retried[i] = True
            hyps = [poses[-1]] if poses else []
            hyps.append(r.pose)  # the first result itself, refitted with restarts
            for h in hyps:
                r2 = fit_pose(model, shape, h, e, levels=lv, n_restarts=2, rng=gen, **opts)
                total += r2.n_evals
                if r2.xor_px < r.xor_px:
                    r = r2
        poses.append(r.pose)
        xors[i] = r.xor_px
        if progress is not None:
            progress(i, r)
    P = np.array(poses) if poses else np.zeros((0, len(PARAM_NAMES)))
    return TrackResult(P, xors, retried, total)
