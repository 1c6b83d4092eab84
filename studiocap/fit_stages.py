"""The fit stages of the reconstruction (Sect. 6), each a call over a take.

:func:`studiocap.reconstruct.reconstruct_take` runs them in order:
:func:`fit_levels` (the image pyramid), :func:`frame_energy` (a frame's silhouette
energy, with the keypoint term where keypoints are given), :func:`initialize_actor`
or :func:`keypoint_start` (the start pose: visual hull and facing, or 3D keypoints),
:func:`adapt_skeleton_stage` (Sect. 6.1), :func:`keypoint_markers_stage` (where the
keypoints sit on this actor's bones, with keypoints), :func:`tracking_stage` (pose tracking),
:func:`spatio_temporal_stage` (the spatio-temporal FFD on K key frames, Sect. 6.2),
:func:`final_pose_stage` (every frame re-posed with the final shape) and
:func:`write_fit` (``body.json``, ``poses.json``, ``meshes_stc/``). The options are
:class:`studiocap.reconstruct.FitConfig`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ingest.take import Take
from toolkit.body.model import BodyModel, BodyShape, PosedBody, write_body_json, write_poses_json, write_posed_ply
from toolkit.body.skeleton import SEGMENT_NAMES
from toolkit.checks import Progress, say
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.pose import fit_pose
from toolkit.fit.skeleton_scale import SCALE_BOUNDS, InitialPose, SkeletonFit, adapt_skeleton, initial_pose
from toolkit.fit.spatio_temporal import SpatioTemporalFit, spatio_temporal_fit
from toolkit.fit.tracking import TrackResult, repose_frames, track_from
from toolkit.silhouette import pyramid_size

from .fit_report import say_warning
from .take_keypoints import TakeKeypoints

if TYPE_CHECKING:
    from .reconstruct import FitConfig

__all__ = [
    "COARSEST_PX",
    "EnergyOf",
    "FitLevels",
    "KeypointStart",
    "adapt_skeleton_stage",
    "final_pose_stage",
    "fit_levels",
    "frame_energy",
    "init_frames_used",
    "init_pose_frames",
    "initialize_actor",
    "keypoint_markers_stage",
    "keypoint_start",
    "spread_frames",
    "spatio_temporal_stage",
    "tracking_stage",
    "write_fit",
]

#: A frame's silhouette energy by frame index.
EnergyOf = Callable[[int], SilhouetteEnergy]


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
                 config: FitConfig | None = None, markers: np.ndarray | None = None) -> SilhouetteEnergy:
    """The silhouette energy of one frame over the cameras that recorded it (with the
    frame's keypoint term when ``keypoints`` are given; weights from ``config``; the
    keypoints compared with virtual markers of offsets ``markers (13, 3)`` [m] when
    given, :func:`keypoint_markers_stage`)."""
    camera_names, masks = silhouettes(frame)
    if not camera_names:
        raise ValueError(f"{take.path}: frame {frame} has no image in any camera")
    by_name = {c.name: c for c in take.rig}
    cams = [by_name[n] for n in camera_names]
    term, weight = None, 0.0
    if keypoints is not None:
        if config is None:
            from .reconstruct import FitConfig

            config = FitConfig()
        cfg = config
        term = keypoints.term(frame, cams, scale_px=cfg.keypoint_scale_px, offsets=markers)
        weight = cfg.keypoint_weight
    return SilhouetteEnergy(masks, cams, levels=n_levels, coarsest_px=COARSEST_PX, keypoints=term,
                            keypoint_weight=weight, closed=True)  # the body model's segments are closed


def spread_frames(frames: Sequence[int], n: int) -> list[int]:
    """``n`` of ``frames`` spread evenly over them (all if fewer)."""
    if not frames:
        return []
    n = max(1, min(n, len(frames)))
    return sorted({int(frames[int(round(j))]) for j in np.linspace(0, len(frames) - 1, n)})


def init_frames_used(take: Take, start: int, cfg: FitConfig) -> list[int]:
    """The init frames the skeleton adaptation uses: ``cfg.n_init_frames`` spread over
    the take's init frames (``start`` if the take has none)."""
    return spread_frames([i for i in take.init_frames if 0 <= i < take.frames] or [start], cfg.n_init_frames)


