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
  (:func:`toolkit.fit.keypoint_checks.check_init_pose`): detected, not assumed; where they
  do, the actor is placed and its skeleton adapted on their silhouettes alone, as without
  keypoints, and the keypoints join from tracking on: a detector's keypoints are not the
  anatomical joint centres (MediaPipe's hips and ankles sit 3-4 cm above the joints of an
  independent actor's rig), and bone lengths taken from them put the hips 4-6 cm too high,
  where the silhouettes do not move them (docs/EXPERIMENTS.md, session 6);
- without them, tracking starts in the frame with the best keypoints, from the pose of
  its 3D keypoints (position, facing, joint angles; bone scales from the bone lengths,
  :func:`toolkit.fit.keypoint_start.pose_from_keypoints`) refined by the silhouette
  energy, and the skeleton is adapted on frames chosen for pose diversity
  (:func:`toolkit.fit.keypoint_checks.diverse_frames`);
- a tracked frame whose energy jumps, or whose hip line turns more than
  :data:`.fit_stages.TRACK_HIP_TURN_DEG` from its keypoints' (a slow drift), is
  re-initialized from its own keypoints (``reinit`` and ``doubt`` of
  :func:`toolkit.fit.tracking.track_poses`).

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
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ingest.take import Take
from toolkit.body.model import POSES_FORMAT, BodyModel, BodyShape, write_posed_ply
from toolkit.checks import Progress, cameras_all_foreground, check_int, frames_text, say, silhouette_problems
from toolkit.fileio import OutputLock, write_json
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.skeleton_scale import InitialPose
from toolkit.fit.spatio_temporal import SpatioTemporalBudgets
from toolkit.fit.tracking import PoseOptions

from .fit_report import keypoint_rows, report_rows, say_warning, write_report
from .fit_stages import (
    KeypointStart,
    adapt_skeleton_stage,
    final_pose_stage,
    fit_levels,
    frame_energy,
    init_frames_used,
    init_pose_frames,
    initialize_actor,
    keypoint_markers_stage,
    keypoint_start,
    spatio_temporal_stage,
    spread_frames,
    tracking_stage,
    write_fit,
)
from .run_state import abandon_run, begin_run, check_output_folder, finish_run, read_finished_fit, run_key
from .chunks import KeptSilhouettes
from .scaleout import WORK_DIR, refine_frames, write_frame_silhouettes
from .silhouettes import SilhouetteCache, frame_silhouettes
from .take_keypoints import (
    estimate_take_sync,
    gather_keypoints,
    keypoint_warnings,
    open_keypoint_source,
    write_take_keypoints3d,
)

__all__ = [
    "POSES_FORMAT",
    "REPORT_FORMAT",
    "FitConfig",
    "ReconstructionResult",
    "frame_silhouettes",
    "reconstruct_take",
]

REPORT_FORMAT = "studiocap-report/1"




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
        Body model resolution (:class:`toolkit.body.model.BodyModel`; 32: 3676 vertices).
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
    spatio_temporal_budgets : SpatioTemporalBudgets
        Budgets of the other fits in each spatio-temporal round (bone-scale refit,
        pivots, surface offsets, key-frame re-posing); the default leaves those
        functions' own (:class:`toolkit.fit.spatio_temporal.SpatioTemporalBudgets`).
    twist_weight : float
        Weight of the limb-twist prior in the tracking, final and key-frame pose fits
        (:func:`toolkit.fit.priors.twist_penalty`, [1 / rad**2]); 0 fits EF alone.
    joint_offsets, surface_offsets : bool
        Fit, in every round of the spatio-temporal FFD, the pivots of the knees, hips,
        shoulders and elbows and a static normal-displacement layer on the key frames
        (:func:`toolkit.fit.spatio_temporal.spatio_temporal_fit`; beyond the paper, for
        bodies the template was not made from). On by default: on three seeds of the
        independent base-mesh actor they raise every IoU and lower the surface and joint
        errors, on the template actor they change nothing beyond noise, for 24-33 % more
        spatio-temporal time (``docs/EXPERIMENTS.md``, issue 13); False, False is the
        paper's fit.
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
    keypoint_markers : bool
        After the skeleton adaptation, estimate where each keypoint sits on this actor's
        bone (a virtual marker: an offset per keypoint in its bone's frame,
        :mod:`toolkit.fit.keypoint_markers`) on the adaptation frames
        (:func:`.fit_stages.keypoint_markers_stage`), and compare the
        keypoints with those markers instead of the joint centres in tracking,
        re-initialization, the spatio-temporal stage and the final poses (the start and
        the adaptation use the joint centres: no silhouette-fixed pose exists yet). Off
        by default: on the cut-down fits of ``docs/EXPERIMENTS.md`` (issue 14, session 5)
        its gains are within the run-to-run variation of the fit.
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
    spatio_temporal_budgets: SpatioTemporalBudgets = SpatioTemporalBudgets()
    twist_weight: float = 1.0
    joint_offsets: bool = True
    surface_offsets: bool = True
    seed: int = 0
    keypoint_weight: float = 0.5
    keypoint_scale_px: float = 10.0
    keypoint_threshold_px: float = 20.0
    diverse_frames: int = 3
    keypoint_markers: bool = False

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


# the pipeline ---------------------------------------------------------------------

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
        try:
            return _reconstruct_take(take, out, frame_range=frame_range, refine=refine, overlays=overlays,
                                     config=config, progress=progress, runner=runner, resume=resume, keypoints=keypoints)
        except (ValueError, TypeError) as exc:  # a refused input: not a run to resume
            abandon_run(Path(out), str(exc))
            raise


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
    asked = tk.frames if b is None else check_int(b, name="frame_range stop", minimum=0)
    b = min(asked, tk.frames)
    if a >= b:
        raise ValueError(f"{tk.path}: frames {a}:{asked} (frame_range, --frames) select no frame of the take "
                         f"({tk.frames} frames: 0:{tk.frames})")
    out = Path(out)
    check_output_folder(out, inputs={"take": tk.path, "keypoint folder": keypoints
                                     if isinstance(keypoints, (str, os.PathLike)) else None})
    out.mkdir(parents=True, exist_ok=True)
    model = BodyModel(resolution=cfg.resolution)  # a bad resolution is refused before anything is written
    key = run_key(tk, cfg, a, b, refine, keypoints)
    fit_done = begin_run(out, key, resume=resume)
    kept = None if runner is None else KeptSilhouettes(out)  # a distributed run: silhouettes as per-frame tasks
    sils = SilhouetteCache(tk, compute=kept)
    clock = _StageClock(sils)
    timings, cpu = clock.timings, clock.cpu  # cpu: this process's CPU time, comparable on a loaded machine
    levels = fit_levels(tk, cfg)
    rng = np.random.default_rng(cfg.seed)

    say(progress, f"take {tk.path}: {len(tk.cameras)} cameras, frames {a}:{b}, model {model.n_vertices} vertices, "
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
        say_warning(progress, warnings, w)
    left_out = cameras_all_foreground({f: sils(f) for f in checked})
    if left_out and len(tk.cameras) - len(left_out) >= 2:
        sils.exclude = set(left_out)
        say_warning(progress, warnings, f"camera(s) {', '.join(left_out)} left out of the fit and the refinement: their "
                                        f"masks are all foreground in every frame checked (black images, or a wrong "
                                        f"clean plate?)")
    else:
        left_out = []
    for cam, lost in tk.dropped().items():  # the fit uses the other cameras in those frames: say so
        lost = [f for f in lost if a <= f < b]
        if lost:
            shown = frames_text(lost, 8)
            say_warning(progress, warnings, f"camera {cam} has no image in {len(lost)} of the {b - a} frames "
                                            f"({shown}): the fit uses the other cameras there")
    with clock.stage("keypoints"):
        kp_frames = list(range(min([a, *listed_init]), b))
        source = open_keypoint_source(tk, keypoints, out, frames=kp_frames, progress=progress, runner=runner)
        say(progress, f"fitting to {source.description}")
        kps = None
        if source.source is not None:
            kps = gather_keypoints(tk, source.source, kp_frames, threshold_px=cfg.keypoint_threshold_px)
            sync = estimate_take_sync(kps, [tk.rig[c] for c in kps.camera_names])
            for w in keypoint_warnings(kps, sync=sync, sizes={c.name: tuple(c.size) for c in tk.rig}):
                say_warning(progress, warnings, w)
            write_take_keypoints3d(out / "keypoints3d.json", kps, out_frames)

    markers: np.ndarray | None = None  # virtual-marker offsets, set after the skeleton adaptation

    def energy(frame: int) -> SilhouetteEnergy:
        return frame_energy(tk, sils, frame, n_levels=levels.n_levels, keypoints=kps, config=cfg, markers=markers)

    if fit_done is not None:
        say(progress, f"resuming: the silhouette fit of {out} is complete; reading it back")
        shape, posed, fit_info = read_finished_fit(out, model, out_frames, fit_done)
        final_poses = np.array(fit_info.pop("poses"))
    else:
        with clock.stage("init"):
            # with keypoints the take's init frames count only where the keypoints show the init pose
            shown = None if kps is None else init_pose_frames(tk, kps, progress=progress, warnings=warnings)
            init_detected = None if shown is None else bool(shown)
            if shown is None or shown:  # the silhouette start (module docstring), the keypoints from tracking on
                if shown is None and not listed_init:
                    say_warning(progress, warnings, f"take.toml lists no init frames: frame {a} is taken to show the init "
                                              f"pose (standing, arms raised sideways); give 2D keypoints "
                                              f"(--keypoints DIR, or install the keypoints extra) to start from any pose")
                init_frames = init_frames_used(tk, a, cfg) if shown is None else spread_frames(shown, cfg.n_init_frames)
                init_energies = [frame_energy(tk, sils, i, n_levels=levels.n_levels, config=cfg) for i in init_frames]
                with _in_take(tk, f"init frame {init_frames[0]}"):
                    start: InitialPose | KeypointStart = initialize_actor(model, init_energies[0], levels=levels, cfg=cfg,
                                                                          keypoints=kps, frame=init_frames[0],
                                                                          progress=progress, warnings=warnings)
            else:
                with _in_take(tk, f"placing the actor from the keypoints of frames {a}:{b}"):
                    start = keypoint_start(model, kps, energy, candidates=out_frames, init_frames=[], levels=levels,
                                           cfg=cfg, rng=rng, progress=progress, warnings=warnings)
                init_frames = start.frames
                init_energies = [energy(i) for i in init_frames]
            start_frame = start.start_frame if isinstance(start, KeypointStart) else init_frames[0]
        with clock.stage("skeleton_adaptation"):
            sk = adapt_skeleton_stage(model, start, init_energies, levels=levels, cfg=cfg, rng=rng, progress=progress)
            if kps is not None and cfg.keypoint_markers:
                markers = keypoint_markers_stage(model, sk, init_frames, kps, progress=progress)
        with clock.stage("pose_tracking"):
            tracked = tracking_stage(model, sk.shape, energy, sk.poses[init_frames.index(start_frame)],
                                     start_frame=start_frame, frame_range=(a, b), levels=levels, cfg=cfg, rng=rng,
                                     progress=progress, keypoints=kps, markers=markers)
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
            "keypoint_marker_offsets_mm": None if markers is None else np.round(1000 * markers, 1).tolist(),
        }
        write_json(out / WORK_DIR / "fit.json", {"key": key, **fit_info})
    (out / "meshes").mkdir(exist_ok=True)
    if refine:
        with clock.stage("refine"):
            say(progress, "dynamic refinement (Sect. 7)")
            for f in out_frames:  # the silhouettes computed above, kept for the refinement tasks
                if kept is None or f not in kept.frames:
                    write_frame_silhouettes(out, f, *sils(f))
            refine_frames(tk, out, out_frames, runner=runner, seed=cfg.seed, resume=resume, exclude_cameras=left_out,
                          progress=progress)
    else:
        for f in out_frames:
            write_posed_ply(out / "meshes" / f"{f:06d}.ply", posed[f], model)

    with clock.stage("report"):
        rows, ious = report_rows(tk, posed, out_frames, out if overlays else None, silhouettes=sils)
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
        "cameras_left_out": list(left_out),
        "warnings": all_warnings,
        "config": dataclasses.asdict(cfg),
    }
    write_report(out / "report.json", report)
    if overlays:
        from .report import write_fit_report

        write_fit_report(out, report, cameras=tk.cameras, title=f"studiocap reconstruct: {tk.path.name}")
    finish_run(out, key, out_frames)
    mean_iou = {c: float(np.mean(v)) for c, v in ious.items() if v}
    say(progress, "mean IoU per camera: " + ", ".join(f"{c} {v:.3f}" for c, v in mean_iou.items()))
    say(progress, "timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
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
        say(progress, f"warning: {take.path / 'rig.toml'}: {problem.message}")
