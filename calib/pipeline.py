"""Calibrate a rig from a folder of synchronized board footage, as ``studiocap calibrate`` does.

``IMAGES/<cam>/`` (images, the n-th file of every camera the same instant) or
``IMAGES/<cam>.mp4``: detection (threads across cameras), the geometric calibration
(:func:`calib.solve.calibrate_rig`), then the colour transforms into the reference
camera's colours (:mod:`calib.color`) from frames seen by several cameras.

Unsynchronized cameras: an ``IMAGES/timestamps.csv`` (caliscope's
``sync_index,cam_id,frame_time``, FORMATS.md) says which frame of each camera belongs to
which common instant; frames are then matched by it rather than by position.
:func:`calibrate_intrinsics_images` calibrates intrinsics alone from per-camera photos
that were not taken at the same instants (``studiocap calibrate --intrinsics-only``).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from collections.abc import Callable
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from toolkit.camera import Camera, Rig
from toolkit.fileio import PLATES_FOLDER, read_bytes, read_image, read_video_frame

from .boards import Board
from .color import ColorCalibration, estimate_color_transforms, sample_board_colors
from .detect import CameraDetections, Detection, detect_cameras, list_camera_sources
from .points import ClickedPoints, PointsPose, pose_from_points
from .solve import RigCalibration, calibrate_rig

__all__ = [
    "FolderCalibration",
    "IntrinsicsCalibration",
    "align_by_timestamps",
    "calibrate_images",
    "calibrate_intrinsics_images",
    "frame_loader",
    "read_timestamps",
]

TIMESTAMPS_FILE = "timestamps.csv"
#: The largest sync index a timestamps file may hold (a day at 10,000 frames per second).
MAX_SYNC_INDEX = 10**9


class FolderCalibration(NamedTuple):
    """The result of :func:`calibrate_images`.

    Attributes
    ----------
    rig : Rig
        The calibrated rig, colour transforms included (when estimated).
    calibration : RigCalibration or None
        ``None`` when every camera was posed from clicked points.
    color : ColorCalibration or None
    detections : list of CameraDetections
    timings_s : dict
        ``detect``, ``solve``, ``color`` [s].
    """

    rig: Rig
    calibration: RigCalibration | None
    color: ColorCalibration | None
    detections: list[CameraDetections]
    timings_s: dict[str, float]


def frame_loader(sources: dict[str, Any]) -> Callable[[str, int], np.ndarray]:
    """``load(camera_name, frame) -> (h, w, 3) uint8 RGB`` over :func:`list_camera_sources` output."""

    def load(name: str, frame: int) -> np.ndarray:
        src = sources[name]
        if isinstance(src, (list, tuple)):
            if src[frame] is None:
                raise ValueError(f"camera {name!r} has no image of frame {frame} (a gap in its numbering)")
            return read_image(src[frame])
        return read_video_frame(src, frame)

    return load


def _camera_id_matches(name: str, cam_id: str) -> bool:
    import re

    if name == cam_id:
        return True
    m = re.search(r"(\d+)$", name)
    return bool(m and cam_id.isdigit() and int(m.group(1)) == int(cam_id))


def read_timestamps(path: str | os.PathLike, names: list[str]) -> dict[str, np.ndarray]:
    """Common instant of each frame of each camera from a ``sync_index,cam_id,frame_time`` CSV.

    A camera ``cam_id`` matches the camera named so, or whose name ends in that number
    (``cam_0`` for id 0). The n-th frame of a camera is its n-th row in ``frame_time`` order.

    Returns
    -------
    dict name -> (k,) int64
        Sync index of each frame of the camera (cameras without rows are left out).

    Raises
    ------
    ValueError
        A missing column or a bad value (naming the file and the line).
    """
    import csv
    import io

    data = read_bytes(path, missing="no such timestamps file")  # a regular file only: a pipe never blocks
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not a timestamps CSV: not UTF-8 text (byte {exc.start})") from None
    rows: dict[str, list[tuple[float, int]]] = {}
    reader = csv.DictReader(io.StringIO(text, newline=""))
    try:
        fields = reader.fieldnames
        need = {"sync_index", "cam_id", "frame_time"}
        if fields is None or not need <= set(fields):
            raise ValueError(f"{path}: needs the columns sync_index,cam_id,frame_time, got {fields}")
        for i, row in enumerate(reader, start=2):
            cam, t, idx = row.get("cam_id"), row.get("frame_time"), row.get("sync_index")
            if cam is None or t is None or idx is None or not cam.strip():
                raise ValueError(f"{path}: line {i}: needs a sync_index, a cam_id and a frame_time")
            try:
                time_s, sync = float(t), int(idx)
            except ValueError as exc:
                raise ValueError(f"{path}: line {i}: bad value ({exc})") from None
            if not math.isfinite(time_s) or not 0 <= sync <= MAX_SYNC_INDEX:
                raise ValueError(f"{path}: line {i}: frame_time must be finite and sync_index a whole number in "
                                 f"[0, {MAX_SYNC_INDEX}], got {t!r} and {idx!r}")
            rows.setdefault(cam.strip(), []).append((time_s, sync))
    except csv.Error as exc:
        raise ValueError(f"{path}: not a timestamps CSV ({exc})") from None
    out: dict[str, np.ndarray] = {}
    for name in names:
        ids = [k for k in rows if _camera_id_matches(name, k)]
        if len(ids) == 1:
            out[name] = np.array([s for _, s in sorted(rows[ids[0]])], dtype=np.int64)
    return out


def align_by_timestamps(dets: list[CameraDetections], sync: dict[str, np.ndarray], path: Any = TIMESTAMPS_FILE) -> tuple[list[CameraDetections], dict[str, dict[int, int]]]:
    """Re-index each camera's detections by common instant (sync index minus the smallest).

    Returns the detections and, per camera, instant -> frame of its footage.
    """
    missing = [d.name for d in dets if d.name not in sync]
    if missing:
        raise ValueError(f"{path}: has no rows for camera(s) {', '.join(missing)}")
    for d in dets:
        if len(sync[d.name]) != len(d.frames):
            raise ValueError(f"{path}: {len(sync[d.name])} rows for camera {d.name}, its footage has {len(d.frames)} frames")
    base = min(int(v.min()) for v in sync.values() if len(v))
    out, back = [], {}
    for d in dets:
        idx = sync[d.name] - base
        if len(np.unique(idx)) != len(idx):
            raise ValueError(f"{path}: camera {d.name} has two frames at the same sync index")
        frames: list[Detection | None] = [None] * (int(idx.max()) + 1 if len(idx) else 0)
        for f, i in enumerate(idx):
            frames[int(i)] = d.frames[f]
        out.append(d._replace(frames=frames))
        back[d.name] = {int(i): f for f, i in enumerate(idx)}
    return out, back


def calibrate_images(
    images_dir: str | os.PathLike,
    board: Board,
    *,
    color: bool = True,
    max_color_frames: int = 24,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
    points: ClickedPoints | None = None,
    **solve_options: Any,
) -> FolderCalibration:
    """Detect, calibrate and colour-calibrate the footage in ``images_dir``.

    Parameters
    ----------
    images_dir : path
        ``<cam>/`` image folders or ``<cam>.mp4`` videos.
    board : Board
    color : bool
        Estimate the colour transforms (needs the board seen by several cameras at once).
    max_color_frames : int
        Frames (evenly spaced among those seen by two or more cameras) sampled for colour.
    workers : int or None
        Threads for detection, intrinsics and colour sampling.
    progress : callable(str), optional
    points : ClickedPoints, optional
        Clicked pixels of known world points (:mod:`calib.points`): the cameras it names
        that saw the board in fewer than ``min_views`` frames are left out of the board
        calibration and posed from the points with their intrinsics held (``known``
        must hold them); the points are in the rig's world frame. Colour transforms of
        such cameras stay the identity.
    **solve_options
        Passed to :func:`calib.solve.calibrate_rig` (``reference``, ``world``, ``known``,
        ``fix_k3``, ...).
    """
    say = progress or (lambda s: None)
    sources = list_camera_sources(images_dir)
    say(f"{len(sources)} cameras in {images_dir}: {', '.join(sources)}")
    others = [q for q in Path(images_dir).iterdir() if q.is_dir() and not q.name.startswith(".")]
    for empty in sorted(q.name for q in others if q.name not in sources and q.name != PLATES_FOLDER):
        say(f"warning: {Path(images_dir) / empty}: no images; not a camera of the calibrated rig")
    t0 = time.perf_counter()

    def det_progress(name: str, done: int, total: int) -> None:
        say(f"  searched the footage of camera {name} ({done}/{total} cameras)")

    dets = detect_cameras(sources, board, workers=workers, progress=det_progress)
    _say_counts(dets, say)
    back: dict[str, dict[int, int]] | None = None
    stamps = Path(images_dir) / TIMESTAMPS_FILE
    if stamps.is_file():
        dets, back = align_by_timestamps(dets, read_timestamps(stamps, list(sources)), stamps)
        say(f"frames matched by {stamps}: {max(len(d.frames) for d in dets)} common instants")
    posed: dict[str, PointsPose] = {}
    if points is not None:
        dets, posed = _pose_point_cameras(dets, points, solve_options.get("known") or {},
                                          solve_options.get("min_views", 3), say)
        if posed:
            solve_options = dict(solve_options, known={k: v for k, v in (solve_options.get("known") or {}).items()
                                                      if k not in posed})
    t1 = time.perf_counter()
    if not dets:  # every camera posed from the points (Pose2Sim's "scene" calibration)
        rig = Rig(cameras=tuple(posed[k].camera for k in sources), error_px=float(np.sqrt(np.mean(
            [p.rms_px**2 for p in posed.values()]))), metadata={"posed_from_points": ",".join(posed)})
        t2 = time.perf_counter()
        return FolderCalibration(rig=rig, calibration=None, color=None, detections=[],
                                 timings_s={"detect": t1 - t0, "solve": t2 - t1, "color": 0.0})
    cal = calibrate_rig(dets, board, workers=workers, progress=say, **solve_options)
    t2 = time.perf_counter()
    rig = cal.rig
    col = None
    if color and len(rig) > 1:
        seen = np.zeros(max(len(d.frames) for d in dets), dtype=int)
        for r in cal.intrinsics:
            seen[r.frames] += 1
        shared = np.flatnonzero(seen >= 2)
        shared = np.array([f for f in shared if int(f) in cal.board_poses], dtype=int)
        if len(shared) > max_color_frames:
            shared = shared[np.linspace(0, len(shared) - 1, max_color_frames).round().astype(int)]
        load_frame = frame_loader(sources)
        names = rig.names

        def load(name: str, f: int) -> np.ndarray:
            return load_frame(name, back[name][f] if back is not None else f)

        say(f"colour: sampling board patches in {len(shared)} frames")
        samples = sample_board_colors(rig, board, cal.board_poses, lambda c, f: load(names[c], f), frames=shared.tolist(),
                                      workers=workers or 2)
        ref = rig.names.index(rig.metadata.get("reference_camera", names[0]))
        col = estimate_color_transforms(samples.values, reference=ref)
        say(f"  mean colour difference between cameras: {col.before:.2f} -> {col.after:.2f} ({100 * col.reduction:.1f}% less)")
        unlinked = [n for n, ok in zip(names, col.linked) if not ok]
        if unlinked:
            say(f"  warning: no patch shared with the reference for {', '.join(unlinked)}: identity colour transform kept")
        cams: tuple[Camera, ...] = tuple(replace(c, color_transform=col.transforms[i]) for i, c in enumerate(rig))
        rig = replace(rig, cameras=cams)
    if posed:
        order = list(sources)
        by_name = {c.name: c for c in rig}
        by_name.update({k: v.camera for k, v in posed.items()})
        rig = replace(rig, cameras=tuple(by_name[k] for k in order if k in by_name),
                      metadata={**rig.metadata, "posed_from_points": ",".join(posed)})
    t3 = time.perf_counter()
    return FolderCalibration(rig=rig, calibration=cal, color=col, detections=dets,
                             timings_s={"detect": t1 - t0, "solve": t2 - t1, "color": t3 - t2})



def _say_counts(dets: list[CameraDetections], say: Callable[[str], None]) -> None:
    for d in dets:
        mirrored = sum(1 for f in d.frames if f is not None and f.mirrored)
        extra = f" ({mirrored} seen from behind, mirrored)" if mirrored else ""
        say(f"  {d.name}: board found in {d.n_detected} of {len(d.frames)} frames{extra}")


class IntrinsicsCalibration(NamedTuple):
    """The result of :func:`calibrate_intrinsics_images`.

    Attributes
    ----------
    rig : Rig
        One camera per folder with its intrinsics; poses are the identity (unknown).
    models : list of ModelChoice
        Per camera, what was estimated, held and why.
    detections : list of CameraDetections
    """

    rig: Rig
    models: list[Any]
    detections: list[CameraDetections]


def calibrate_intrinsics_images(
    images_dir: str | os.PathLike,
    board: Board,
    *,
    fix_k3: bool = False,
    zero_tangent: bool = False,
    fix_aspect: bool = False,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> IntrinsicsCalibration:
    """Intrinsics alone, per camera, from board photos not taken at the same instants.

    Each ``IMAGES/<cam>/`` folder (or video) is calibrated on its own: the views are
    checked and the camera model chosen by held-out error
    (:func:`calib.intrinsics_model.select_intrinsics`). The rig written from the result
    then serves ``calibrate --intrinsics`` for the extrinsics.

    Raises
    ------
    ValueError
        A camera whose views cannot determine its intrinsics (named, with why).
    """
    from .intrinsics_model import select_intrinsics

    say = progress or (lambda s: None)
    sources = list_camera_sources(images_dir)
    say(f"{len(sources)} cameras in {images_dir}: {', '.join(sources)} (intrinsics only)")
    dets = detect_cameras(sources, board, workers=workers)
    _say_counts(dets, say)
    cams, models = [], []
    for d in dets:
        try:
            ch = select_intrinsics(d.frames, board, d.image_size, fix_k3=fix_k3, zero_tangent=zero_tangent, fix_aspect=fix_aspect)
        except ValueError as exc:
            raise ValueError(f"camera {d.name}: {exc}") from None
        r = ch.intrinsics
        out_s = f" ({r.corners_left_out} outlier corners left out)" if r.corners_left_out else ""
        say(f"  {d.name}: {len(r.frames)} views, RMS {r.rms_px:.3f} px{out_s}, fx {r.K[0, 0]:.1f} fy {r.K[1, 1]:.1f}; estimated "
            f"{' '.join(ch.free)}; held: {', '.join(ch.held) or 'nothing'}; model '{ch.model}': {ch.reason}")
        for wmsg in ch.support.warnings:
            say(f"    warning: {d.name}: {wmsg}")
        cams.append(Camera(name=d.name, size=d.image_size, K=r.K, dist=r.dist, R=np.eye(3), t=np.zeros(3)))
        models.append(ch)
    rms = float(np.sqrt(np.mean([m.intrinsics.rms_px**2 for m in models])))
    rig = Rig(cameras=tuple(cams), error_px=rms, metadata={"intrinsics_only": "true"})
    return IntrinsicsCalibration(rig=rig, models=models, detections=dets)


def _pose_point_cameras(
    dets: list[CameraDetections], points: ClickedPoints, known: dict[str, Camera], min_views: int,
    say: Callable[[str], None],
) -> tuple[list[CameraDetections], dict[str, PointsPose]]:
    names = [d.name for d in dets]
    stray = sorted(set(points.cameras) - set(names))
    if stray:
        raise ValueError(f"the points file names camera(s) {stray} not in the footage (cameras: {names})")
    todo = [d.name for d in dets if d.name in points.cameras and d.n_detected < min_views]
    lacking = [nm for nm in todo if nm not in known]
    if lacking:
        raise ValueError(f"camera(s) {', '.join(lacking)} saw the board in fewer than {min_views} frames and are to be "
                         "posed from the points file: their intrinsics must be given (--intrinsics RIG)")
    posed = {}
    for nm in todo:
        pp = pose_from_points(known[nm], points.cameras[nm], points.points)
        say(f"  {nm}: posed from {pp.n_points} clicked points (intrinsics held), RMS {pp.rms_px:.2f} px")
        posed[nm] = pp
    return [d for d in dets if d.name not in posed], posed
