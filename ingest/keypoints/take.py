"""Keypoints of a whole take: detect and write them, gather them as arrays.

:func:`detect_take` runs a detector over a take's images and writes the OpenPose-style
folder of FORMATS.md (``studiocap keypoints TAKE --out DIR``); :func:`keypoint_arrays`
collects any :class:`~ingest.keypoints.protocol.KeypointSource` into the ``(f, c, k, 2)``
and ``(f, c, k)`` arrays that :func:`toolkit.fit.triangulate.triangulate_keypoints`
takes frame by frame.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from toolkit.checks import check_progress
from toolkit.fileio import check_output_location

from .openpose import frame_path, write_names, write_openpose_frame
from .protocol import KeypointDetector, KeypointSource

__all__ = ["DetectSummary", "detect_take", "keypoint_arrays"]


class DetectSummary(NamedTuple):
    """What :func:`detect_take` did.

    Attributes
    ----------
    out : Path
        The keypoint folder.
    images : int
        Images processed.
    found : dict of str to int
        Images with a person, per camera.
    seconds_per_image : float
        Mean wall time of the detector per image (decoding excluded) [s].
    """

    out: Path
    images: int
    found: dict[str, int]
    seconds_per_image: float


def detect_take(take: Any, detector: KeypointDetector, out: str | os.PathLike, *, cameras: Sequence[str] | None = None,
                frames: Sequence[int] | None = None, progress: bool | Callable[[str], None] | None = None) -> DetectSummary:
    """Detect the keypoints of every image of a take and write ``out/<cam>/<frame>.json``.

    Cameras are processed one after the other, each camera's frames in order (a
    tracking detector with a ``reset()`` method is reset between cameras). A dropped
    frame gets no file; an image without a person gets a file with no people.

    Parameters
    ----------
    take : ingest.take.Take
    detector : KeypointDetector
    out : path
        The keypoint folder (created); ``out/names.json`` holds the detector's names.
    cameras : sequence of str, optional
        Default: all the take's cameras.
    frames : sequence of int, optional
        Default: all frames.
    progress : bool or callable, optional
        True prints a line per camera (and every 25 images) to stderr.

    Returns
    -------
    DetectSummary
    """
    if not isinstance(detector, KeypointDetector):
        raise TypeError(f"detector must be a KeypointDetector, got {type(detector).__name__}")
    say = check_progress(progress)
    cams = list(take.cameras) if cameras is None else [str(c) for c in cameras]
    unknown = [c for c in cams if c not in take.cameras]
    if unknown:
        raise ValueError(f"cameras {unknown} are not cameras of the take {list(take.cameras)}")
    if not cams:
        raise ValueError("no cameras to detect keypoints in")
    if len(set(cams)) != len(cams):
        raise ValueError(f"cameras must not repeat, got {cams}")
    frs = list(range(take.frames)) if frames is None else [int(f) for f in frames]
    if not frs or min(frs) < 0 or max(frs) >= take.frames:
        where = getattr(take, "path", "the take")
        raise ValueError(f"{where}: frames {frs[:3]}{'...' if len(frs) > 3 else ''} are not frames of the take "
                         f"(0:{take.frames})" if frs else "no frames to detect keypoints in")
    root = check_output_location(out, {"take": getattr(take, "path", None)})  # never into the take's folders
    root.mkdir(parents=True, exist_ok=True)
    write_names(root, detector.names)
    found: dict[str, int] = {}
    n = 0
    busy = 0.0
    for ci, cam in enumerate(cams):
        if ci and hasattr(detector, "reset"):
            detector.reset()
        found[cam] = 0
        for i, f in enumerate(frs):
            if not take.has_image(cam, f):
                continue
            img = take.image(cam, f)
            t0 = time.perf_counter()
            kp = detector.detect(img)
            busy += time.perf_counter() - t0
            seen = bool(np.any(kp.confidence > 0))
            write_openpose_frame(frame_path(root, cam, f), [kp] if seen else [])
            found[cam] += seen
            n += 1
            if (i + 1) % 25 == 0:
                say(f"{cam}: {i + 1}/{len(frs)} images")
        say(f"camera {cam} ({ci + 1}/{len(cams)}): a person in {found[cam]} of {len(frs)} images")
    return DetectSummary(out=root, images=n, found=found, seconds_per_image=busy / n if n else 0.0)


def keypoint_arrays(source: KeypointSource, cameras: Sequence[str], frames: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints of a source as arrays.

    Parameters
    ----------
    source : KeypointSource
    cameras : sequence of str, length c
        In the rig's order.
    frames : sequence of int, length f

    Returns
    -------
    uv : (f, c, k, 2) float64
        Pixels [px]; NaN where missing.
    confidence : (f, c, k) float64
        0 where missing.
    """
    if not isinstance(source, KeypointSource):
        raise TypeError(f"source must be a KeypointSource, got {type(source).__name__}")
    k = len(source.names)
    uv = np.full((len(frames), len(cameras), k, 2), np.nan)
    conf = np.zeros((len(frames), len(cameras), k))
    for i, f in enumerate(frames):
        for j, cam in enumerate(cameras):
            kp = source.keypoints(cam, int(f))
            if kp is None:
                continue
            if len(kp.uv) != k:
                raise ValueError(f"camera {cam!r} frame {f}: {len(kp.uv)} keypoints, the source names {k}")
            uv[i, j] = kp.uv
            conf[i, j] = kp.confidence
    return uv, conf
