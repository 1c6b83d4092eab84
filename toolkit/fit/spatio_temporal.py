"""Spatio-temporal free-form deformation (Sect. 6.2).

The B-spline control values of every segment (``BodyShape.ffd``, ``(16, 4, 4)``: four
scaling curves of four control values each, all ones = identity) are fitted so that the
model is silhouette-consistent in K body poses at once, against

    EF_R = sum over the K key frames of EF (the XOR pixel count, Sect. 6).

Segments are fitted in the skeleton's hierarchy order (torso first, then upper arms and
thighs, then forearms and shanks, ...), each with the others held, and the FFD fit
alternates with re-posing the K frames (pose fits with the new shape); the pair can be
repeated (``iterations``). Key frames are chosen automatically for pose diversity by
farthest-point sampling in pose space (:func:`select_key_frames`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..body.model import BodyModel, BodyShape
from ..body.skeleton import SEGMENT_NAMES
from ..checks import Progress, check_array, check_int
from .energy import SilhouetteEnergy
from .pose import fit_pose
from .shape_block import fit_shape_block, replace_shape
from .skeleton_scale import fit_bone_scales, fit_joint_offsets
from .surface_offsets import fit_surface_offsets

__all__ = [
    "FFD_BOUNDS",
    "FFD_ORDER",
    "STC_SCALE_BLOCKS",
    "SpatioTemporalBudgets",
    "SpatioTemporalFit",
    "fit_ffd",
    "select_key_frames",
    "spatio_temporal_fit",
]

#: Segment groups in the order the FFD is fitted (Sect. 6.2: torso, then upper arms and
#: upper legs, and so on outwards).
FFD_ORDER: tuple[tuple[str, ...], ...] = (
    ("pelvis", "abdomen", "thorax"),
    ("head",),
    ("upper_arm_l", "upper_arm_r", "thigh_l", "thigh_r"),
    ("forearm_l", "forearm_r", "shank_l", "shank_r"),
    ("hand_l", "hand_r", "foot_l", "foot_r"),
)


def select_key_frames(poses: Any, k: int = 5, *, first: int | None = None, columns: Any = None) -> np.ndarray:
    """Choose ``k`` frames of diverse pose by farthest-point sampling.

    Parameters
    ----------
    poses : (m, p) float
        One pose vector per frame (the 35 pose parameters, or any feature vector).
    k : int
        Number of frames wanted; ``min(k, m)`` are returned.
    first : int, optional
        Index of the first pick. Default: the frame farthest from the mean pose, which
        makes the choice deterministic and independent of frame order.
    columns : array of int, optional
        Which columns span "pose space". Default: all. The pipeline passes the joint
        angles only (root translation and heading do not change the body's shape in
        the images).

    Returns
    -------
    (min(k, m),) int64
        Row indices of ``poses``, in the order picked; each next pick maximizes the
        Euclidean distance to the nearest one already picked.
    """
    P = check_array(poses, name="poses", shape=(None, None))
    k = check_int(k, name="k", minimum=1)
    m = len(P)
    if m == 0:
        raise ValueError("poses must hold at least one frame, got 0 rows")
    if columns is not None:
        cols = check_array(columns, name="columns", shape=(None,), dtype=np.int64)
        if cols.size and (cols.min() < 0 or cols.max() >= P.shape[1]):
            raise ValueError(f"columns must index the {P.shape[1]} columns of poses, got range [{cols.min()}, {cols.max()}]")
        P = P[:, cols]
    if first is None:
        start = int(np.argmax(np.linalg.norm(P - P.mean(axis=0), axis=1)))
    else:
        start = check_int(first, name="first", minimum=0, maximum=m - 1)
    picked = [start]
    dist = np.linalg.norm(P - P[start], axis=1)
    dist[start] = -1.0  # picked frames never win again, even among duplicates
    while len(picked) < min(k, m):
        nxt = int(np.argmax(dist))
        picked.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(P - P[nxt], axis=1))
        dist[picked] = -1.0
    return np.asarray(picked, dtype=np.int64)


#: Bone-scale blocks refitted on the key frames (one limb segment per block, since
#: each is fitted with its joints' angles in every key frame).
STC_SCALE_BLOCKS: tuple[tuple[str, ...], ...] = (
    ("pelvis",), ("abdomen", "thorax"), ("head",),
    ("upper_arm_l",), ("upper_arm_r",), ("thigh_l",), ("thigh_r",),
    ("forearm_l",), ("forearm_r",), ("shank_l",), ("shank_r",),
)

#: Allowed range of an FFD control value (1 = the template's own width).
FFD_BOUNDS = (0.6, 1.7)


@dataclass(frozen=True)
class SpatioTemporalBudgets:
    """Budgets of the fits inside each round of :func:`spatio_temporal_fit` (the FFD's own
    budget is its ``max_evals``). ``None``, the default of each, leaves the inner
    function's own default, which is what the pipeline uses; small budgets serve tests
    and quick previews.

    Attributes
    ----------
    scale_evals : int or None
        Evaluation budget per block of the bone-scale refit
        (:func:`.skeleton_scale.fit_bone_scales`, ``max_evals``).
    offset_evals : int or None
        Evaluation budget per joint pair of the pivot fit
        (:func:`.skeleton_scale.fit_joint_offsets`, ``max_evals``).
    surface_rounds : int or None
        Measure-and-solve rounds of the surface offsets
        (:func:`.surface_offsets.fit_surface_offsets`, ``rounds``).
    pose_evals, pose_sweeps : int or None
        Evaluation budget per pose block and passes over the blocks of the key frames'
        re-posing (:func:`.pose.fit_pose`, ``max_evals`` and ``sweeps``).
    """

    scale_evals: int | None = None
    offset_evals: int | None = None
    surface_rounds: int | None = None
    pose_evals: int | None = None
    pose_sweeps: int | None = None

    def given(self, **names: str) -> dict[str, Any]:
        """The budgets that are set, as keyword arguments: ``given(max_evals="scale_evals")``
        is ``{"max_evals": self.scale_evals}`` if that is set, else ``{}``."""
        out: dict[str, Any] = {}
        for arg, field in names.items():
            v = getattr(self, field)
            if v is not None:
                out[arg] = check_int(v, name=field, minimum=1)
        return out


class SpatioTemporalFit(NamedTuple):
    """Result of :func:`spatio_temporal_fit`.

    Attributes
    ----------
    shape : BodyShape
        With the fitted ``ffd`` (bone scales as given).
    key_frames : (K,) int64
        Indices (into the poses given) of the key frames.
    poses : (K, 35) float64
        The key frames' poses after the last re-posing.
    xor_px : (iterations,) float64
        EF_R after each iteration (at the level used).
    n_evals : int
    """

    shape: BodyShape
    key_frames: np.ndarray
    poses: np.ndarray
    xor_px: np.ndarray
    n_evals: int


def _segment_radius(model: BodyModel, shape: BodyShape, pose: np.ndarray, segment: int) -> float:
    """Typical distance of a segment's vertices from its centroid axis [m] (for step sizes)."""
    V = np.asarray(model.evaluate(shape, pose).V)[np.asarray(model.vertex_segment) == segment]
    if len(V) < 3:
        return 0.1
    X = V - V.mean(axis=0)
    _, s, _ = np.linalg.svd(X, full_matrices=False)
    # Second and third singular values span the cross-section.
    return float(max(np.sqrt((s[1] ** 2 + s[2] ** 2) / (2 * len(V))) * np.sqrt(2), 0.02))


