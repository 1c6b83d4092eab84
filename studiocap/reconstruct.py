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
from toolkit.checks import Progress, check_int
from toolkit.fileio import write_json
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.skeleton_scale import InitialPose, SkeletonFit, adapt_skeleton, initial_pose
from toolkit.fit.spatio_temporal import SpatioTemporalFit, spatio_temporal_fit
from toolkit.fit.tracking import PoseOptions, TrackResult, repose_frames, track_from
from toolkit.render import rasterize_silhouette

from .scaleout import WORK_DIR, refine_frames, write_frame_silhouettes
from .silhouettes import SilhouetteCache, frame_silhouettes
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
    seed : int
        Seed of the restarts' randomness.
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
    seed: int = 0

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
    """

    out: Path
    frames: list[int]
    poses: np.ndarray
    shape: BodyShape
    timings_s: dict[str, float]
    mean_iou: dict[str, float]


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
                 n_levels: int) -> SilhouetteEnergy:
    """The silhouette energy of one frame over the cameras that recorded it."""
    camera_names, masks = silhouettes(frame)
    if not camera_names:
        raise ValueError(f"{take.path}: frame {frame} has no image in any camera")
    by_name = {c.name: c for c in take.rig}
    return SilhouetteEnergy(masks, [by_name[n] for n in camera_names], levels=n_levels, coarsest_px=COARSEST_PX)


def init_frames_used(take: Take, start: int, cfg: FitConfig) -> list[int]:
    """The init frames the skeleton adaptation uses: ``cfg.n_init_frames`` spread over
    the take's init frames (``start`` if the take has none)."""
    init = [i for i in take.init_frames if 0 <= i < take.frames] or [start]
    n = max(1, min(cfg.n_init_frames, len(init)))
    return sorted({init[int(round(j))] for j in np.linspace(0, len(init) - 1, n)})


def initialize_actor(model: BodyModel, energy: SilhouetteEnergy, *, levels: FitLevels, cfg: FitConfig,
                     progress: Progress | None = None) -> InitialPose:
    """Position, height, facing and a first pose of the actor in an init frame."""
    ip = initial_pose(model, energy, level=levels.levels[0], method=cfg.method)
    _say(progress, f"init: actor at {np.round(ip.placement.position[:2], 3).tolist()} m, "
                   f"height {ip.placement.height_m:.2f} m, "
                   f"facing EF {ip.yaw_xor_px.tolist()} px -> yaw {math.degrees(ip.pose[5]):.0f} deg")
    return ip


def adapt_skeleton_stage(model: BodyModel, start: InitialPose, energies: Sequence[SilhouetteEnergy], *,
                         levels: FitLevels, cfg: FitConfig, rng: np.random.Generator,
                         progress: Progress | None = None) -> SkeletonFit:
    """Skeleton adaptation (Sect. 6.1) on the init frames' energies, from ``start``: the
    first round at the level above the finest, the others at the finest."""
    lv = levels.levels
    sk_levels = lv[-2:-1] + lv[-1:] * (cfg.skeleton_iterations - 1) if len(lv) >= 2 else lv
    return adapt_skeleton(model, start.shape, [start.pose] * len(energies), energies,
                          iterations=cfg.skeleton_iterations, levels=sk_levels, method=cfg.method,
                          max_evals=cfg.skeleton_evals, rng=rng, progress=progress)


