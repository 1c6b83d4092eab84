"""The reconstruction pipeline over a take (Sect. 6, then Sect. 7 unless disabled).

``reconstruct_take(take, out)`` runs, on a take folder (FORMATS.md), a short sequence
of stage functions, each over the take and each a call a scheduler could make on its
own (the per-frame ones frame by frame):

1. silhouettes (per frame, :func:`frame_silhouettes`): the take's ``masks/``, or
   background subtraction against its clean plates where masks are absent; computed
   once per frame and cached;
2. :func:`initialize_actor`: visual hull of an init frame, position, height and facing
   (:func:`toolkit.fit.skeleton_scale.initial_pose`);
3. :func:`adapt_skeleton_stage`: skeleton adaptation on the init frames (Sect. 6.1);
4. :func:`tracking_stage`: pose tracking from the first init frame forward and
   backward, each frame from a constant-velocity prediction
   (:func:`toolkit.fit.tracking.track_from`);
5. :func:`spatio_temporal_stage`: the spatio-temporal FFD on K automatically chosen key
   frames, alternating with a bone-scale refit and their re-posing (Sect. 6.2);
6. :func:`final_pose_stage`: every frame re-posed with the final shape
   (:func:`toolkit.fit.tracking.repose_frames`);
7. :func:`write_fit`: ``body.json``, ``poses.json``, ``meshes_stc/``;
8. dynamic refinement (Sect. 7, :func:`toolkit.refine.refine.refine_sequence`) into
   ``meshes/`` unless ``refine=False``; then ``meshes/`` holds the silhouette-fit (STC)
   meshes unchanged;
9. :func:`report_row` per frame and :func:`write_report`: ``report.json`` (per-frame XOR
   pixels and IoU per camera at the cameras' full resolution, timings per stage; strict
   JSON), and with ``overlays=True`` pictures ``overlays/<cam>/<frame>.png``
   (:mod:`studiocap.overlays`).

Tracking runs from the first init frame through the requested range (frames before
the range are tracked but not written), because a pose can only be found from a
neighbour's: the init pose is the only one located without a prediction.

With 2D body keypoints (``keypoints=``: an OpenPose-style folder, or ``'auto'``:
MediaPipe Pose when the ``keypoints`` extra is installed; :mod:`studiocap.take_keypoints`,
issue 14) the pipeline changes in four places:

- the keypoints are triangulated with the rig (``keypoints3d.json``) and every frame's
  energy adds the keypoint reprojection term to EF (:mod:`toolkit.fit.energy`);
- the take's init frames are used only if their keypoints show the init pose
  (:func:`toolkit.fit.keypoint_pose.check_init_pose`): detected, not assumed;
- without them, tracking starts in the frame with the best keypoints, from the pose of
  its 3D keypoints (position, facing, joint angles; bone scales from the bone lengths,
  :func:`toolkit.fit.keypoint_pose.pose_from_keypoints`) refined by the silhouette
  energy, and the skeleton is adapted on frames chosen for pose diversity
  (:func:`toolkit.fit.keypoint_pose.diverse_frames`);
- a tracked frame whose energy jumps is re-initialized from its own keypoints
  (``reinit`` of :func:`toolkit.fit.tracking.track_poses`).

Without keypoints the silhouette-only pipeline above runs unchanged. Warnings a user
can act on (a facing decided by a near tie, frames with too few keypoints, a camera whose
keypoints disagree with the others) go to ``progress`` and to ``report.json``
(``warnings``).

Vocabulary: ``frames`` is a list of frame indices, ``frame_range`` a half-open
``(start, stop)``; ``camera`` a :class:`toolkit.camera.Camera`, ``camera_names`` their
names.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ingest.take import Take
from toolkit.body.model import (
    POSES_FORMAT,
    BodyModel,
    BodyShape,
    PosedBody,
    write_body_json,
    write_poses_json,
    write_posed_ply,
)
from toolkit.body.skeleton import JOINT_NAMES
from toolkit.checks import Progress, check_int, silhouette_problems
from toolkit.fileio import OutputLock, write_json
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.pose import fit_pose
from toolkit.fit.skeleton_scale import SCALE_BOUNDS, InitialPose, SkeletonFit, adapt_skeleton, initial_pose
from toolkit.fit.spatio_temporal import SpatioTemporalFit, spatio_temporal_fit
from toolkit.fit.tracking import PoseOptions, TrackResult, repose_frames, track_from
from toolkit.render import rasterize_silhouette

from .chunks import KeptSilhouettes
from .scaleout import WORK_DIR, refine_frames, write_frame_silhouettes
from .silhouettes import SilhouetteCache, frame_silhouettes
from .take_keypoints import TakeKeypoints, gather_keypoints, keypoint_warnings, open_keypoint_source, write_take_keypoints3d
from toolkit.silhouette import pyramid_size, silhouette_iou, silhouette_xor

__all__ = [
    "POSES_FORMAT",
    "REPORT_FORMAT",
    "FitConfig",
    "FitLevels",
    "ReconstructionResult",
    "adapt_skeleton_stage",
    "final_pose_stage",
    "fit_levels",
    "frame_silhouettes",
    "initialize_actor",
    "reconstruct_take",
    "report_row",
    "spatio_temporal_stage",
    "tracking_stage",
    "write_fit",
    "write_report",
]

REPORT_FORMAT = "studiocap-report/1"

JOINT_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}

#: A frame's silhouette energy by frame index.
EnergyOf = Callable[[int], SilhouetteEnergy]


@dataclass(frozen=True)
class FitConfig:
    """Settings of the silhouette fit (defaults balance accuracy and time on 2 cores).

    The measurements behind the defaults, and the options tried and dropped, are in
    ``docs/EXPERIMENTS.md``. With all defaults, ``bench/bench_fit.py`` (24 frames, 8
    cameras, the project's 2-core VM; lowest per-camera silhouette IoU, mean over
    frames): 0.9754 (seed 0, 512 px), 0.9732 (seed 0, 1004 px), 0.9701 (seed 1,
    512 px), 0.9716 (seed 1, 1004 px), 0.9706 (seed 2, 1004 px).

    Attributes
    ----------
    resolution : int
        Body model resolution (:class:`toolkit.body.model.BodyModel`; 32: 3688 vertices).
    fit_px : int
        The finest pyramid level used for fitting is the first whose images are at
        most this wide [px] (level 0 for 512 x 512 cameras, level 1 for 1004 x 1004).
    coarse_levels : int
        Pyramid levels above the finest fitting level used coarse to fine.
    track_coarse_only : bool
        The first tracking pass (before the spatio-temporal FFD) stops one level above
        the finest; the final pass, with the final shape, fits that level and the finest.
    track_sweeps, final_sweeps : int
        Passes over the pose blocks per level in the first tracking pass, and at the
        finest level of the final per-frame fit (one pass at the level above it).
    n_init_frames : int
        How many of the take's init frames the skeleton adaptation uses (spread over
        them; they all show the same pose).
    skeleton_iterations : int
        Rounds of (bone scales, poses) in Sect. 6.1: the first at the level above the
        finest fitting level, the others at the finest.
    skeleton_evals : int
        Evaluation budget per bone-scale block in those rounds.
    k : int
        Key frames of the spatio-temporal FFD (the paper's K = 5).
    stc_iterations : int
        Rounds of the spatio-temporal FFD: (FFD fit, bone-scale refit on the key
        frames, re-posing).
    method : str
        Optimizer for every stage ('bobyqa', 'sbplx', 'neldermead' or 'lbfgs').
    pose_evals : int
        Evaluation budget per pose block.
    ffd_evals : int
        Evaluation budget per segment of the FFD fit.
    twist_weight : float
        Weight of the limb-twist prior in the tracking, final and key-frame pose fits
        (:func:`toolkit.fit.priors.twist_penalty`, [1 / rad**2]); 0 fits EF alone.
    joint_offsets, surface_offsets : bool
        Fit, in every round of the spatio-temporal FFD, the pivots of the knees, hips,
        shoulders and elbows and a static normal-displacement layer on the key frames
        (:func:`toolkit.fit.spatio_temporal.spatio_temporal_fit`; beyond the paper, for
        bodies the template was not made from: ``docs/EXPERIMENTS.md``).
    seed : int
        Seed of the restarts' randomness.
    keypoint_weight : float
        Weight of the keypoint term in the pose energy (:mod:`toolkit.fit.energy`) when
        keypoints are used; 0 uses them for the initialization and re-initialization only.
    keypoint_scale_px : float
        Scale of the robust loss of the keypoint term [px at the cameras' resolution].
    keypoint_threshold_px : float
        Inlier threshold of the keypoint triangulation [px].
    diverse_frames : int
        Frames of the skeleton adaptation when the take shows no init pose (chosen
        for pose diversity from the keypoints).
    """

    resolution: int = 32
    fit_px: int = 512
    coarse_levels: int = 2
    track_coarse_only: bool = True
    track_sweeps: int = 1
    final_sweeps: int = 3
    n_init_frames: int = 2
    skeleton_iterations: int = 4
    skeleton_evals: int = 200
    k: int = 5
    stc_iterations: int = 2
    method: str = "bobyqa"
    pose_evals: int = 80
    ffd_evals: int = 150
    twist_weight: float = 1.0
    joint_offsets: bool = False
    surface_offsets: bool = False
    seed: int = 0
    keypoint_weight: float = 0.5
    keypoint_scale_px: float = 10.0
    keypoint_threshold_px: float = 20.0
    diverse_frames: int = 3

    def pose_options(self, sweeps: int) -> PoseOptions:
        """The options of a pose pass with ``sweeps`` passes over the blocks."""
        return PoseOptions(method=self.method, max_evals=self.pose_evals, sweeps=sweeps, twist_weight=self.twist_weight)


class ReconstructionResult(NamedTuple):
    """What :func:`reconstruct_take` wrote.

    Attributes
    ----------
    out : pathlib.Path
    frames : list of int
        The frames written.
    poses : (m, 35) float64
    shape : BodyShape
    timings_s : dict of str to float
    mean_iou : dict of str to float
        Per camera name, mean over the frames written.
    fit_to : str
        What the fit used (silhouettes alone, or with keypoints from where).
    warnings : list of str
    """

    out: Path
    frames: list[int]
    poses: np.ndarray
    shape: BodyShape
    timings_s: dict[str, float]
    mean_iou: dict[str, float]
    fit_to: str = "silhouettes alone"
    warnings: list[str] = []


# stage timing (1. silhouettes live in studiocap.silhouettes; their time is booked apart) --

class _StageClock:
    """Wall-clock and CPU time per pipeline stage, the silhouette extraction apart.

    ``with clock.stage(name):`` adds the block's time to ``timings[name]`` and
    ``cpu[name]``, less what the block spent in the silhouette cache, which goes to
    ``'silhouettes'``: so ``pose_final`` is pose estimation only.
    """

    def __init__(self, cache: SilhouetteCache) -> None:
        self._cache = cache
        self.timings: dict[str, float] = {"silhouettes": 0.0}
        self.cpu: dict[str, float] = {"silhouettes": 0.0}

    @contextlib.contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0, c0 = time.perf_counter(), time.process_time()
        s0, sc0 = self._cache.seconds, self._cache.cpu_seconds
        try:
            yield
        finally:
            ds, dc = self._cache.seconds - s0, self._cache.cpu_seconds - sc0
            self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0 - ds
            self.cpu[name] = self.cpu.get(name, 0.0) + time.process_time() - c0 - dc
            self.timings["silhouettes"] += ds
            self.cpu["silhouettes"] += dc


# 2-6. the fit ---------------------------------------------------------------------

#: Pyramid levels are not made smaller than this [px] (SilhouetteEnergy's coarsest_px).
COARSEST_PX = 32


class FitLevels(NamedTuple):
    """The image pyramid of a take's fit (:func:`fit_levels`).

    Attributes
    ----------
    n_levels : int
        Pyramid levels of every frame's :class:`SilhouetteEnergy`.
    fine : int
        The finest fitting level.
    levels : list of int
        The fitting levels, coarse first (``n_levels - 1`` down to ``fine``).
    """

    n_levels: int
    fine: int
    levels: list[int]


def fit_levels(take: Take, cfg: FitConfig) -> FitLevels:
    """The pyramid levels of the fit for the take's cameras.

    The finest fitting level is the first at most ``cfg.fit_px`` wide; up to
    ``cfg.coarse_levels`` coarser ones follow, none below :data:`COARSEST_PX`.
    """
    w = min(min(c.size) for c in take.rig)
    fine = 0
    while w * 0.5**fine > cfg.fit_px and w * 0.5 ** (fine + 1) >= COARSEST_PX:
        fine += 1
    n = fine + 1
    while n <= fine + cfg.coarse_levels and min(pyramid_size((w, w), n)) >= COARSEST_PX:
        n += 1
    return FitLevels(n, fine, list(range(n - 1, fine - 1, -1)))


def frame_energy(take: Take, silhouettes: Callable[[int], tuple[list[str], list[np.ndarray]]], frame: int, *,
                 n_levels: int, keypoints: TakeKeypoints | None = None,
                 config: FitConfig | None = None) -> SilhouetteEnergy:
    """The silhouette energy of one frame over the cameras that recorded it (with the
    frame's keypoint term when ``keypoints`` are given; weights from ``config``)."""
    camera_names, masks = silhouettes(frame)
    if not camera_names:
        raise ValueError(f"{take.path}: frame {frame} has no image in any camera")
    by_name = {c.name: c for c in take.rig}
    cams = [by_name[n] for n in camera_names]
    term, weight = None, 0.0
    if keypoints is not None:
        cfg = FitConfig() if config is None else config
        term = keypoints.term(frame, cams, scale_px=cfg.keypoint_scale_px)
        weight = cfg.keypoint_weight
    return SilhouetteEnergy(masks, cams, levels=n_levels, coarsest_px=COARSEST_PX, keypoints=term,
                            keypoint_weight=weight)


def _spread(frames: Sequence[int], n: int) -> list[int]:
    """``n`` of ``frames`` spread evenly over them (all if fewer)."""
    if not frames:
        return []
    n = max(1, min(n, len(frames)))
    return sorted({int(frames[int(round(j))]) for j in np.linspace(0, len(frames) - 1, n)})


def init_frames_used(take: Take, start: int, cfg: FitConfig) -> list[int]:
    """The init frames the skeleton adaptation uses: ``cfg.n_init_frames`` spread over
    the take's init frames (``start`` if the take has none)."""
    init = [i for i in take.init_frames if 0 <= i < take.frames] or [start]
    n = max(1, min(cfg.n_init_frames, len(init)))
    return sorted({init[int(round(j))] for j in np.linspace(0, len(init) - 1, n)})


#: Two facings whose EF differ by less than this fraction are a near tie (a warning).
FACING_TIE = 0.05


def initialize_actor(model: BodyModel, energy: SilhouetteEnergy, *, levels: FitLevels, cfg: FitConfig,
                     progress: Progress | None = None, warnings: list[str] | None = None) -> InitialPose:
    """Position, height, facing and a first pose of the actor in an init frame (from the
    silhouettes alone); a facing decided by a near tie is added to ``warnings``."""
    ip = initial_pose(model, energy, level=levels.levels[0], method=cfg.method)
    _say(progress, f"init: actor at {np.round(ip.placement.position[:2], 3).tolist()} m, "
                   f"height {ip.placement.height_m:.2f} m, "
                   f"facing EF {ip.yaw_xor_px.tolist()} px -> yaw {math.degrees(ip.pose[5]):.0f} deg")
    ef = np.sort(np.asarray(ip.yaw_xor_px, dtype=float))
    if len(ef) == 2 and ef[1] > 0 and (ef[1] - ef[0]) / ef[1] < FACING_TIE:
        _warn(progress, warnings, f"the facing was decided by a near tie ({100 * (ef[1] - ef[0]) / ef[1]:.1f} % "
                                  f"difference in EF between the two facings): it may be 180 degrees off; give 2D "
                                  f"keypoints (--keypoints DIR, or install the keypoints extra) to decide it")
    return ip


class KeypointStart(NamedTuple):
    """Where and how a fit with keypoints starts (:func:`keypoint_start`).

    Attributes
    ----------
    shape : BodyShape
        The template with bone scales from the keypoints' bone lengths.
    start_frame : int
        The frame tracking starts from.
    frames : list of int
        The skeleton adaptation's frames (``start_frame`` among them).
    poses : (n, 35) float64
        Their poses from the keypoints, refined by the silhouette energy.
    init_pose_detected : bool
        Whether the take's init frames show the init pose (then ``frames`` are init frames).
    """

    shape: BodyShape
    start_frame: int
    frames: list[int]
    poses: np.ndarray
    init_pose_detected: bool


def init_pose_frames(take: Take, kps: TakeKeypoints, *, progress: Progress | None = None,
                     warnings: list[str] | None = None) -> list[int]:
    """The take's init frames whose keypoints show the init pose; [] (with a warning)
    unless most of them do."""
    from toolkit.fit.keypoint_pose import check_init_pose

    listed = [i for i in take.init_frames if kps.row(i) is not None]
    if not listed:
        return []
    checks = {i: check_init_pose(kps.points[kps.row(i)], kps.point_conf[kps.row(i)]) for i in listed}
    shown = [i for i in listed if checks[i].shows]
    if 2 * len(shown) > len(listed):
        _say(progress, f"init pose: shown in {len(shown)} of the {len(listed)} init frames listed by take.toml")
        return shown
    why = next((c.reason for c in checks.values() if not c.shows), "")
    _warn(progress, warnings, f"take.toml lists init frames {listed[:3]}{'...' if len(listed) > 3 else ''} but their "
                              f"keypoints do not show the init pose ({why}); starting from the keypoints instead")
    return []


def keypoint_start(model: BodyModel, kps: TakeKeypoints, energy: EnergyOf, *, candidates: Sequence[int],
                   init_frames: Sequence[int], levels: FitLevels, cfg: FitConfig, rng: np.random.Generator,
                   progress: Progress | None = None, warnings: list[str] | None = None) -> KeypointStart:
    """Initialization from 3D keypoints in any frame.

    Bone scales from the bone lengths (medians over ``candidates``); the start frame is
    the first init frame that shows the init pose, else the candidate frame with the
    most confident keypoints; the adaptation frames are those init frames, else
    ``cfg.diverse_frames`` candidates chosen for pose diversity. Each adaptation frame's
    pose comes from its keypoints and is refined by the frame's energy (silhouettes and
    keypoints) at the coarse levels.
    """
    from toolkit.fit.keypoint_pose import bone_scales_from_keypoints, diverse_frames, pose_from_keypoints

    rows = [kps.row(f) for f in candidates]
    use = [r for r in rows if r is not None]
    scales = bone_scales_from_keypoints(model.skeleton, kps.points[use], kps.point_conf[use])
    scales = np.clip(scales, *SCALE_BOUNDS)
    shape = BodyShape.identity(model)._replace(bone_scales=scales)
    poses: dict[int, np.ndarray] = {}
    for f in sorted(set(candidates) | set(init_frames)):
        r = kps.row(f)
        if r is None or kps.n_joints(f) < 6:
            continue
        try:
            kp = pose_from_keypoints(model.skeleton, kps.points[r], kps.point_conf[r], bone_scales=scales)
        except ValueError:
            continue
        poses[f] = kp.pose
    if not poses:
        raise ValueError("no frame has keypoints enough to place the actor (both hips and a shoulder "
                         "triangulated); run without keypoints (--no-keypoints)")
    if init_frames:
        frames = [f for f in init_frames if f in poses][: max(1, cfg.n_init_frames)] or [min(poses)]
        start = frames[0]
    else:
        cand = [f for f in candidates if f in poses]
        score = [float(kps.point_conf[kps.row(f)].sum()) for f in cand]
        start = cand[int(np.argmax(score))]
        P = np.array([poses[f] for f in cand])
        frames = [cand[int(i)] for i in diverse_frames(P, cfg.diverse_frames, first=cand.index(start))]
    facing = []
    refined = []
    coarse = levels.levels[:-1] or levels.levels
    for f in frames:
        r = fit_pose(model, shape, poses[f], energy(f), levels=coarse, method=cfg.method, max_evals=cfg.pose_evals,
                     sweeps=1, twist_weight=cfg.twist_weight, rng=rng)
        refined.append(r.pose)
        facing.append(math.degrees(r.pose[5]))
    r0 = kps.row(start)
    agree = pose_from_keypoints(model.skeleton, kps.points[r0], kps.point_conf[r0], bone_scales=scales).facing_agreement
    if np.isfinite(agree) and agree < 0.5:
        _warn(progress, warnings, f"frame {start}: the hip and shoulder lines of the keypoints disagree on the facing "
                                  f"(cosine {agree:.2f}): the facing may be wrong")
    _say(progress, f"init from keypoints: start frame {start}, adaptation frames {frames}, yaw "
                   f"{np.round(facing, 0).tolist()} deg, bone scales {np.round(scales, 2).tolist()}")
    return KeypointStart(shape, int(start), [int(f) for f in frames], np.array(refined), bool(init_frames))


def adapt_skeleton_stage(model: BodyModel, start: InitialPose | KeypointStart, energies: Sequence[SilhouetteEnergy], *,
                         levels: FitLevels, cfg: FitConfig, rng: np.random.Generator,
                         progress: Progress | None = None) -> SkeletonFit:
    """Skeleton adaptation (Sect. 6.1) on the init frames' energies, from ``start``: the
    first round at the level above the finest, the others at the finest. From an
    :class:`InitialPose` every frame starts from its pose; from a :class:`KeypointStart`
    each frame from its own."""
    lv = levels.levels
    sk_levels = lv[-2:-1] + lv[-1:] * (cfg.skeleton_iterations - 1) if len(lv) >= 2 else lv
    starts = list(start.poses) if isinstance(start, KeypointStart) else [start.pose] * len(energies)
    return adapt_skeleton(model, start.shape, starts, energies,
                          iterations=cfg.skeleton_iterations, levels=sk_levels, method=cfg.method,
                          max_evals=cfg.skeleton_evals, rng=rng, progress=progress)


def tracking_stage(model: BodyModel, shape: BodyShape, energy: EnergyOf, start_pose: np.ndarray, *,
                   start_frame: int, frame_range: tuple[int, int], levels: FitLevels, cfg: FitConfig,
                   rng: np.random.Generator, progress: Progress | None = None,
                   keypoints: TakeKeypoints | None = None) -> TrackResult:
    """The first tracking pass over ``frame_range`` from ``start_frame`` (Sect. 6.2);
    with ``keypoints`` a frame whose energy jumps is re-initialized from its own."""
    lv = levels.levels
    track_levels = lv[:-1] if cfg.track_coarse_only and len(lv) > 1 else lv
    reinit = None if keypoints is None else _reinit_from(model, shape, keypoints)
    return track_from(model, shape, energy, start_pose, start_frame=start_frame, span=frame_range,
                      levels=track_levels, options=cfg.pose_options(cfg.track_sweeps), reinit=reinit, rng=rng,
                      progress=progress)


def _reinit_from(model: BodyModel, shape: BodyShape, kps: TakeKeypoints) -> Callable[[int], np.ndarray | None]:
    """A frame's pose from its own 3D keypoints with the shape's bone scales (None if too few)."""
    from toolkit.fit.keypoint_pose import pose_from_keypoints

    def reinit(frame: int) -> np.ndarray | None:
        r = kps.row(frame)
        if r is None or kps.n_joints(frame) < 6:
            return None
        try:
            return pose_from_keypoints(model.skeleton, kps.points[r], kps.point_conf[r],
                                       bone_scales=shape.bone_scales).pose
        except ValueError:
            return None

    return reinit


def spatio_temporal_stage(model: BodyModel, shape: BodyShape, tracked: TrackResult, energy: EnergyOf, *,
                          levels: FitLevels, cfg: FitConfig,
                          progress: Progress | None = None) -> tuple[SpatioTemporalFit, list[int]]:
    """The spatio-temporal FFD (Sect. 6.2) on K key frames chosen among the tracked ones.

    Returns the fit and its key frames as frame indices.
    """
    frames = [int(f) for f in tracked.frames]
    stc = spatio_temporal_fit(model, shape, tracked.poses, lambda row: energy(frames[row]), k=cfg.k,
                              iterations=cfg.stc_iterations, level=levels.fine, pose_levels=[levels.fine],
                              method=cfg.method, max_evals=cfg.ffd_evals, twist_weight=cfg.twist_weight,
                              joint_offsets=cfg.joint_offsets, surface_offsets=cfg.surface_offsets,
                              progress=progress)
    key_frames = [frames[int(j)] for j in stc.key_frames]
    _say(progress, f"key frames {key_frames}")
    return stc, key_frames


def final_pose_stage(model: BodyModel, shape: BodyShape, energy: EnergyOf, tracked: TrackResult, *,
                     frames: Sequence[int], levels: FitLevels, cfg: FitConfig, rng: np.random.Generator,
                     progress: Progress | None = None) -> TrackResult:
    """Every frame of ``frames`` re-posed with the final shape (one sweep at the level
    above the finest unless ``cfg.track_coarse_only`` is off, ``cfg.final_sweeps`` at
    the finest)."""
    final_levels = levels.levels[-2:] if cfg.track_coarse_only else [levels.fine]
    first_pass = {int(f): p for f, p in zip(tracked.frames, tracked.poses)}
    return repose_frames(model, shape, energy, first_pass, frames=frames, levels=final_levels,
                         options=cfg.pose_options(cfg.final_sweeps), rng=rng, progress=progress)


# 7. writing -----------------------------------------------------------------------

def write_fit(out: Path, model: BodyModel, shape: BodyShape, poses: np.ndarray,
              frames: Sequence[int]) -> dict[int, PosedBody]:
    """``body.json``, ``poses.json`` and ``meshes_stc/<frame>.ply``; returns the posed
    bodies by frame."""
    (out / "meshes_stc").mkdir(exist_ok=True)
    write_body_json(out / "body.json", model, shape)
    posed = {f: model.evaluate(shape, p) for f, p in zip(frames, poses)}
    for f in frames:
        write_posed_ply(out / "meshes_stc" / f"{f:06d}.ply", posed[f], model)
    write_poses_json(out / "poses.json", np.asarray(poses), np.array([posed[f].joints for f in frames]),
                    frames=list(frames))
    return posed


def write_report(path: Path, doc: dict[str, Any]) -> None:
    """Write ``report.json``: strict JSON (NaN and infinities as null), atomically."""
    write_json(path, doc)


# the pipeline ---------------------------------------------------------------------

def _say(progress: Progress | None, msg: str) -> None:
    if progress is not None:
        progress(msg)


def _warn(progress: Progress | None, warnings: list[str] | None, msg: str) -> None:
    """Say a warning and keep it for ``report.json``."""
    _say(progress, f"warning: {msg}")
    if warnings is not None:
        warnings.append(msg)


def reconstruct_take(
    take: str | os.PathLike | Take,
    out: str | os.PathLike,
    *,
    frame_range: tuple[int | None, int | None] | None = None,
    refine: bool = True,
    overlays: bool = False,
    config: FitConfig | None = None,
    progress: Progress | None = None,
    runner: Any = None,
    resume: bool = False,
    keypoints: str | os.PathLike | bool | None = None,
) -> ReconstructionResult:
    """Reconstruct shape and motion of the actor of a take; write the output folder.

    Parameters
    ----------
    take : path or Take
        The take folder (FORMATS.md).
    out : path
        Output folder (created; existing files of the same names are replaced).
    frame_range : (start, stop) or None
        Half-open range of frames to write (either end None = open); default all.
    refine : bool
        Run the dynamic refinement of Sect. 7 (``meshes/``); False writes the
        silhouette-fit meshes to ``meshes/`` as well.
    overlays : bool
        Write ``overlays/<cam>/<frame>.png``: fitted silhouette over the image, XOR
        pixels coloured.
    config : FitConfig, optional
    progress : Progress, optional
        Receives one line per step (default: none).
    runner : studiocap.scaleout.Runner, optional
        Where the per-frame tasks run (:func:`studiocap.scaleout.open_runner`: a Dask
        cluster): the silhouettes (kept in ``OUT/.work/silhouettes/`` for every stage)
        and the refinement; the progress lines then count the run's tasks. Default in
        this process. The results are the same either way.
    resume : bool
        Continue an interrupted run in ``out`` with the same take, frames and options:
        a finished silhouette fit (``.work/fit.json``) is read back instead of being
        fitted again, and frames already refined are kept. An interrupted run is
        refused without it. Without anything to resume, the run starts afresh.
    keypoints : path, 'auto', True, False or None
        2D body keypoints: a folder of OpenPose-style JSON (``DIR/<cam>/<frame>.json``);
        ``'auto'`` (or True): MediaPipe Pose over the take when the ``keypoints`` extra is
        installed (into ``out/keypoints2d/``), silhouettes alone otherwise; None / False
        (default): silhouettes alone. ``studiocap reconstruct`` passes ``'auto'``
        unless ``--keypoints DIR`` or ``--no-keypoints``. With keypoints,
        ``keypoints3d.json`` is written (see the module docstring for what changes).

    Returns
    -------
    ReconstructionResult

    Raises
    ------
    toolkit.fileio.OutputLocked
        Another process is writing ``out`` (one run per output folder, for library
        users as for the command line, which holds the same lock: it is reentrant).
    """
    with OutputLock(out, what="reconstruction output"):
        return _reconstruct_take(take, out, frame_range=frame_range, refine=refine, overlays=overlays, config=config,
                                 progress=progress, runner=runner, resume=resume, keypoints=keypoints)


def _reconstruct_take(take: str | os.PathLike | Take, out: str | os.PathLike, *,
                      frame_range: tuple[int | None, int | None] | None, refine: bool, overlays: bool,
                      config: FitConfig | None, progress: Progress | None, runner: Any, resume: bool,
                      keypoints: str | os.PathLike | bool | None) -> ReconstructionResult:
    """:func:`reconstruct_take` with the lock of ``out`` held."""
    cfg = FitConfig() if config is None else config
    if not isinstance(cfg, FitConfig):
        raise TypeError(f"config must be a FitConfig, got {type(cfg).__name__}")
    tk = take if isinstance(take, Take) else Take.open(take)
    _check_world_frame(tk, progress)
    a, b = (None, None) if frame_range is None else frame_range
    a = 0 if a is None else check_int(a, name="frame_range start", minimum=0)
    b = tk.frames if b is None else min(check_int(b, name="frame_range stop", minimum=0), tk.frames)
    if a >= b:
        raise ValueError(f"{tk.path}: frames {a}:{b} (frame_range, --frames) select no frame of the take "
                         f"({tk.frames} frames: 0:{tk.frames})")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = BodyModel(resolution=cfg.resolution)  # a bad resolution is refused before anything is written
    key = _run_key(tk, cfg, a, b, refine, keypoints)
    fit_done = _begin_run(out, key, resume=resume)
    kept = None if runner is None else KeptSilhouettes(out)  # a distributed run: silhouettes as per-frame tasks
    sils = SilhouetteCache(tk, compute=kept)
    clock = _StageClock(sils)
    timings, cpu = clock.timings, clock.cpu  # cpu: this process's CPU time, comparable on a loaded machine
    levels = fit_levels(tk, cfg)
    rng = np.random.default_rng(cfg.seed)

    _say(progress, f"take {tk.path}: {len(tk.cameras)} cameras, frames {a}:{b}, model {model.n_vertices} vertices, "
                   f"fitting levels {levels.levels}")
    out_frames = list(range(a, b))
    warnings: list[str] = []
    listed_init = [i for i in tk.init_frames if 0 <= i < tk.frames]
    if kept is not None:  # every later stage reads them from OUT/.work/silhouettes/; one task total for the run
        sil_frames = sorted({*out_frames, *listed_init})
        runner.plan(len(sil_frames) + (len(out_frames) if refine else 0))
        with clock.stage("silhouettes"):
            kept.make(tk, sil_frames, runner=runner, resume=resume, progress=progress)
    # what a user should be told about the silhouettes before fitting (toolkit.checks):
    # empty or full masks, a camera that disagrees with the others; none at all is refused
    checked = sorted({*out_frames[:: max(1, len(out_frames) // 4)], *[i for i in listed_init if a <= i < b][:2]})
    with clock.stage("checks"):  # the silhouettes read here are booked to 'silhouettes'
        sil_warnings, refusal = silhouette_problems({f: sils(f) for f in checked}, tk.rig)
    if refusal is not None:
        raise ValueError(f"{tk.path}: {refusal}")
    for w in sil_warnings:
        _warn(progress, warnings, w)
    with clock.stage("keypoints"):
        kp_frames = list(range(min([a, *listed_init]), b))
        source = open_keypoint_source(tk, keypoints, out, frames=kp_frames, progress=progress)
        _say(progress, f"fitting to {source.description}")
        kps = None
        if source.source is not None:
            kps = gather_keypoints(tk, source.source, kp_frames, threshold_px=cfg.keypoint_threshold_px)
            for w in keypoint_warnings(kps):
                _warn(progress, warnings, w)
            write_take_keypoints3d(out / "keypoints3d.json", kps, out_frames)

    def energy(frame: int) -> SilhouetteEnergy:
        return frame_energy(tk, sils, frame, n_levels=levels.n_levels, keypoints=kps, config=cfg)

    if fit_done is not None:
        _say(progress, f"resuming: the silhouette fit of {out} is complete; reading it back")
        shape, posed, fit_info = _read_fit(out, model, out_frames, fit_done)
        final_poses = np.array(fit_info.pop("poses"))
    else:
        init_detected = None
        with clock.stage("init"):
            if kps is None:
                if not listed_init:
                    _warn(progress, warnings, f"take.toml lists no init frames: frame {a} is taken to show the init "
                                              f"pose (standing, arms raised sideways); give 2D keypoints "
                                              f"(--keypoints DIR, or install the keypoints extra) to start from any pose")
                init_frames = init_frames_used(tk, a, cfg)
                init_energies = [energy(i) for i in init_frames]
                with _in_take(tk, f"init frame {init_frames[0]}"):
                    start: InitialPose | KeypointStart = initialize_actor(model, init_energies[0], levels=levels, cfg=cfg,
                                                                          progress=progress, warnings=warnings)
            else:
                shown = init_pose_frames(tk, kps, progress=progress, warnings=warnings)
                init_detected = bool(shown)
                with _in_take(tk, f"placing the actor from the keypoints of frames {a}:{b}"):
                    start = keypoint_start(model, kps, energy, candidates=out_frames,
                                           init_frames=_spread(shown, cfg.n_init_frames), levels=levels, cfg=cfg,
                                           rng=rng, progress=progress, warnings=warnings)
                init_frames = start.frames
                init_energies = [energy(i) for i in init_frames]
            start_frame = start.start_frame if isinstance(start, KeypointStart) else init_frames[0]
        with clock.stage("skeleton_adaptation"):
            sk = adapt_skeleton_stage(model, start, init_energies, levels=levels, cfg=cfg, rng=rng, progress=progress)
        with clock.stage("pose_tracking"):
            tracked = tracking_stage(model, sk.shape, energy, sk.poses[init_frames.index(start_frame)],
                                     start_frame=start_frame, frame_range=(a, b), levels=levels, cfg=cfg, rng=rng,
                                     progress=progress, keypoints=kps)
        with clock.stage("stc"):
            stc, key_frames = spatio_temporal_stage(model, sk.shape, tracked, energy, levels=levels, cfg=cfg,
                                                    progress=progress)
        shape = stc.shape
        with clock.stage("pose_final"):
            final = final_pose_stage(model, shape, energy, tracked, frames=out_frames, levels=levels, cfg=cfg,
                                     rng=rng, progress=progress)
        with clock.stage("write"):
            (out / "meshes").mkdir(exist_ok=True)
            posed = write_fit(out, model, shape, final.poses, out_frames)
        final_poses = final.poses
        fit_info = {
            "init_frames_used": init_frames,
            "key_frames": key_frames,
            "tracking_retried_frames": [int(f) for f in tracked.frames[tracked.retried]],
            "tracking_start_frame": int(start_frame),
            "tracking_reinitialized_frames": ([] if tracked.reinitialized is None else
                                              [int(f) for f in tracked.frames[tracked.reinitialized]]),
            "init_pose_detected": init_detected,
            "fit_warnings": list(warnings),
            "skeleton_adaptation_ef_px": sk.xor_px.tolist(),
            "stc_ef_r_px": stc.xor_px.tolist(),
        }
        write_json(out / WORK_DIR / "fit.json", {"key": key, **fit_info})
    (out / "meshes").mkdir(exist_ok=True)
    if refine:
        with clock.stage("refine"):
            _say(progress, "dynamic refinement (Sect. 7)")
            for f in out_frames:  # the silhouettes computed above, kept for the refinement tasks
                if kept is None or f not in kept.frames:
                    write_frame_silhouettes(out, f, *sils(f))
            refine_frames(tk, out, out_frames, runner=runner, seed=cfg.seed, resume=resume, progress=progress)
    else:
        for f in out_frames:
            write_posed_ply(out / "meshes" / f"{f:06d}.ply", posed[f], model)

    with clock.stage("report"):
        rows, ious = _report_rows(tk, posed, out_frames, out if overlays else None, silhouettes=sils)
        if kps is not None:
            kp_rows = keypoint_rows(tk, kps, posed, out_frames, out if overlays else None)
            for row, extra in zip(rows, kp_rows):
                row.update(extra)
    all_warnings = list(dict.fromkeys(list(fit_info.pop("fit_warnings", [])) + warnings))
    report = {
        "format": REPORT_FORMAT,
        "frames": rows,
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "timings_cpu_s": {k: round(v, 3) for k, v in cpu.items()},
        "refined": bool(refine),
        "meshes_note": None if refine else "run with --no-refine: meshes/ holds the silhouette-fit (STC) meshes",
        **fit_info,
        "resumed_fit": fit_done is not None,
        "workers": 1 if runner is None else int(runner.workers),
        "fit_to": source.description,
        "keypoints_used": kps is not None,
        "warnings": all_warnings,
        "config": dataclasses.asdict(cfg),
    }
    write_report(out / "report.json", report)
    if overlays:
        from .report import write_fit_report

        write_fit_report(out, report, cameras=tk.cameras, title=f"studiocap reconstruct: {tk.path.name}")
    _finish_run(out, key, out_frames)
    mean_iou = {c: float(np.mean(v)) for c, v in ious.items() if v}
    _say(progress, "mean IoU per camera: " + ", ".join(f"{c} {v:.3f}" for c, v in mean_iou.items()))
    _say(progress, "timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
    return ReconstructionResult(out, out_frames, final_poses, shape, timings, mean_iou, source.description,
                                all_warnings)


@contextlib.contextmanager
def _in_take(take: Take, what: str) -> Iterator[None]:
    """A ValueError of the fit (toolkit names no file: "masks: the visual hull holds 0
    voxels") gets the take, the step and the cameras, so the one-line error says where."""
    try:
        yield
    except ValueError as exc:
        msg = str(exc)
        if str(take.path) in msg:
            raise
        raise ValueError(f"{take.path}: {what} (cameras {', '.join(take.cameras)}): {msg}") from exc


# 8. interrupted runs: the marker, the finished fit, stale files ----------------------

def _check_world_frame(take: Take, progress: Progress | None) -> None:
    """Refuse a rig whose +Z points down (the body would be fitted under the floor);
    say what else looks doubtful (millimetres, a world that is one camera's frame)."""
    from calib.formats import check_rig_axes

    for problem in check_rig_axes(take.rig):
        if problem.kind == "z_down":
            raise ValueError(f"{take.path / 'rig.toml'}: {problem.message}; studiocap's world has +Z up "
                             f"(convert the rig with 'studiocap rig convert' or flip its world frame)")
        _say(progress, f"warning: {take.path / 'rig.toml'}: {problem.message}")


def _run_key(take: Take, cfg: FitConfig, a: int, b: int, refine: bool, keypoints: Any = None) -> str:
    """What makes two runs the same run: the take (its take.toml and rig), the frames,
    the options (the keypoints among them)."""
    import hashlib

    h = hashlib.sha1()
    for name in ("take.toml", "rig.toml"):
        p = take.path / name
        h.update(p.read_bytes() if p.is_file() else b"")
    kp = keypoints if keypoints in (None, False, True, "auto") else str(Path(keypoints).resolve())
    h.update(repr((str(take.path.resolve()), a, b, bool(refine), sorted(dataclasses.asdict(cfg).items()))).encode())
    if kp not in (None, False):
        h.update(repr(("keypoints", kp)).encode())
    return h.hexdigest()[:16]


def _begin_run(out: Path, key: str, *, resume: bool) -> dict[str, Any] | None:
    """Mark ``out`` as holding a run in progress; return the finished fit to resume, if any.

    Raises
    ------
    ValueError
        ``out`` holds an interrupted run and ``resume`` is off, or ``resume`` is on and
        the interrupted run was another (other take, frames or options).
    """
    import json

    marker = out / WORK_DIR / "run.json"
    marker.parent.mkdir(parents=True, exist_ok=True)
    state = None
    if marker.is_file():
        try:
            state = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            state = {"state": "running", "key": None}
    if state is not None and state.get("state") == "running" and not resume:
        raise ValueError(f"{out}: holds an interrupted reconstruction (.work/run.json); rerun with --resume to "
                         f"continue it, or write to another folder")
    if resume and state is not None and state.get("key") not in (None, key):
        raise ValueError(f"{out}: the run there used another take, frames or options; --resume cannot continue it")
    write_json(marker, {"state": "running", "key": key})
    if not resume:
        return None
    fit = out / WORK_DIR / "fit.json"
    try:
        doc = json.loads(fit.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if doc.get("key") == key else None


def _read_fit(out: Path, model: BodyModel, frames: list[int], fit: dict[str, Any]) -> tuple[BodyShape, dict[int, PosedBody], dict[str, Any]]:
    """The silhouette fit a run finished: the shape, the posed bodies, the report's fit figures."""
    from toolkit.body.model import read_body_json, read_poses_json

    _, shape = read_body_json(out / "body.json")
    doc = read_poses_json(out / "poses.json")
    by_frame = {int(r["frame"]): np.asarray(r["values"], dtype=float) for r in doc["frames"]}
    missing = [f for f in frames if f not in by_frame]
    if missing:
        raise ValueError(f"{out / 'poses.json'}: lacks frames {missing[:5]} of the run to resume")
    poses = np.array([by_frame[f] for f in frames])
    posed = {f: model.evaluate(shape, p) for f, p in zip(frames, poses)}
    info = {k: v for k, v in fit.items() if k != "key"}
    info["poses"] = poses
    return shape, posed, info


def _finish_run(out: Path, key: str, frames: list[int]) -> None:
    """Remove meshes of frames this run did not write (an earlier, longer run's), then
    mark the run done."""
    keep = {f"{f:06d}.ply" for f in frames}
    for sub in ("meshes", "meshes_stc"):
        d = out / sub
        if d.is_dir():
            for p in d.glob("*.ply"):
                if p.name not in keep and not p.is_symlink():
                    p.unlink()
    write_json(out / WORK_DIR / "run.json", {"state": "done", "key": key})


# 9. the report ----------------------------------------------------------------------

def report_row(take: Take, posed: PosedBody, frame: int, camera_names: Sequence[str], masks: Sequence[np.ndarray], *,
               overlay_dir: Path | None = None) -> dict[str, Any]:
    """One frame's row of ``report.json``: XOR pixels and IoU per camera at full
    resolution of the posed body ``posed`` against the silhouettes (and its overlays
    under ``overlay_dir/overlays/<cam>/``)."""
    from .overlays import silhouette_overlay, write_overlay

    cameras = {c.name: c for c in take.rig}
    xor_px, iou = {}, {}
    for n, m in zip(camera_names, masks):
        sil = rasterize_silhouette(posed.V, posed.F, cameras[n])
        xor_px[n] = int(silhouette_xor(sil, m))
        iou[n] = float(silhouette_iou(sil, m))
        if overlay_dir is not None:
            img = take.image(n, frame) if take.has_image(n, frame) else None
            write_overlay(overlay_dir / "overlays" / n / f"{frame:06d}.png", silhouette_overlay(img, sil, m))
    return {"frame": frame, "silhouette_xor_px": xor_px, "silhouette_iou": iou}


def _report_rows(take: Take, posed: dict[int, PosedBody], frames: list[int], overlay_dir: Path | None, *,
                 silhouettes: Callable[[int], tuple[list[str], list[np.ndarray]]]
                 ) -> tuple[list[dict[str, Any]], dict[str, list[float]]]:
    """:func:`report_row` of every frame, and the IoU values per camera name."""
    rows = [report_row(take, posed[f], f, *silhouettes(f), overlay_dir=overlay_dir) for f in frames]
    ious: dict[str, list[float]] = {c: [] for c in take.cameras}
    for row in rows:
        for n, v in row["silhouette_iou"].items():
            ious[n].append(v)
    return rows, ious


def keypoint_rows(take: Take, kps: TakeKeypoints, posed: dict[int, PosedBody], frames: list[int],
                  overlay_dir: Path | None) -> list[dict[str, Any]]:
    """Per frame: the RMS distance between the fitted model's joints and the 2D keypoints
    used, per camera [px] (``keypoint_model_px``), and the triangulated keypoints'
    reprojection error (``keypoint_reprojection_px``); with ``overlay_dir`` the
    pictures ``overlays/keypoints/<cam>/<frame>.png`` (:func:`studiocap.overlays.keypoint_overlay`:
    detections, reprojected 3D keypoints, the model's joints)."""
    from toolkit.fit.keypoint_pose import KEYPOINT_JOINTS

    from .overlays import keypoint_overlay, write_overlay

    kj = [JOINT_INDEX[n] for n in KEYPOINT_JOINTS]
    cams = list(take.rig)
    rows = []
    for f in frames:
        i = kps.row(f)
        if i is None:
            rows.append({})
            continue
        model_px, rep_px = {}, {}
        P = kps.points[i]
        good = np.all(np.isfinite(P), axis=1)
        for j, cam in enumerate(cams):
            X = posed[f].joints[kj]
            uvm = cam.project(X)
            w = kps.conf[i, j] > 0
            if w.any():
                model_px[cam.name] = round(float(np.sqrt(np.mean(np.sum((uvm[w] - kps.uv[i, j, w]) ** 2, axis=1)))), 2)
            if np.isfinite(kps.reprojection_px[i, j]):
                rep_px[cam.name] = round(float(kps.reprojection_px[i, j]), 2)
            if overlay_dir is not None and take.has_image(cam.name, f):
                reproj = np.full((len(P), 2), np.nan)
                if good.any():
                    reproj[good] = cam.project(P[good])
                pic = keypoint_overlay(take.image(cam.name, f), kps.detected_uv[i, j], kps.detected_conf[i, j], reproj,
                                       model_joints=uvm)
                write_overlay(overlay_dir / "overlays" / "keypoints" / cam.name / f"{f:06d}.png", pic)
        rows.append({"keypoint_model_px": model_px, "keypoint_reprojection_px": rep_px})
    return rows
