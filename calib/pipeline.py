"""Calibrate a rig from a folder of synchronized board footage, as ``studiocap calibrate`` does.

``IMAGES/<cam>/`` (images, the n-th file of every camera the same instant) or
``IMAGES/<cam>.mp4``: detection (threads across cameras), the geometric calibration
(:func:`calib.solve.calibrate_rig`), then the colour transforms into the reference
camera's colours (:mod:`calib.colour`) from frames seen by several cameras.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.camera import Camera, Rig

from .boards import Board
from .colour import ColorCalibration, estimate_color_transforms, sample_board_colors
from .detect import CameraDetections, detect_cameras, list_camera_sources
from .solve import RigCalibration, calibrate_rig

__all__ = ["FolderCalibration", "calibrate_images", "frame_loader"]


class FolderCalibration(NamedTuple):
    """The result of :func:`calibrate_images`.

    Attributes
    ----------
    rig : Rig
        The calibrated rig, colour transforms included (when estimated).
    calibration : RigCalibration
    colour : ColorCalibration or None
    detections : list of CameraDetections
    timings_s : dict
        ``detect``, ``solve``, ``colour`` [s].
    """

    rig: Rig
    calibration: RigCalibration
    colour: ColorCalibration | None
    detections: list[CameraDetections]
    timings_s: dict[str, float]


def frame_loader(sources: dict[str, Any]) -> Callable[[str, int], np.ndarray]:
    """``load(camera_name, frame) -> (h, w, 3) uint8 RGB`` over :func:`list_camera_sources` output."""

    def load(name: str, frame: int) -> np.ndarray:
        src = sources[name]
        if isinstance(src, (list, tuple)):
            img = cv2.imread(str(src[frame]), cv2.IMREAD_COLOR)
            if img is None:
                raise ValueError(f"{src[frame]}: cannot read the image")
        else:
            cap = cv2.VideoCapture(str(src))
            try:
                cap.set(cv2.CAP_PROP_POS_FRAMES, frame)
                ok, img = cap.read()
            finally:
                cap.release()
            if not ok:
                raise ValueError(f"{src}: cannot read frame {frame}")
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    return load


def calibrate_images(
    images_dir: str | os.PathLike,
    board: Board,
    *,
    colour: bool = True,
    max_colour_frames: int = 24,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
    **solve_options: Any,
) -> FolderCalibration:
    """Detect, calibrate and colour-calibrate the footage in ``images_dir``.

    Parameters
    ----------
    images_dir : path
        ``<cam>/`` image folders or ``<cam>.mp4`` videos.
    board : Board
    colour : bool
        Estimate the colour transforms (needs the board seen by several cameras at once).
    max_colour_frames : int
        Frames (evenly spaced among those seen by two or more cameras) sampled for colour.
    workers : int or None
        Threads for detection, intrinsics and colour sampling.
    progress : callable(str), optional
    **solve_options
        Passed to :func:`calib.solve.calibrate_rig` (``reference``, ``world``, ``known``,
        ``fix_k3``, ...).
    """
    say = progress or (lambda s: None)
    sources = list_camera_sources(images_dir)
    say(f"{len(sources)} cameras in {images_dir}: {', '.join(sources)}")
    t0 = time.perf_counter()

    def det_progress(name: str, done: int, total: int) -> None:
        say(f"  detected the board in camera {name} ({done}/{total})")

    dets = detect_cameras(sources, board, workers=workers, progress=det_progress)
    t1 = time.perf_counter()
    cal = calibrate_rig(dets, board, workers=workers, progress=say, **solve_options)
    t2 = time.perf_counter()
    rig = cal.rig
    col = None
    if colour and len(rig) > 1:
        seen = np.zeros(max(len(d.frames) for d in dets), dtype=int)
        for r in cal.intrinsics:
            seen[r.frames] += 1
        shared = np.flatnonzero(seen >= 2)
        shared = np.array([f for f in shared if int(f) in cal.board_poses], dtype=int)
        if len(shared) > max_colour_frames:
            shared = shared[np.linspace(0, len(shared) - 1, max_colour_frames).round().astype(int)]
        load = frame_loader(sources)
        names = rig.names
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
    t3 = time.perf_counter()
    return FolderCalibration(rig=rig, calibration=cal, colour=col, detections=dets,
                             timings_s={"detect": t1 - t0, "solve": t2 - t1, "colour": t3 - t2})

