"""The reconstruction pipeline over a take (Sect. 6, then Sect. 7 unless disabled).

``reconstruct_take(take, out)`` runs, on a take folder (FORMATS.md):

1. silhouettes: the take's ``masks/``, or background subtraction against its clean
   plates (:func:`ingest.background.subtract_background`) where masks are absent;
2. initialization: visual hull of an init frame, position, height and facing
   (:func:`toolkit.fit.skeleton_scale.initial_pose`);
3. skeleton adaptation on the init frames (Sect. 6.1);
4. pose tracking over the frames, each from a constant-velocity prediction;
5. spatio-temporal FFD on K automatically chosen key frames, alternating with a
   bone-scale refit and their re-posing (Sect. 6.2), then every frame re-posed with
   the final shape;
6. dynamic refinement (Sect. 7, :func:`toolkit.refine.refine.refine_sequence`) unless
   ``refine=False``; then ``meshes/`` holds the silhouette-fit (STC) meshes unchanged;
7. the output folder: ``body.json``, ``poses.json``, ``meshes_stc/``, ``meshes/``,
   ``report.json`` (per-frame XOR pixels and IoU per camera at the cameras' full
   resolution, timings per stage), and with ``overlays=True`` pictures
   ``overlays/<cam>/<frame>.png`` (:mod:`studiocap.overlays`).

Tracking runs from the first init frame through the requested range (frames before
the range are tracked but not written), because a pose can only be found from a
neighbour's: the init pose is the only one located without a prediction.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
from collections import OrderedDict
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
    save_body_json,
    save_poses_json,
    write_posed_ply,
)
from toolkit.checks import check_array, check_int
from toolkit.fit.energy import SilhouetteEnergy
from toolkit.fit.pose import fit_pose, predict_pose, track_poses, turn_heading
from toolkit.fit.skeleton_scale import adapt_skeleton, initial_pose
from toolkit.fit.stc import spatio_temporal_fit
from toolkit.render import rasterize_silhouette
from toolkit.silhouette import pyramid_size, silhouette_iou, silhouette_xor

__all__ = ["POSES_FORMAT", "REPORT_FORMAT", "FitConfig", "ReconstructionResult", "frame_silhouettes", "reconstruct_take"]

REPORT_FORMAT = "studiocap-report/1"


@dataclass(frozen=True)
class FitConfig:
    """Settings of the silhouette fit (defaults balance accuracy and time on 2 cores).

    The figures quoted below are from ``bench/bench_fit.py`` on simulated sessions (24
    frames, 8 cameras, the project's 2-core VM): "IoU" is the lowest over the cameras
    of each camera's silhouette IoU, mean over frames, at full resolution; "seed" is
    the session's (``studiocap simulate --seed``, each a different actor). Where not
    said otherwise, the other settings are the defaults, except that the comparisons
    of the other options ran with ``final_sweeps`` 2, before it became 3. With all
    defaults: 0.9754 (seed 0, 512 px), 0.9732 (seed 0, 1004 px), 0.9701 (seed 1,
    512 px), 0.9716 (seed 1, 1004 px), 0.9706 (seed 2, 1004 px).

    Attributes
    ----------
    resolution : int
        Body model resolution (:class:`toolkit.body.model.BodyModel`). 32 (3688
        vertices): at 24 the template's faceting alone cost about 1 % of silhouette IoU
        on the simulated studio at 512 px; finer resolutions cost time in every
        rasterization.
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
        final_sweeps 3 against 2: IoU 0.9701 against 0.9686 (seed 1, 512 px) and
        0.9706 against 0.9697 (seed 2, 1004 px), at 1.5 against 1.1 s per frame (CPU
        time). Before the twist prior (seed 0, 512 px): 0.9660 against 0.9650.
    init_frames : int
        How many of the take's init frames the skeleton adaptation uses (spread over
        them; they all show the same pose).
    skeleton_iterations : int
        Rounds of (bone scales, poses) in Sect. 6.1: the first at the level above the
        finest fitting level, the others at the finest.
    skeleton_evals : int
        Evaluation budget per bone-scale block in those rounds. 4 rounds of 200, the
        first at the level above the finest, against the former 3 rounds of 60 at the
        three coarsest levels: IoU 0.9714 against 0.9638 (seed 1, 1004 px), 0.9746
        against 0.9738 (seed 0, 512 px), at 2.1-2.3 s against 1.7-1.8 s per round.
    skeleton_starts, skeleton_keep : int
        Starts of the skeleton adaptation (the uniform scales of the initialization and
        random ones around them), and how many go on past its first round
        (:func:`toolkit.fit.skeleton_scale.adapt_skeleton`). 8 starts always found
        a lower EF on the init frames, but the init pose (straight limbs) does not
        show where a knee or an elbow lies, and the lower EF did not carry over to the
        take: IoU 0.9697 against 0.9746 with one start (seed 0, 512 px), 0.9679 against
        0.9686 (seed 1, 512 px), 0.9700 against 0.9697 (seed 2, 1004 px). One start is
        the default.
    k : int
        Key frames of the spatio-temporal FFD (the paper's 5).
    stc_iterations : int
        Rounds of (FFD fit, bone-scale refit on the key frames, re-posing). With 8
        skeleton starts (seed 1, 512 px): IoU 0.9683 with 3 rounds against 0.9679 with
        2, at 77 s against 57 s; ``k`` 8 gave 0.9657 at 112 s.
    method : str
        Optimizer for every stage ('bobyqa', 'sbplx', 'neldermead' or 'lbfgs').
    pose_evals : int
        Evaluation budget per pose block.
    ffd_evals : int
        Evaluation budget per segment of the FFD fit.
    heading_ratio : float
        A frame of the final pass whose EF exceeds this times the median EF of the
        (2 to 5) frames fitted before it is refitted from heading hypotheses: the root
        turned by each of ``heading_deltas`` [rad] over held hips
        (:func:`toolkit.fit.pose.turn_heading`), one sweep at the finest level with the
        pelvis twist; the lowest EF is kept. ``inf`` (the default) disables it.
        Measured before the twist prior and the pyramid fix (seed 0, 512 px,
        final_sweeps 2): off, IoU per camera min 0.9650 / mean
        0.9714 at 1.63 s per frame; ratio 1.08 with deltas +-0.12 rad, 0.9657 /
        0.9722 at 2.79 s; ratio 1.15 with +-0.05 rad, 0.9657 / 0.9721 at 2.01 s;
        ratio 1.1, no deltas, 2 restarts, 0.9666 / 0.9728 at 3.06 s. Joint error
        (7.9-8.1 mm) and surface distance (2.3-2.4 mm) about unchanged. The
        heading hypotheses gained no more than a third sweep did (below); with
        final_sweeps 3 plus ratio 1.1, 2 restarts: 0.9673 / 0.9732, 7.7 mm, 2.29 mm,
        at 3.25 s per frame.
    twist_weight : float
        Weight of the limb-twist prior in every pose fit
        (:func:`toolkit.fit.pose.twist_penalty`, [1 / rad**2]); 0 fits EF alone.
        Seed 0, 512 px, before the pyramid fix: IoU 0.9620 with 0, 0.9691 with 0.2,
        0.9734 with 1, 0.9704 with 3; joint error 7.9, 7.0, 6.4, 7.4 mm.
    pelvis_twist : bool
        In the tracking and final pose fits, refit the root after its block with the
        joints of ``pelvis_hold`` held in world orientation
        (:func:`toolkit.fit.pose.fit_pose`). Off: with 8 skeleton starts it gave IoU
        0.9685 against 0.9679 (seed 1, 512 px) and 0.9671 against 0.9700 (seed 2,
        1004 px), at 0.3 s more per frame.
    pelvis_hold : tuple of str
    heading_restarts : int
        Restarts per block (:func:`toolkit.fit.pose.fit_pose_block`) in those refits.
    seed : int
        Seed of the restarts' randomness.
    """

    resolution: int = 32
    fit_px: int = 512
    coarse_levels: int = 2
    track_coarse_only: bool = True
    track_sweeps: int = 1
    final_sweeps: int = 3
    init_frames: int = 2
    skeleton_iterations: int = 4
    skeleton_evals: int = 200
    skeleton_starts: int = 1
    skeleton_keep: int = 2
    k: int = 5
    stc_iterations: int = 2
    method: str = "bobyqa"
    pose_evals: int = 80
    ffd_evals: int = 150
    heading_ratio: float = math.inf
    heading_deltas: tuple[float, ...] = (-0.12, 0.12)
    heading_restarts: int = 0
    twist_weight: float = 1.0
    pelvis_twist: bool = False
    pelvis_hold: tuple[str, ...] = ("hip_l", "hip_r", "spine")
    seed: int = 0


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
        Per camera, mean over the frames written.
    """

    out: Path
    frames: list[int]
    poses: np.ndarray
    shape: BodyShape
    timings_s: dict[str, float]
    mean_iou: dict[str, float]


def frame_silhouettes(take: Take, frame: int) -> tuple[list[str], list[np.ndarray]]:
    """Silhouettes of every camera that recorded ``frame``.

    The take's mask where there is one, else background subtraction against the
    camera's clean plate.

    Returns
    -------
    cameras : list of str
        Cameras with an image (or a mask) at ``frame``; dropped ones are left out.
    masks : list of (h, w) bool

    Raises
    ------
    ValueError
        If a camera has neither a mask nor a clean plate for the frame.
    """
    from ingest.background import subtract_background

    names, masks = [], []
    for cam in take.cameras:
        m = take.mask(cam, frame)
        if m is None:
            if not take.has_image(cam, frame):
                continue
            bg = take.background(cam)
            if bg is None:
                raise ValueError(
                    f"{take.path}: camera {cam!r} frame {frame} has no mask and the take has no "
                    f"background/{cam}.png to subtract"
                )
            m = subtract_background(take.image(cam, frame), bg)
        names.append(cam)
        masks.append(m)
    return names, masks


class _SilhouetteCache:
    """``cache(frame)``: :func:`frame_silhouettes` of the take, computed once per frame.

    Every stage asks for the same frames again (tracking, the key frames, the final
    pass, the report, the refinement), and background subtraction costs about 0.13 s
    per camera at 1004 x 1004 px. The masks are kept bit-packed (8 cameras at
    1004 x 1004 px: 1 MB per frame), the least recently used dropped beyond
    ``max_bytes`` (a longer take then computes some frames again, as without the
    cache). ``seconds`` and ``cpu_seconds`` add up the time spent computing them.
    """

    def __init__(self, take: Take, *, max_bytes: int = 1 << 30) -> None:
        self._take = take
        self._packed: OrderedDict[int, tuple[list[str], list[tuple[np.ndarray, tuple[int, int]]]]] = OrderedDict()
        self._bytes = 0
        self._max_bytes = max_bytes
        self.seconds = 0.0
        self.cpu_seconds = 0.0

    def __call__(self, frame: int) -> tuple[list[str], list[np.ndarray]]:
        if frame in self._packed:
            self._packed.move_to_end(frame)
        else:
            t0, c0 = time.perf_counter(), time.process_time()
            names, masks = frame_silhouettes(self._take, frame)
            entry = (names, [(np.packbits(m, axis=None), m.shape) for m in masks])
            self._packed[frame] = entry
            self._bytes += sum(b.nbytes for b, _ in entry[1])
            while self._bytes > self._max_bytes and len(self._packed) > 1:
                _, (_, old) = self._packed.popitem(last=False)
                self._bytes -= sum(b.nbytes for b, _ in old)
            self.seconds += time.perf_counter() - t0
            self.cpu_seconds += time.process_time() - c0
        names, packed = self._packed[frame]
        return list(names), [np.unpackbits(b, count=h * w).reshape(h, w).view(bool) for b, (h, w) in packed]


class _StageClock:
    """Wall-clock and CPU time per pipeline stage, the silhouette extraction apart.

    ``with clock.stage(name):`` adds the block's time to ``timings[name]`` and
    ``cpu[name]``, less what the block spent in the silhouette cache, which goes to
    ``'silhouettes'``: so ``pose_final`` is pose estimation only.
    """

    def __init__(self, cache: _SilhouetteCache) -> None:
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


#: Pyramid levels are not made smaller than this [px] (SilhouetteEnergy's coarsest_px).
COARSEST_PX = 32


def _levels_for(take: Take, cfg: FitConfig) -> tuple[int, int]:
    """(number of pyramid levels, finest fitting level) for the take's cameras.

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
    return n, fine


def _say(progress: Callable[[str], None] | None, msg: str) -> None:
    if progress is not None:
        progress(msg)


def _default_progress(msg: str) -> None:
    print(f"[reconstruct] {msg}", file=sys.stderr, flush=True)


def reconstruct_take(
    take: str | os.PathLike | Take,
    out: str | os.PathLike,
    *,
    frames: tuple[int | None, int | None] | None = None,
    refine: bool = True,
    overlays: bool = False,
    config: FitConfig | None = None,
    progress: Callable[[str], None] | None = _default_progress,
) -> ReconstructionResult:
    """Reconstruct shape and motion of the actor of a take; write the output folder.

    Parameters
    ----------
    take : path or Take
        The take folder (FORMATS.md).
    out : path
        Output folder (created; existing files of the same names are replaced).
    frames : (start, stop) or None
        Half-open range of frames to write (either end None = open); default all.
    refine : bool
        Run the dynamic refinement of Sect. 7 (``meshes/``); False writes the
        silhouette-fit meshes to ``meshes/`` as well.
    overlays : bool
        Write ``overlays/<cam>/<frame>.png``: fitted silhouette over the image, XOR
        pixels coloured.
    config : FitConfig, optional
    progress : callable ``str -> None`` or None
        Receives one line per step (default: stderr).

    Returns
    -------
    ReconstructionResult
    """
    cfg = FitConfig() if config is None else config
    if not isinstance(cfg, FitConfig):
        raise TypeError(f"config must be a FitConfig, got {type(cfg).__name__}")
    if not cfg.heading_ratio > 0:  # also rejects NaN; inf disables the heading retry
        raise ValueError(f"config.heading_ratio must be > 0, got {cfg.heading_ratio!r}")
    for d in cfg.heading_deltas:
        check_array(d, name="config.heading_deltas", shape=())
    tk = take if isinstance(take, Take) else Take.open(take)
    a, b = (None, None) if frames is None else frames
    a = 0 if a is None else check_int(a, name="frames start", minimum=0)
    b = tk.frames if b is None else min(check_int(b, name="frames stop", minimum=0), tk.frames)
    if a >= b:
        raise ValueError(f"frames {a}:{b} select no frame of the take ({tk.frames} frames)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sils = _SilhouetteCache(tk)
    clock = _StageClock(sils)
    timings, cpu = clock.timings, clock.cpu  # cpu: this process's CPU time, comparable on a loaded machine
    n_levels, fine = _levels_for(tk, cfg)
    levels = list(range(n_levels - 1, fine - 1, -1))
    cam_by_name = {c.name: c for c in tk.rig}
    rng = np.random.default_rng(cfg.seed)

    def energy(frame: int) -> SilhouetteEnergy:
        names, masks = sils(frame)
        if not names:
            raise ValueError(f"{tk.path}: frame {frame} has no image in any camera")
        return SilhouetteEnergy(masks, [cam_by_name[n] for n in names], levels=n_levels, coarsest_px=COARSEST_PX)

    model = BodyModel(resolution=cfg.resolution)
    _say(progress, f"take {tk.path}: {len(tk.cameras)} cameras, frames {a}:{b}, model {model.n_vertices} vertices, "
                   f"fitting levels {levels}")

    # 1-2. initialization and skeleton adaptation on the init frames.
    with clock.stage("init"):
        init = [i for i in tk.init_frames if 0 <= i < tk.frames] or [a]
        pick = sorted({init[int(round(j))] for j in np.linspace(0, len(init) - 1, max(1, min(cfg.init_frames, len(init))))})
        E_init = [energy(i) for i in pick]
        ip = initial_pose(model, E_init[0], level=levels[0], method=cfg.method)
    _say(progress, f"init: actor at {np.round(ip.placement.position[:2], 3).tolist()} m, height {ip.placement.height_m:.2f} m, "
                   f"facing EF {ip.yaw_xor_px.tolist()} px -> yaw {math.degrees(ip.pose[5]):.0f} deg")
    with clock.stage("skeleton_adaptation"):
        sk_levels = levels[-2:-1] + levels[-1:] * (cfg.skeleton_iterations - 1) if len(levels) >= 2 else levels
        sk = adapt_skeleton(model, ip.shape, [ip.pose] * len(pick), E_init, iterations=cfg.skeleton_iterations,
                            levels=sk_levels, method=cfg.method, max_evals=cfg.skeleton_evals,
                            n_starts=cfg.skeleton_starts, keep=cfg.skeleton_keep,
                            rng=rng, progress=lambda it, x: _say(progress, f"skeleton adaptation iteration {it + 1}: EF {x:.0f} px"))
    shape = sk.shape
    start_pose = sk.poses[0]
    i0 = pick[0]

    # 3. tracking: forward from the first init frame to b - 1, backward to a.
    with clock.stage("pose_tracking"):
        track_levels = levels[:-1] if cfg.track_coarse_only and len(levels) > 1 else levels
        fwd = list(range(i0, b))
        bwd = list(range(i0 - 1, a - 1, -1))
        poses: dict[int, np.ndarray] = {}
        retried: list[int] = []

        def tracked(order: list[int], start: np.ndarray) -> None:
            if not order:
                return
            r = track_poses(model, shape, lambda j: energy(order[j]), start, n_frames=len(order), levels=track_levels,
                            method=cfg.method, max_evals=cfg.pose_evals, sweeps=cfg.track_sweeps,
                            twist_weight=cfg.twist_weight, pelvis_twist=cfg.pelvis_twist, pelvis_hold=cfg.pelvis_hold,
                        rng=rng,
                            progress=lambda j, fit: _say(progress, f"pose frame {order[j]}: EF {fit.xor_px} px"))
            for f, p, again in zip(order, r.poses, r.retried):
                poses[f] = p
                if again:
                    retried.append(f)

        tracked(fwd, start_pose)
        tracked(bwd, poses.get(i0, start_pose))

    # 4. spatio-temporal FFD on K key frames of the written range (init frames included
    # if tracked), alternating with re-posing; then every frame re-posed.
    with clock.stage("stc"):
        cand = sorted(poses)
        P = np.array([poses[f] for f in cand])
        stc = spatio_temporal_fit(model, shape, P, lambda j: energy(cand[j]), k=cfg.k, iterations=cfg.stc_iterations,
                                  level=fine, pose_levels=[fine], method=cfg.method, max_evals=cfg.ffd_evals,
                                  twist_weight=cfg.twist_weight,
                                  progress=lambda it, x: _say(progress, f"spatio-temporal FFD iteration {it + 1}: EF_R {x:.0f} px"))
        shape = stc.shape
        key_frames = [cand[int(j)] for j in stc.key_frames]
    _say(progress, f"key frames {key_frames}")
    with clock.stage("pose_final"):
        out_frames = list(range(a, b))
        final: dict[int, np.ndarray] = {}
        final_ef: dict[int, int] = {}
        heading_retried: list[int] = []
        final_levels = levels[-2:] if cfg.track_coarse_only else [fine]
        for f in out_frames:
            e = energy(f)
            # Two starts: the first pass's pose (fitted with the shape before the FFD) and
            # the constant-velocity prediction from the final poses before; the one with the
            # lower EF at the coarser level goes on.
            starts = [poses[f]]
            prev = [final[g] for g in (f - 2, f - 1) if g in final]
            if prev:
                starts.append(predict_pose(prev))
            lv0 = final_levels[0]
            ef = [e.xor(model.evaluate(shape, p).V, model.faces, level=lv0).total for p in starts]
            p = starts[int(np.argmin(ef))]
            if len(final_levels) > 1:  # one sweep at the coarser level, the full count at the finest
                r = fit_pose(model, shape, p, e, levels=final_levels[:-1], method=cfg.method, max_evals=cfg.pose_evals,
                             sweeps=1, twist_weight=cfg.twist_weight, pelvis_twist=cfg.pelvis_twist,
                         pelvis_hold=cfg.pelvis_hold, rng=rng)
                p = r.pose
            r = fit_pose(model, shape, p, e, levels=final_levels[-1:], method=cfg.method, max_evals=cfg.pose_evals,
                         sweeps=cfg.final_sweeps, twist_weight=cfg.twist_weight, pelvis_twist=cfg.pelvis_twist,
                     pelvis_hold=cfg.pelvis_hold, rng=rng)
            best, note = r, ""
            before = [final_ef[g] for g in sorted(final_ef)[-5:]]
            if len(before) >= 2 and r.xor_px > cfg.heading_ratio * float(np.median(before)):
                for d in (0.0, *cfg.heading_deltas):
                    h = fit_pose(model, shape, turn_heading(r.pose, d), e, levels=final_levels[-1:], method=cfg.method,
                                 max_evals=cfg.pose_evals, sweeps=1, pelvis_twist=True, twist_weight=cfg.twist_weight,
                                 n_restarts=cfg.heading_restarts, rng=rng)
                    if h.xor_px < best.xor_px:
                        best = h
                heading_retried.append(f)
                note = f" (heading retry from {r.xor_px} px)"
            final[f] = best.pose
            final_ef[f] = best.xor_px
            _say(progress, f"final pose frame {f}: EF {best.xor_px} px{note}")

    # 5-6. meshes, refinement, report.
    with clock.stage("write"):
        (out / "meshes_stc").mkdir(exist_ok=True)
        (out / "meshes").mkdir(exist_ok=True)
        save_body_json(out / "body.json", model, shape)
        posed = {f: model.evaluate(shape, final[f]) for f in out_frames}
        for f in out_frames:
            write_posed_ply(out / "meshes_stc" / f"{f:06d}.ply", posed[f], model)
        save_poses_json(out / "poses.json", np.array([final[f] for f in out_frames]),
                        np.array([posed[f].joints for f in out_frames]), frames=out_frames)
    if refine:
        with clock.stage("refine"):
            _say(progress, "dynamic refinement (Sect. 7)")
            _run_refinement(tk, model, posed, out, out_frames, seed=cfg.seed, silhouettes=sils)
    else:
        for f in out_frames:
            write_posed_ply(out / "meshes" / f"{f:06d}.ply", posed[f], model)

    with clock.stage("report"):
        rows, ious = _report_rows(tk, model, posed, out_frames, out if overlays else None, silhouettes=sils)
    report = {
        "format": REPORT_FORMAT,
        "frames": rows,
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
        "timings_cpu_s": {k: round(v, 3) for k, v in cpu.items()},
        "refined": bool(refine),
        "meshes_note": None if refine else "run with --no-refine: meshes/ holds the silhouette-fit (STC) meshes",
        "init_frames_used": pick,
        "key_frames": key_frames,
        "tracking_retried_frames": sorted(retried),
        "heading_retried_frames": heading_retried,
        "skeleton_adaptation_ef_px": sk.xor_px.tolist(),
        "stc_ef_r_px": stc.xor_px.tolist(),
        "config": cfg.__dict__,
    }
    _write_json(out / "report.json", report)
    mean_iou = {c: float(np.mean(v)) for c, v in ious.items() if v}
    _say(progress, "mean IoU per camera: " + ", ".join(f"{c} {v:.3f}" for c, v in mean_iou.items()))
    _say(progress, "timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
    return ReconstructionResult(out, out_frames, np.array([final[f] for f in out_frames]), shape, timings, mean_iou)


def _write_json(path: Path, doc: Any) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(doc, fh)
    os.replace(tmp, path)


def _report_rows(tk: Take, model: BodyModel, posed: dict[int, Any], frames: list[int],
                 overlay_dir: Path | None, *, silhouettes: Callable[[int], tuple[list[str], list[np.ndarray]]]
                 ) -> tuple[list[dict[str, Any]], dict[str, list[float]]]:
    """Per frame, XOR pixels and IoU per camera at full resolution (and the overlays)."""
    from .overlays import silhouette_overlay, write_overlay

    rows = []
    ious: dict[str, list[float]] = {c: [] for c in tk.cameras}
    cams = {c.name: c for c in tk.rig}
    for f in frames:
        names, masks = silhouettes(f)
        xr, io = {}, {}
        for n, m in zip(names, masks):
            sil = rasterize_silhouette(posed[f].V, posed[f].F, cams[n])
            xr[n] = int(silhouette_xor(sil, m))
            io[n] = float(silhouette_iou(sil, m))
            ious[n].append(io[n])
            if overlay_dir is not None:
                img = tk.image(n, f) if tk.has_image(n, f) else None
                write_overlay(overlay_dir / "overlays" / n / f"{f:06d}.png", silhouette_overlay(img, sil, m))
        rows.append({"frame": f, "silhouette_xor_px": xr, "silhouette_iou": io})
    return rows, ious


class _FrameViews(Sequence):
    """``views[t]``: the colour-corrected images (or masks) of every camera at frame
    ``frames[t]``, read from the take when asked for, so a whole take never sits in memory."""

    def __init__(self, take: Take, cameras: list, frames: list[int], *,
                 masks: Callable[[int], tuple[list[str], list[np.ndarray]]] | None) -> None:
        self._take, self._cams, self._frames, self._masks = take, cameras, frames, masks

    def __len__(self) -> int:
        return len(self._frames)

    def __getitem__(self, t: int) -> list[np.ndarray]:  # type: ignore[override]
        f = self._frames[t]
        if self._masks is not None:
            names, ms = self._masks(f)
            by = dict(zip(names, ms))
            return [by[c.name] for c in self._cams]
        return [c.apply_color_transform(self._take.image(c.name, f)) for c in self._cams]


def _run_refinement(tk: Take, model: BodyModel, posed: dict[int, Any], out: Path, frames: list[int], *,
                    seed: int = 0, silhouettes: Callable[[int], tuple[list[str], list[np.ndarray]]]) -> None:
    """Hand the STC meshes to the Sect. 7 refinement (``refine_sequence``: per frame, then
    the temporal filter) and write its meshes to ``meshes/``.

    Images and masks are read frame by frame as the refinement asks for them. Cameras
    that dropped any frame of the range are left out (the refinement needs one camera
    set for all frames).
    """
    from toolkit.mesh import write_mesh
    from toolkit.refine.refine import refine_sequence

    dropped = tk.dropped()
    cams = [c for c in tk.rig if not any(frames[0] <= f <= frames[-1] for f in dropped[c.name])]
    if not cams:
        raise ValueError(f"{tk.path}: no camera recorded every frame of {frames[0]}:{frames[-1] + 1}; cannot refine")
    res = refine_sequence(np.array([posed[f].V for f in frames]), model.faces,
                          _FrameViews(tk, cams, frames, masks=None), cams, _FrameViews(tk, cams, frames, masks=silhouettes),
                          vertex_segment=model.vertex_segment, rng=np.random.default_rng(seed))
    for j, f in enumerate(frames):
        write_mesh(out / "meshes" / f"{f:06d}.ply", res.V[j], model.faces, labels=model.vertex_segment,
                   label_name="segment")