#: Two facings whose EF differ by less than this fraction are a near tie (a warning).
FACING_TIE = 0.05


def initialize_actor(model: BodyModel, energy: SilhouetteEnergy, *, levels: FitLevels, cfg: FitConfig,
                     keypoints: TakeKeypoints | None = None, frame: int | None = None,
                     progress: Progress | None = None, warnings: list[str] | None = None) -> InitialPose:
    """Position, height, facing and a first pose of the actor in an init frame (from the
    silhouettes; with ``keypoints`` of that ``frame`` their hip line decides the facing).
    A facing decided by a near tie of the silhouettes alone, or against them by the
    keypoints, is added to ``warnings``."""
    r = None if keypoints is None or frame is None else keypoints.row(frame)
    hips = None if r is None else (keypoints.points[r], keypoints.point_conf[r])
    ip = initial_pose(model, energy, level=levels.levels[0], method=cfg.method, keypoints=hips)
    say(progress, f"init: actor at {np.round(ip.placement.position[:2], 3).tolist()} m, "
                   f"height {ip.placement.height_m:.2f} m, "
                   f"facing EF {ip.yaw_xor_px.tolist()} px -> yaw {math.degrees(ip.pose[5]):.0f} deg")
    ef = np.sort(np.asarray(ip.yaw_xor_px, dtype=float))
    gap = 0.0 if len(ef) != 2 or ef[1] <= 0 else (ef[1] - ef[0]) / ef[1]
    if ip.xor_px > ef[0]:  # the keypoints chose the facing the silhouettes liked less
        say_warning(progress, warnings, f"the facing was decided by the 2D keypoints' hip line against the "
                                        f"silhouettes, which favoured the other facing by {100 * gap:.1f} % in EF")
    elif len(ef) == 2 and gap < FACING_TIE and ip.facing_from == "silhouettes":
        fix = ("the frame's keypoints do not show both hips" if hips is not None else
               "give 2D keypoints (--keypoints DIR, or install the keypoints extra) to decide it")
        say_warning(progress, warnings, f"the facing was decided by a near tie ({100 * gap:.1f} % "
                                        f"difference in EF between the two facings): it may be 180 degrees off; {fix}")
    return ip


#: Segments the keypoint start does not scale by the keypoints' lengths: the hips' and the
#: shoulders' widths, the trunk between them, the neck and the thighs are measured between a 2D
#: detector's hip and shoulder landmarks, which mark the body's surface, not the joint centres
#: (on the independent actor MediaPipe's triangulated hips sit 3 cm inward and 3 cm up of the
#: rig's hip joints, its shoulders 1-2 cm inward and 2-3 cm down). Measured so, the pelvis came
#: out 15 % narrow and the thighs 6-10 % long, the hips 7-8 cm high, and the silhouettes' skeleton
#: adaptation did not undo it. They start from the limbs' median scale (the body's size) and are
#: left to the adaptation, as in the init-pose start (docs/EXPERIMENTS.md, session 8).
SURFACE_LANDMARK_SEGMENTS = ("pelvis", "abdomen", "thorax", "head", "thigh_l", "thigh_r")


