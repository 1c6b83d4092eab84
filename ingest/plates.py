"""Clean plates of the empty studio: read from ``background/``, or estimated from the take.

Part of the import of footage (:mod:`ingest.importer`): a camera's plate is a video (the median of
up to :data:`PLATE_FRAMES` frames), one image, or a folder of images (their median); two of them
for one camera are refused. Without plates, ``--background take`` estimates one per camera from
its footage (:func:`ingest.background_model.background_from_frames`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from toolkit.camera import Camera
from toolkit.fileio import IMAGE_EXTENSIONS, PLATES_FOLDER, VIDEO_EXTENSIONS, VideoReader

from .background import median_background
from .background_model import background_from_frames
from .footage import Footage, FootageError, image_files, read_rgb, sample_frames, video_frames

__all__ = ["PLATE_FRAMES", "camera_plate", "plate_sources", "require_plates", "plate_from_take", "check_plate_size"]

#: Frames of a clean-plate video (or of a take, for ``background='take'``) the median is taken over.
PLATE_FRAMES = 48


def plate_sources(d: Path, name: str) -> list[Path]:
    """Every clean plate of camera ``name`` in the plates folder ``d``: videos, single images
    (any case of :data:`VIDEO_EXTENSIONS`, :data:`IMAGE_EXTENSIONS`) and an image folder."""
    if not d.is_dir():
        return []
    suffixes = set(VIDEO_EXTENSIONS) | set(IMAGE_EXTENSIONS)
    found = sorted(p for p in d.iterdir() if p.stem == name and p.suffix.lower() in suffixes and p.is_file())
    return found + ([d / name] if (d / name).is_dir() else [])


def camera_plate(root: Path, cam: Camera) -> np.ndarray | None:
    """The clean plate of one camera from ``root/background/``: a video (the median of up to
    :data:`PLATE_FRAMES` of its frames), one image, or a folder of images (their median);
    None where there is none. Two of them for one camera are refused, naming both."""
    d = root / PLATES_FOLDER
    sources = plate_sources(d, cam.name)
    if len(sources) > 1:
        raise FootageError(f"{sources[0]} and {sources[1]}: clean plate of camera {cam.name!r} twice; keep one of them "
                           f"(move the other out of {d})")
    if not sources:
        return None
    p = sources[0]
    if p.is_dir():
        files = image_files(p)
        if not files:
            raise FootageError(f"{p}: no images of the empty studio for camera {cam.name!r}")
        imgs = []
        for f in files.values():
            img = read_rgb(f)
            if img is None:
                raise FootageError(f"{f}: unreadable image of the empty studio")
            check_plate_size(img, cam, f)
            imgs.append(img)
        return median_background(imgs)
    if p.suffix.lower() in VIDEO_EXTENSIONS:
        try:
            n = VideoReader(p, reader="opencv", error=FootageError).frame_count
        except FootageError:
            raise FootageError(f"{p}: cannot open the clean-plate video of camera {cam.name!r}") from None
        imgs = [img for _, img in video_frames(p, 0, None, max(1, n // PLATE_FRAMES))]
        if not imgs:
            raise FootageError(f"{p}: no frame of the clean-plate video of camera {cam.name!r} can be decoded")
        check_plate_size(imgs[0], cam, p)
        return median_background(imgs)
    img = read_rgb(p)
    if img is None:
        raise FootageError(f"{p}: unreadable clean plate of camera {cam.name!r}")
    check_plate_size(img, cam, p)
    return img


def check_plate_size(img: np.ndarray, cam: Camera, where: Any) -> None:
    h, w = img.shape[:2]
    if (w, h) != tuple(cam.size):
        raise FootageError(f"{where}: size {w}x{h} differs from the rig's size {cam.width}x{cam.height} of camera {cam.name!r}")


def require_plates(root: Path, plates: Mapping[str, np.ndarray | None]) -> None:
    missing = [c for c, p in plates.items() if p is None]
    if missing:
        raise FootageError(
            f"{root / 'background'}: no clean plate for camera(s) {missing} (expected background/<cam>.png, "
            "background/<cam>/ images or background/<cam>.mp4 of the empty studio); silhouettes need one, "
            "or a plate estimated from the take (--background take) or a person segmentation (--background segment)"
        )


def plate_from_take(cam: Camera, f: Footage, files: list[Path | None] | None, start: int, stop: int | None,
                     say: Callable[[str], None], warnings: list[str]) -> np.ndarray:
    """A clean plate of one camera estimated from its footage (``--background take``)."""
    samples = sample_frames(f, files, start, stop, PLATE_FRAMES)
    samples = [im for im in samples if tuple(im.shape[1::-1]) == tuple(cam.size)]
    if not samples:
        raise FootageError(f"{f.path}: no readable frame of camera {cam.name!r} to estimate its background from")
    est = background_from_frames(samples)
    note = est.report(cam.name)
    say(f"{cam.name}: background estimated from {est.samples} frames of the take")
    if note:
        warnings.append(note)
        say(f"warning: {note}")
    return est.plate