def fit_ffd(
    model: BodyModel,
    shape: BodyShape,
    poses: Sequence[np.ndarray],
    energies: Sequence[SilhouetteEnergy],
    *,
    level: int = 1,
    order: Sequence[Sequence[str]] = FFD_ORDER,
    method: str = "bobyqa",
    max_evals: int = 150,
) -> tuple[BodyShape, float, int]:
    """Fit the 16 B-spline control values of each segment against EF_R, in ``order``.

    Parameters
    ----------
    model : BodyModel
    shape : BodyShape
    poses : sequence of (35,) float
        The K key frames' poses (held).
    energies : sequence of SilhouetteEnergy
        The K key frames' energies.
    level : int
        Pyramid level.
    order : sequence of groups of segment names
        Fitting order (:data:`FFD_ORDER`); within a group segments are fitted one by one.
    method, max_evals
        Per segment (16 unknowns), see :func:`toolkit.fit.optimize.minimize`.

    Returns
    -------
    shape : BodyShape
        With the new ``ffd``.
    xor_px : float
        EF_R after the last segment.
    n_evals : int
    """
    total, xor = 0, float("nan")
    px = energies[0].pixel_size_m(np.asarray(poses[0])[:3], level=level)
    for group in order:
        for name in group:
            if name not in SEGMENT_NAMES:
                raise ValueError(f"order: unknown segment {name!r}")
            s = SEGMENT_NAMES.index(name)
            r_seg = _segment_radius(model, shape, np.asarray(poses[0]), s)
            step = np.full(16, float(np.clip(px / r_seg, 0.02, 0.3)))
            x0 = np.asarray(shape.ffd, float)[s].ravel()

            def apply(sh: BodyShape, x: np.ndarray, s: int = s) -> BodyShape:
                f = np.array(sh.ffd, dtype=float)
                f[s] = np.asarray(x).reshape(f.shape[1:])
                return replace_shape(sh, ffd=f)

            r = fit_shape_block(model, shape, poses, energies, x0, apply, [s], lower=np.full(16, FFD_BOUNDS[0]),
                                upper=np.full(16, FFD_BOUNDS[1]), step=step, level=level, method=method,
                                max_evals=max_evals)
            shape = apply(shape, r.x)
            total += r.n_evals
            xor = r.xor_px
    return shape, xor, total