class KeypointStart(NamedTuple):
    """Where and how a fit with keypoints starts (:func:`keypoint_start`).

    Attributes
    ----------
    shape : BodyShape
        The template with bone scales from the keypoints' bone lengths (those of
        :data:`SURFACE_LANDMARK_SEGMENTS` at the limbs' median).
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
    from toolkit.fit.keypoint_checks import check_init_pose

    listed = [i for i in take.init_frames if kps.row(i) is not None]
    if not listed:
        return []
    checks = {i: check_init_pose(kps.points[kps.row(i)], kps.point_conf[kps.row(i)]) for i in listed}
    shown = [i for i in listed if checks[i].shows]
    if 2 * len(shown) > len(listed):
        say(progress, f"init pose: shown in {len(shown)} of the {len(listed)} init frames listed by take.toml")
        return shown
    why = next((c.reason for c in checks.values() if not c.shows), "")
    say_warning(progress, warnings, f"take.toml lists init frames {listed[:3]}{'...' if len(listed) > 3 else ''} but their "
                              f"keypoints do not show the init pose ({why}); starting from the keypoints instead")
    return []


def keypoint_start(model: BodyModel, kps: TakeKeypoints, energy: EnergyOf, *, candidates: Sequence[int],
                   init_frames: Sequence[int], levels: FitLevels, cfg: FitConfig, rng: np.random.Generator,
                   progress: Progress | None = None, warnings: list[str] | None = None) -> KeypointStart:
    """Initialization from 3D keypoints in any frame.

    Bone scales from the bone lengths (medians over ``candidates``), but for
    :data:`SURFACE_LANDMARK_SEGMENTS`, which start from the limbs' median scale; the start frame is
    the first init frame that shows the init pose, else the candidate frame with the
    most confident keypoints; the adaptation frames are those init frames, else
    ``cfg.diverse_frames`` candidates chosen for pose diversity. Each adaptation frame's
    pose comes from its keypoints and is refined by the frame's energy (silhouettes and
    keypoints) at the coarse levels.
    """
    from toolkit.fit.keypoint_checks import diverse_frames
    from toolkit.fit.keypoint_start import bone_scales_from_keypoints, pose_from_keypoints

    rows = [kps.row(f) for f in candidates]
    use = [r for r in rows if r is not None]
    scales = bone_scales_from_keypoints(model.skeleton, kps.points[use], kps.point_conf[use])
    landmark = [SEGMENT_NAMES.index(n) for n in SURFACE_LANDMARK_SEGMENTS]
    limbs = np.setdiff1d(np.arange(len(scales)), landmark)
    scales[landmark] = float(np.nanmedian(scales[limbs]))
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
        say_warning(progress, warnings, f"frame {start}: the hip and shoulder lines of the keypoints disagree on the facing "
                                  f"(cosine {agree:.2f}): the facing may be wrong")
    say(progress, f"init from keypoints: start frame {start}, adaptation frames {frames}, yaw "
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
                   keypoints: TakeKeypoints | None = None, markers: np.ndarray | None = None) -> TrackResult:
    """The first tracking pass over ``frame_range`` from ``start_frame`` (Sect. 6.2);
    with ``keypoints`` a frame whose energy jumps, or whose hip line turns more than
    :data:`TRACK_HIP_TURN_DEG` from its keypoints', is re-initialized from its own (moved
    from the markers to the joints when ``markers`` are given)."""
    lv = levels.levels
    track_levels = lv[:-1] if cfg.track_coarse_only and len(lv) > 1 else lv
    reinit = None if keypoints is None else _reinit_from(model, shape, keypoints, markers)
    doubt = None if keypoints is None else _doubt_from(model, shape, keypoints)
    return track_from(model, shape, energy, start_pose, start_frame=start_frame, span=frame_range,
                      levels=track_levels, options=cfg.pose_options(cfg.track_sweeps), reinit=reinit, doubt=doubt,
                      rng=rng, progress=progress)


#: Tracking refits a frame from its own keypoints when the fitted hip line is turned more
#: than this from the keypoints' [deg]. A fit that tracks well stays within 16 degrees of
#: them (simulated walks, Tai Chi, squats, both actors); the template actor's walk
#: tracked backwards from frame 22 drifted, its pelvis turned 23-35 degrees against the
#: legs in frames 0-6 while each frame's energy changed smoothly (docs/EXPERIMENTS.md,
#: session 9). Issue 14 asks for the facing within 30 degrees.
TRACK_HIP_TURN_DEG = 20.0


def _doubt_from(model: BodyModel, shape: BodyShape, kps: TakeKeypoints) -> Callable[[int, np.ndarray], bool]:
    """Whether a frame's fitted pose is turned from its keypoints' hip line by more than
    :data:`TRACK_HIP_TURN_DEG` (False where the frame has no hip keypoints)."""
    from toolkit.body.skeleton import forward_kinematics
    from toolkit.fit.keypoint_checks import hip_line_turn_deg

    def doubt(frame: int, pose: np.ndarray) -> bool:
        r = kps.row(frame)
        if r is None:
            return False
        positions = forward_kinematics(model.skeleton, pose, bone_scales=shape.bone_scales,
                                       joint_offsets=shape.joint_offsets).positions
        return bool(hip_line_turn_deg(positions, kps.points[r], kps.point_conf[r]) > TRACK_HIP_TURN_DEG)

    return doubt


def _reinit_from(model: BodyModel, shape: BodyShape, kps: TakeKeypoints,
                 markers: np.ndarray | None = None) -> Callable[[int], np.ndarray | None]:
    """A frame's pose from its own 3D keypoints with the shape's bone scales (None if too
    few). With ``markers`` the keypoints are moved from the markers to the joints with the
    bones' rotations of a first solve, then solved again."""
    from toolkit.body.skeleton import SEGMENT_JOINT, forward_kinematics
    from toolkit.fit.keypoint_start import pose_from_keypoints
    from toolkit.fit.keypoint_term import marker_displacements

    def reinit(frame: int) -> np.ndarray | None:
        r = kps.row(frame)
        if r is None or kps.n_joints(frame) < 6:
            return None
        X, conf = kps.points[r], kps.point_conf[r]
        try:
            pose = pose_from_keypoints(model.skeleton, X, conf, bone_scales=shape.bone_scales).pose
            if markers is not None and np.any(markers):
                Q = forward_kinematics(model.skeleton, pose, bone_scales=shape.bone_scales).rotations[list(SEGMENT_JOINT)]
                X = X - marker_displacements(Q, markers)
                pose = pose_from_keypoints(model.skeleton, X, conf, bone_scales=shape.bone_scales).pose
            return pose
        except ValueError:
            return None

    return reinit