def tracking_stage(model: BodyModel, shape: BodyShape, energy: EnergyOf, start_pose: np.ndarray, *,
                   start_frame: int, frame_range: tuple[int, int], levels: FitLevels, cfg: FitConfig,
                   rng: np.random.Generator, progress: Progress | None = None) -> TrackResult:
    """The first tracking pass over ``frame_range`` from ``start_frame`` (Sect. 6.2)."""
    lv = levels.levels
    track_levels = lv[:-1] if cfg.track_coarse_only and len(lv) > 1 else lv
    return track_from(model, shape, energy, start_pose, start_frame=start_frame, span=frame_range,
                      levels=track_levels, options=cfg.pose_options(cfg.track_sweeps), rng=rng, progress=progress)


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
        Where the per-frame refinement tasks run (:func:`studiocap.scaleout.open_runner`:
        a Dask cluster); default in this process. The results are the same either way.
    resume : bool
        Continue an interrupted run in ``out`` with the same take, frames and options:
        a finished silhouette fit (``.work/fit.json``) is read back instead of being
        fitted again, and frames already refined are kept. An interrupted run is
        refused without it. Without anything to resume, the run starts afresh.

    Returns
    -------
    ReconstructionResult
    """
    cfg = FitConfig() if config is None else config
    if not isinstance(cfg, FitConfig):
        raise TypeError(f"config must be a FitConfig, got {type(cfg).__name__}")
    tk = take if isinstance(take, Take) else Take.open(take)
    _check_world_frame(tk, progress)
    a, b = (None, None) if frame_range is None else frame_range
    a = 0 if a is None else check_int(a, name="frame_range start", minimum=0)
    b = tk.frames if b is None else min(check_int(b, name="frame_range stop", minimum=0), tk.frames)
    if a >= b:
        raise ValueError(f"frames {a}:{b} select no frame of the take ({tk.frames} frames)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model = BodyModel(resolution=cfg.resolution)  # a bad resolution is refused before anything is written
    key = _run_key(tk, cfg, a, b, refine)
    fit_done = _begin_run(out, key, resume=resume)
    sils = SilhouetteCache(tk)
    clock = _StageClock(sils)
    timings, cpu = clock.timings, clock.cpu  # cpu: this process's CPU time, comparable on a loaded machine
    levels = fit_levels(tk, cfg)
    rng = np.random.default_rng(cfg.seed)

    def energy(frame: int) -> SilhouetteEnergy:
        return frame_energy(tk, sils, frame, n_levels=levels.n_levels)

    _say(progress, f"take {tk.path}: {len(tk.cameras)} cameras, frames {a}:{b}, model {model.n_vertices} vertices, "
                   f"fitting levels {levels.levels}")
    out_frames = list(range(a, b))
    if fit_done is not None:
        _say(progress, f"resuming: the silhouette fit of {out} is complete; reading it back")
        shape, posed, fit_info = _read_fit(out, model, out_frames, fit_done)
        final_poses = np.array(fit_info.pop("poses"))
    else:
        with clock.stage("init"):
            init_frames = init_frames_used(tk, a, cfg)
            init_energies = [energy(i) for i in init_frames]
            start = initialize_actor(model, init_energies[0], levels=levels, cfg=cfg, progress=progress)
        with clock.stage("skeleton_adaptation"):
            sk = adapt_skeleton_stage(model, start, init_energies, levels=levels, cfg=cfg, rng=rng, progress=progress)
        with clock.stage("pose_tracking"):
            tracked = tracking_stage(model, sk.shape, energy, sk.poses[0], start_frame=init_frames[0],
                                     frame_range=(a, b), levels=levels, cfg=cfg, rng=rng, progress=progress)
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
            "skeleton_adaptation_ef_px": sk.xor_px.tolist(),
            "stc_ef_r_px": stc.xor_px.tolist(),
        }
        write_json(out / WORK_DIR / "fit.json", {"key": key, **fit_info})
    (out / "meshes").mkdir(exist_ok=True)
    if refine:
        with clock.stage("refine"):
            _say(progress, "dynamic refinement (Sect. 7)")
            for f in out_frames:  # the silhouettes computed above, kept for the refinement tasks
                write_frame_silhouettes(out, f, *sils(f))
            refine_frames(tk, out, out_frames, runner=runner, seed=cfg.seed, resume=resume, progress=progress)
    else:
        for f in out_frames:
            write_posed_ply(out / "meshes" / f"{f:06d}.ply", posed[f], model)

    with clock.stage("report"):
        rows, ious = _report_rows(tk, posed, out_frames, out if overlays else None, silhouettes=sils)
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
        "config": dataclasses.asdict(cfg),
    }
    write_report(out / "report.json", report)
    _finish_run(out, key, out_frames)
    mean_iou = {c: float(np.mean(v)) for c, v in ious.items() if v}
    _say(progress, "mean IoU per camera: " + ", ".join(f"{c} {v:.3f}" for c, v in mean_iou.items()))
    _say(progress, "timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
    return ReconstructionResult(out, out_frames, final_poses, shape, timings, mean_iou)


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


def _run_key(take: Take, cfg: FitConfig, a: int, b: int, refine: bool) -> str:
    """What makes two runs the same run: the take (its take.toml and rig), the frames,
    the options."""
    import hashlib

    h = hashlib.sha1()
    for name in ("take.toml", "rig.toml"):
        p = take.path / name
        h.update(p.read_bytes() if p.is_file() else b"")
    h.update(repr((str(take.path.resolve()), a, b, bool(refine), sorted(dataclasses.asdict(cfg).items()))).encode())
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