def spatio_temporal_fit(
    model: BodyModel,
    shape: BodyShape,
    poses: Any,
    energies: Sequence[SilhouetteEnergy] | Callable[[int], SilhouetteEnergy],
    *,
    k: int = 5,
    iterations: int = 1,
    level: int = 1,
    pose_levels: Sequence[int] | None = None,
    method: str = "bobyqa",
    max_evals: int = 150,
    key_frames: Any = None,
    refit_scales: bool = True,
    joint_offsets: bool = False,
    surface_offsets: bool = False,
    twist_weight: float = 0.0,
    budgets: SpatioTemporalBudgets | None = None,
    progress: Progress | None = None,
) -> SpatioTemporalFit:
    """The spatio-temporal FFD of Sect. 6.2 on K automatically chosen frames.

    Parameters
    ----------
    model, shape
        Body model and shape (bone scales already adapted).
    poses : (m, 35) float
        Tracked poses of the take's frames.
    energies : sequence of SilhouetteEnergy, or callable ``row -> SilhouetteEnergy``
        Energies of the same frames, by row of ``poses`` (only the key frames' are used).
    k : int
        Number of key frames (the paper uses 5).
    iterations : int
        Rounds of (FFD fit, re-posing of the key frames).
    level : int
        Pyramid level of the FFD fit.
    pose_levels : sequence of int, optional
        Levels of the re-posing; default ``[level]``.
    method, max_evals
        See :func:`fit_ffd`.
    key_frames : array of int, optional
        Use these frames instead of choosing by :func:`select_key_frames`.
    refit_scales : bool
        After each FFD fit, refit the bone scales on the key frames (with the new FFD)
        before re-posing. A uniform bone scale also sets a segment's width, so scales
        fitted before any FFD (Sect. 6.1) trade length for width (a thinner true shank
        came out shorter, its thigh longer); refitting them once the widths are free
        removes that bias. An extension of the paper's alternation.
    joint_offsets : bool
        Then fit the pivots of the knees, hips, shoulders and elbows on the key frames
        (:func:`.skeleton_scale.fit_joint_offsets`; their bent limbs show where a joint
        turns, the init pose does not). Beyond the paper: on a body the template was not
        made from, the template's joint centres sit centimetres off.
    surface_offsets : bool
        Then fit the static normal-displacement layer to the key frames' outlines
        (:func:`.surface_offsets.fit_surface_offsets`). Beyond the paper.
    twist_weight : float
        The twist prior of the re-posing (:func:`toolkit.fit.pose.fit_pose`).
    budgets : SpatioTemporalBudgets, optional
        Budgets of the bone-scale refit, the pivot fit, the surface offsets and the
        re-posing; default the inner functions' own.
    progress : Progress, optional
        One line after every iteration.

    Returns
    -------
    SpatioTemporalFit
    """
    P = check_array(poses, name="poses", shape=(None, 35))
    k = check_int(k, name="k", minimum=1)
    iterations = check_int(iterations, name="iterations", minimum=1)
    if key_frames is None:
        keys = select_key_frames(P, k, columns=np.arange(6, 35))
    else:
        keys = check_array(key_frames, name="key_frames", shape=(None,), dtype=np.int64)
        if keys.size == 0 or keys.min() < 0 or keys.max() >= len(P):
            raise ValueError(f"key_frames must index the {len(P)} poses, got {keys.tolist()}")
    get = energies if callable(energies) and not isinstance(energies, Sequence) else energies.__getitem__
    E = [get(int(i)) for i in keys]
    KP = [P[int(i)].copy() for i in keys]
    hist, total = [], 0
    lv = [level] if pose_levels is None else list(pose_levels)
    b = SpatioTemporalBudgets() if budgets is None else budgets
    scale_kw, offset_kw = b.given(max_evals="scale_evals"), b.given(max_evals="offset_evals")
    surface_kw, pose_kw = b.given(rounds="surface_rounds"), b.given(max_evals="pose_evals", sweeps="pose_sweeps")
    for it in range(iterations):
        shape, _, n = fit_ffd(model, shape, KP, E, level=level, method=method, max_evals=max_evals)
        total += n
        if refit_scales:
            bs = fit_bone_scales(model, shape, KP, E, level=level, method=method, blocks=STC_SCALE_BLOCKS,
                                 couple_joints=True, **scale_kw)
            shape, KP, total = bs.shape, list(bs.poses), total + bs.n_evals
        if joint_offsets:
            jo = fit_joint_offsets(model, shape, KP, E, level=level, method=method, **offset_kw)
            shape, KP, total = jo.shape, list(jo.poses), total + jo.n_evals
        if surface_offsets:
            shape = fit_surface_offsets(model, shape, KP, E, level=level, **surface_kw).shape
        fits = [fit_pose(model, shape, p, e, levels=lv, method=method, twist_weight=twist_weight, **pose_kw)
                for p, e in zip(KP, E)]
        KP = [f.pose for f in fits]
        total += sum(f.n_evals for f in fits)
        xr = float(sum(e.xor(model.evaluate(shape, p).V, model.faces, level=level).total for p, e in zip(KP, E)))
        hist.append(xr)
        if progress is not None:
            progress(f"spatio-temporal FFD iteration {it + 1}: EF_R {xr:.0f} px")
    return SpatioTemporalFit(shape, keys, np.array(KP), np.array(hist), total)
