"""The whole rig calibration: detections -> intrinsics -> overlap -> spanning tree -> bundle adjustment -> world frame.

Deterministic: no random sampling anywhere (ties broken by index), the same
detections give the same rig, whatever the number of worker threads.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.checks import check_int

from .boards import Board
from .detect import CameraDetections, Detection, require_detections
from .bundle_adjustment import INTRINSIC_NAMES
from .extrinsics import (
    BundleResult,
    Observations,
    bundle_adjust,
    format_overlap,
    initial_poses,
    overlap_matrix,
    require_connected,
)
from .initial_poses import align_symmetric_numbering
from .intrinsics import Intrinsics, calibrate_intrinsics
from .intrinsics_model import ModelChoice, assess_views, select_intrinsics
from .world import WorldFrame, apply_world_frame, board_frame, floor_frame

__all__ = ["RigCalibration", "calibrate_rig"]


class RigCalibration(NamedTuple):
    """The result of :func:`calibrate_rig`.

    Attributes
    ----------
    rig : Rig
        The calibrated cameras in the world frame (+Z up, metres); ``error_px`` is the
        RMS reprojection error of the bundle adjustment.
    intrinsics : list of Intrinsics
        The single-camera calibrations that initialised the bundle adjustment.
    bundle : BundleResult
        The bundle adjustment, transforms in the world frame.
    overlap : (n, n) int64
        Shared board views per camera pair.
    world : WorldFrame
        How the world frame was set.
    board_poses : dict frame -> (4, 4) float64
        Board -> world.
    view_errors_px : list of dict frame -> float
        Per camera, the RMS reprojection error of each view after adjustment [px].
    observations : Observations
        The corners that went into the adjustment.
    models : list of ModelChoice or None
        Per camera, the camera model chosen from its views (what was estimated, held
        and why); ``None`` for locked intrinsics or a model given by flags.
    """

    rig: Rig
    intrinsics: list[Intrinsics]
    bundle: BundleResult
    overlap: np.ndarray
    world: WorldFrame
    board_poses: dict[int, np.ndarray]
    view_errors_px: list[dict[int, float]]
    observations: Observations
    models: list[ModelChoice | None] | None = None


def _T(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    import cv2

    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, float))[0]
    T[:3, 3] = tvec
    return T


def _priors(r: Intrinsics, free: Sequence[str], scale: float) -> dict[str, float] | None:
    """Standard deviations of a camera's free intrinsics from its own views (the bundle adjustment's prior)."""
    if r.std is None:
        return None
    sd = dict(zip(INTRINSIC_NAMES, r.std))
    if "fx" in free and "fy" not in free:
        sd["fx"] = max(sd["fx"], sd["fy"])  # one focal length: OpenCV reports its deviation on fy
    return {k: scale * float(sd[k]) for k in free if sd.get(k, 0.0) > 0}


def calibrate_rig(
    detections: Sequence[CameraDetections],
    board: Board,
    *,
    reference: int | str = 0,
    world: str | tuple[str, int] = "floor",
    known: dict[str, Camera] | None = None,
    fix_k3: bool = False,
    zero_tangent: bool = False,
    fix_aspect: bool = False,
    refine_intrinsics: bool = True,
    intrinsics_model: str = "auto",
    intrinsics_prior: float | None = 3.0,
    min_views: int = 3,
    max_views_intrinsics: int | None = 40,
    reject_views_factor: float | None = 3.0,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> RigCalibration:
    """Calibrate a rig from synchronized board detections.

    Parameters
    ----------
    detections : sequence of CameraDetections
        One per camera, in rig order; frame n of every camera is the same instant.
    board : Board
    reference : int or str, default 0
        The reference camera (index or name): +X of the default world frame points
        towards it, and it is the colour reference.
    world : 'floor' or ('board', frame)
        World frame definition, see :mod:`calib.world`.
    known : dict name -> Camera, optional
        Cameras whose intrinsics are known and locked (``K``, ``dist`` taken from them).
    fix_k3 : bool
        Hold ``k3`` at 0.
    zero_tangent : bool
        Hold ``p1 = p2 = 0``.
    fix_aspect : bool
        Square pixels: one focal length per camera.
    refine_intrinsics : bool
        Refine the (not locked) intrinsics in the bundle adjustment.
    intrinsics_model : {'auto', 'given'}
        ``'auto'`` (default): check each camera's views (a degenerate set is an error)
        and choose its camera model by held-out reprojection error
        (:func:`calib.intrinsics_model.select_intrinsics`, within what ``fix_k3``,
        ``zero_tangent`` and ``fix_aspect`` allow); the bundle adjustment then refines
        only that model's parameters, each kept near its single-camera value within
        three standard deviations. ``'given'``: OpenCV's full model less what the three
        flags hold, refined freely.
    intrinsics_prior : float or None
        With ``'auto'``: the prior's standard deviation in units of each parameter's
        single-camera standard deviation (default 3: the adjustment keeps each camera
        within three standard deviations of what its own views say; the views count
        in the adjustment too, so 1 would count them twice). Measured (issue 15): on
        caliscope's webcams 1, 3 and no prior give 1.57, 1.78 and 2.44 degrees of
        pairwise rotation error; on the simulated studio at 480 px a camera centre
        error of 10.3, 7.3 and 6.9 mm. ``None``: no prior (only the model's
        parameters are refined).
    min_views : int
        Fewest board views a camera needs.
    max_views_intrinsics : int or None
        Views per camera used by ``cv2.calibrateCamera`` (evenly spaced) for speed;
        all views still enter the bundle adjustment.
    reject_views_factor : float or None
        After a first adjustment, views whose RMS exceeds this factor times the median
        view RMS (and 0.5 px) are dropped and the rig adjusted again; ``None`` keeps all.
    workers : int or None
        Threads for the per-camera intrinsics (default ``min(2, os.cpu_count())``).
    progress : callable(str), optional
        Receives progress lines (the detection summary, the overlap matrix, ...).

    Returns
    -------
    RigCalibration

    Raises
    ------
    ValueError
        A camera with too few board views (the message lists the per-camera counts), a
        disconnected overlap graph (naming the cameras cut off), a bad option.
    """
    say = progress or (lambda s: None)
    dets = list(detections)
    if not dets:
        raise ValueError("detections must hold at least one camera")
    for d in dets:
        if not isinstance(d, CameraDetections):
            raise TypeError(f"detections must be CameraDetections, got {type(d).__name__}")
    names = [d.name for d in dets]
    n = len(dets)
    if isinstance(reference, str):
        if reference not in names:
            raise ValueError(f"reference must name a camera of {names}, got {reference!r}")
        ref = names.index(reference)
    else:
        ref = check_int(reference, name="reference", minimum=0, maximum=n - 1)
    if not (world == "floor" or (isinstance(world, tuple) and len(world) == 2 and world[0] == "board")):
        raise ValueError(f"world must be 'floor' or ('board', frame), got {world!r}")
    known = dict(known or {})
    unknown = sorted(set(known) - set(names))
    if unknown:
        raise ValueError(f"known names cameras not in the detections: {unknown} (cameras: {names})")
    check_int(min_views, name="min_views", minimum=1)
    for d in dets:
        kc = known.get(d.name)
        if kc is not None and tuple(kc.size) != tuple(d.image_size):
            raise ValueError(f"camera {d.name}: the known intrinsics are for {kc.width}x{kc.height} px images, its "
                             f"footage is {d.image_size[0]}x{d.image_size[1]} px (give the rig of this camera)")
    require_detections(dets, min_views=min_views, board=board)
    say("detections (frames with the board / frames): " + ", ".join(f"{d.name} {d.n_detected}/{len(d.frames)}" for d in dets))

    if intrinsics_model not in ("auto", "given"):
        raise ValueError(f"intrinsics_model must be 'auto' or 'given', got {intrinsics_model!r}")
    flags = dict(fix_k3=fix_k3, zero_tangent=zero_tangent, fix_aspect=fix_aspect)

    def intr(c: int) -> tuple[Intrinsics, ModelChoice | None]:
        d = dets[c]
        kc = known.get(d.name)
        if kc is not None:
            return calibrate_intrinsics(d.frames, board, d.image_size, K=kc.K, dist=kc.dist, lock=True), None
        if intrinsics_model == "given":
            return calibrate_intrinsics(d.frames, board, d.image_size, max_views=max_views_intrinsics, **flags), None
        sup = assess_views(d.frames, board, d.image_size, min_views=min_views)
        if sup.problems:
            raise ValueError(f"camera {d.name}: its board views cannot determine its intrinsics: {'; '.join(sup.problems)} "
                             "(give known intrinsics with --intrinsics, or record more views)")
        ch = select_intrinsics(d.frames, board, d.image_size, max_views=max_views_intrinsics, support=sup, **flags)
        return ch.intrinsics, ch

    n_workers = workers if workers is not None else min(2, os.cpu_count() or 1)
    with ThreadPoolExecutor(max(1, n_workers)) as ex:
        solved = list(ex.map(intr, range(n)))
    intrinsics = [r for r, _ in solved]
    models = [m for _, m in solved]
    for d, r, m in zip(dets, intrinsics, models):
        rej = f", {len(r.rejected)} outlier view(s) dropped" if len(r.rejected) else ""
        say(f"  {d.name}: intrinsics from {len(r.frames)} views, RMS {r.rms_px:.3f} px, fx {r.K[0, 0]:.1f}{rej}")
        if m is not None:
            s_ = m.support
            say(f"    views: {s_.n_distinct} distinct poses, tilt up to {s_.max_tilt_deg:.0f} deg, corners over "
                f"{100 * s_.coverage:.0f} % of the image; estimated {' '.join(m.free)}; held: "
                f"{', '.join(m.held) or 'nothing'}; model '{m.model}': {m.reason}")
            for wmsg in s_.warnings:
                say(f"    warning: {d.name}: {wmsg}")
        elif d.name in known:
            say(f"    intrinsics held as given ({d.name} in the known rig)")
    per_cam: list[dict[int, Detection]] = []
    in_cam: list[dict[int, np.ndarray]] = []
    for d, r in zip(dets, intrinsics):
        per_cam.append({int(f): d.frames[f] for f in r.frames})  # type: ignore[misc]
        in_cam.append({int(f): _T(rv, tv) for f, rv, tv in zip(r.frames, r.rvecs, r.tvecs)})
    n_frames = max(len(d.frames) for d in dets)
    overlap = overlap_matrix([r.frames for r in intrinsics], n_frames=n_frames)
    say("overlap matrix (board views shared by each pair of cameras):\n" + format_overlap(overlap, names))
    require_connected(overlap, names, reference=ref)
    if board.symmetric and n > 1:
        ch = align_symmetric_numbering(in_cam, per_cam, board, [r.K for r in intrinsics], [r.dist for r in intrinsics],
                                       overlap, reference=ref)
        in_cam, per_cam = ch.board_in_camera, ch.per_camera
        if ch.reversed:
            say("symmetric board: corner numbering reversed in " + ", ".join(names[c] for c in ch.reversed)
                + " (the shared views agree only that way)")
        if ch.ambiguous:
            pairs = ", ".join(f"{names[a]}-{names[b]}" for a, b in ch.ambiguous)
            msg = (f"a chessboard of {board.squares_x} x {board.squares_y} squares looks the same turned by 180 "
                   f"degrees, and the views shared by {pairs} do not tell which end each camera numbers first "
                   "(the board did not move between them): their relative pose may be a half turn wrong; move "
                   "the board through views both cameras see, use a board with an even number of squares along "
                   "one side, or ChArUco")
            warnings.warn(msg, stacklevel=2)
            say(f"warning: {msg}")
    cams0, boards0 = initial_poses(in_cam, per_cam, board, [r.K for r in intrinsics], [r.dist for r in intrinsics], overlap, reference=ref)
    obs = Observations.from_detections(per_cam, board)
    refine = [refine_intrinsics and names[c] not in known for c in range(n)]
    say(f"bundle adjustment: {n} cameras, {len(boards0)} board poses, {len(obs.camera)} corners")
    ba_opts: dict = dict(reference=ref, refine_intrinsics=refine, fix_k3=fix_k3, zero_tangent=zero_tangent, fix_aspect=fix_aspect)
    if intrinsics_model == "auto":
        free = [list(m.free) if (m is not None and refine[c]) else [] for c, m in enumerate(models)]
        ba_opts["free_intrinsics"] = free
        if intrinsics_prior is not None:
            ba_opts["priors"] = [_priors(r, f, intrinsics_prior) for r, f in zip(intrinsics, free)]
    ba = bundle_adjust(obs, cams0, [r.K for r in intrinsics], [r.dist for r in intrinsics], boards0, **ba_opts)
    if reject_views_factor is not None:
        # Drop views far worse than the rest (a mis-detection, a grazing view) and adjust again.
        d2 = np.sum(ba.residuals**2, axis=1)
        key = obs.camera * (n_frames + 1) + obs.frame
        uniq, inv = np.unique(key, return_inverse=True)
        with np.errstate(invalid="ignore"):
            view_rms = np.sqrt(np.bincount(inv, weights=np.nan_to_num(d2)) / np.bincount(inv))
        limit = max(reject_views_factor * float(np.median(view_rms)), 0.5)
        bad = view_rms > limit
        # Never leave a camera with fewer than min_views views: keep all of such a camera's views.
        cam_of_view = uniq // (n_frames + 1)
        for c in range(n):
            mine = cam_of_view == c
            if bad[mine].any() and (~bad[mine]).sum() < min_views:
                bad[mine] = False
                say(f"  warning: camera {names[c]}: {int(mine.sum())} view(s), rejecting the poor ones would leave "
                    f"fewer than {min_views}: all kept (camera RMS {float(np.sqrt(np.mean(view_rms[mine] ** 2))):.2f} px)")
        if bad.any():
            keep = ~bad[inv]
            obs = Observations(obs.camera[keep], obs.frame[keep], obs.points[keep], obs.uv[keep])
            say(f"  {int(bad.sum())} view(s) with RMS above {limit:.2f} px dropped; adjusting again")
            ba = bundle_adjust(obs, ba.cameras, list(ba.Ks), list(ba.dists), ba.boards, **ba_opts)
    lost = [names[c] for c in range(n) if not np.isfinite(ba.camera_rms_px[c])]
    if lost:
        raise ValueError(f"camera(s) {', '.join(lost)} kept no board view in the adjustment: no pose can be given "
                         "(check their detections, or leave them out)")
    if world == "floor":
        wf = floor_frame(ba.cameras, ba.boards, board, reference=ref)
    else:
        wf = board_frame(ba.boards, int(world[1]))
    cams, boards = apply_world_frame(wf, ba.cameras, ba.boards)
    ba = ba._replace(cameras=cams, boards=boards)
    say(f"  RMS {ba.rms_px:.3f} px; per camera: " + ", ".join(f"{nm} {e:.3f}" for nm, e in zip(names, ba.camera_rms_px)))
    moved = [f"{names[c]} {intrinsics[c].K[0, 0]:.1f} -> {ba.Ks[c][0, 0]:.1f}" for c in range(n)
             if refine[c] and abs(ba.Ks[c][0, 0] / intrinsics[c].K[0, 0] - 1) > 0.001]
    if moved:  # the per-camera lines above gave each camera's own estimate
        say("  focal lengths after the adjustment (fx, px; the rig holds these): " + ", ".join(moved))
    say(f"world frame: {wf.description}")
    cameras = tuple(
        Camera(name=names[c], size=dets[c].image_size, K=ba.Ks[c], dist=ba.dists[c], R=cams[c][:3, :3], t=cams[c][:3, 3])
        for c in range(n)
    )
    rig = Rig(cameras=cameras, error_px=ba.rms_px, metadata={"world_frame": wf.description, "reference_camera": names[ref]})
    d2 = np.sum(ba.residuals**2, axis=1)
    view_err: list[dict[int, float]] = [dict() for _ in range(n)]
    ok = np.isfinite(d2)
    for c in range(n):
        sel = ok & (obs.camera == c)
        for f in np.unique(obs.frame[sel]):
            view_err[c][int(f)] = float(np.sqrt(d2[sel & (obs.frame == f)].mean()))
    return RigCalibration(rig=rig, intrinsics=intrinsics, bundle=ba, overlap=overlap, world=wf, board_poses=boards,
                          view_errors_px=view_err, observations=obs, models=models)