def keypoint_markers_stage(model: BodyModel, fit: SkeletonFit, frames: Sequence[int], kps: TakeKeypoints, *,
                           progress: Progress | None = None) -> np.ndarray | None:
    """Where the keypoints sit on this actor's bones: virtual-marker offsets (13, 3) [m]
    from the skeleton adaptation's frames and poses, where the silhouettes fix the body
    (:func:`toolkit.fit.keypoint_markers.estimate_marker_offsets`); None if none of
    ``frames`` has 3D keypoints.

    Those poses were fitted with the keypoint term on the joint centres, which pulls them
    towards the keypoints; re-fitting them to the silhouettes alone first was tried and
    moved no offset by more than 3 mm at 256 px (``docs/EXPERIMENTS.md``), so it is not done."""
    from toolkit.fit.keypoint_markers import estimate_marker_offsets
    from toolkit.fit.landmarks import KEYPOINT_JOINTS

    rows = [(int(f), kps.row(f), p) for f, p in zip(frames, fit.poses)]
    rows = [(f, r, p) for f, r, p in rows if r is not None]
    if not rows:
        return None
    bodies = [model.evaluate(fit.shape, p) for _, _, p in rows]
    use = [r for _, r, _ in rows]
    est = estimate_marker_offsets(kps.points[use], kps.point_conf[use], np.array([b.joints for b in bodies]),
                                  np.array([b.segment_transforms[:, :3, :3] for b in bodies]))
    mm = ", ".join(f"{n} {np.round(1000 * o).astype(int).tolist()}" for n, o in zip(KEYPOINT_JOINTS, est.offsets)
                   if n[-2:] != "_r")
    say(progress, f"keypoint markers from frames {[f for f, _, _ in rows]} (offsets [right, forward, up] in mm, "
                  f"the right side mirrored): {mm}")
    return est.offsets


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
                              budgets=cfg.spatio_temporal_budgets, progress=progress)
    key_frames = [frames[int(j)] for j in stc.key_frames]
    say(progress, f"key frames {key_frames}")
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
