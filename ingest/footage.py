"""Each camera's footage in a source folder: an image folder or a video, found, sized and read.

Part of the import of footage recorded elsewhere (:mod:`ingest.importer`, paper Sect. 4): the layout
is :func:`toolkit.fileio.camera_footage`'s (``<cam>/`` images matched by the number in their
names, or ``<cam>.mp4``); frames are read one by one, a frame that cannot be read yielded as None
with the problem said.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from toolkit.camera import Rig
from toolkit.checks import check_camera_name
from toolkit.fileio import IMAGE_EXTENSIONS, VideoReader, camera_footage, read_image, scan_image_folder

__all__ = ["FootageError", "Footage", "find_footage", "footage_sizes", "footage_frames", "sample_frames",
           "video_frames", "read_rgb", "image_files"]


class FootageError(ValueError):
    """Footage that cannot be imported: the message names the file or folder and the problem."""


def image_files(folder: Path) -> dict[int, Path]:
    return scan_image_folder(folder, error=FootageError)


class Footage(NamedTuple):
    cam: str
    kind: str  # 'images' or 'video'
    path: Path
    files: list[Path]  # images only, in increasing frame number
    n_frames: int
    numbers: dict[int, Path] = {}  # images only: frame number -> file


def footage_sizes(source_dir: str | os.PathLike, cameras: Sequence[str]) -> dict[str, tuple[int, int]]:
    """The image size ``(width, height)`` [px] of each camera's footage in ``source_dir``.

    The layout of :func:`find_footage` (``<cam>/`` images or ``<cam>.mp4`` videos); the
    first image of a folder, the video's own size.

    Raises
    ------
    FootageError
        A camera without footage or whose footage cannot be read, naming the file.
    """
    root = Path(os.fspath(source_dir))
    if not root.is_dir():
        raise FootageError(f"{root}: no such footage folder")
    out = {}
    for cam in cameras:
        check_camera_name(cam, name="camera name")
        found = camera_footage(root, cam, error=FootageError)
        if found is None:
            raise FootageError(f"{root}: no footage for camera {cam!r} (expected the folder {cam}/ or the video {cam}.mp4)")
        if found.kind == "images":
            first = next(iter(found.files.values()))
            img = read_rgb(first)
            if img is None:
                raise FootageError(f"{first}: unreadable image (not a valid image file)")
            out[cam] = (int(img.shape[1]), int(img.shape[0]))
        else:
            vr = VideoReader(found.path, reader="opencv", error=FootageError)
            out[cam] = (int(vr.size[0]), int(vr.size[1]))
    return out


def find_footage(source_dir: str | os.PathLike, rig: Rig) -> dict[str, Footage]:
    """Locate every rig camera's footage in ``source_dir``.

    Returns
    -------
    dict of str to footage
        Per camera: ``kind`` ('images' or 'video'), ``path``, ``files`` (in increasing
        frame number), ``n_frames``, ``numbers`` (frame number -> file).

    Raises
    ------
    FootageError
        If ``source_dir`` is missing or a camera has no footage (or an empty folder, or
        an unreadable video, or a video of another size than the rig's camera) or two
        sources of it (``<cam>/`` images and a video, or two videos:
        :func:`toolkit.fileio.camera_footage`), naming the folder or files.
    """
    root = Path(os.fspath(source_dir))
    if not root.is_dir():
        raise FootageError(f"{root}: no such footage folder")
    out = {}
    for cam in rig.names:
        try:
            check_camera_name(cam, name="rig camera name")
        except ValueError as exc:
            raise FootageError(str(exc)) from None
        folder = root / cam
        found = camera_footage(root, cam, error=FootageError)
        if found is None and folder.is_dir():
            raise FootageError(f"{folder}: no images (expected {', '.join(IMAGE_EXTENSIONS)}) for camera {cam!r}")
        if found is None:
            raise FootageError(
                f"{root}: no footage for the rig's camera {cam!r} (expected the folder {folder.name}/ "
                f"or the video {cam}.mp4)"
            )
        if found.kind == "images":
            numbers = found.files
            out[cam] = Footage(cam, "images", folder, list(numbers.values()), len(numbers), numbers)
            continue
        try:
            vr = VideoReader(found.path, reader="opencv", error=FootageError)
        except FootageError:
            raise FootageError(f"{found.path}: cannot open the video of camera {cam!r}") from None
        cam_size = tuple(rig[cam].size)
        if vr.size[0] > 0 and tuple(vr.size) != cam_size:
            raise FootageError(f"{found.path}: size {vr.size[0]}x{vr.size[1]} differs from the rig's size "
                               f"{cam_size[0]}x{cam_size[1]} of camera {cam!r} (a rig for another video "
                               "window, or a cropped or scaled video; 'studiocap rig convert RIG NEW.toml "
                               "--sizes-from FOOTAGE_DIR' takes the footage's sizes)")
        out[cam] = Footage(cam, "video", found.path, [], vr.frame_count)
    return out


def read_rgb(path: Path) -> np.ndarray | None:
    try:
        return read_image(path, error=FootageError)
    except FootageError:
        return None


def video_frames(path: Path, start: int, stop: int | None, step: int = 1) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(n, rgb)`` for decoded frames ``start <= n < stop`` (every ``step``-th) of a video.

    OpenCV, as the frame count of :func:`find_footage`: the two agree on what is a frame.
    Frames before ``start`` and between steps are grabbed (demuxed and decoded) but not
    converted; nothing after ``stop`` is read.
    """
    import cv2

    cap = cv2.VideoCapture(str(path))
    try:
        n = 0
        while stop is None or n < stop:
            if n < start or (n - start) % step:
                if not cap.grab():
                    return
            else:
                ok, bgr = cap.read()
                if not ok:
                    return
                yield n, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            n += 1
    finally:
        cap.release()


def footage_frames(f: Footage, problems: list[str], files: list[Path | None] | None = None,
            first: int = 0, start: int = 0, stop: int | None = None) -> Iterator[tuple[np.ndarray | None, str]]:
    """Yield ``(rgb or None, where)`` per frame of one camera's footage, source frames ``start..stop-1``.

    ``files`` are the camera's images on the common numbering (None for a gap, see
    :func:`toolkit.fileio.align_footage`), ``first`` the number of frame 0.
    """
    if f.kind == "images":
        every = f.files if files is None else files
        for i, p in enumerate(every[start:stop], start=start):
            if p is None:
                problems.append(f"{f.path}: camera {f.cam!r} has no frame {i} (no image numbered {first + i})")
                yield None, f"{f.path} frame {i}"
                continue
            img = read_rgb(p)
            if img is None:
                problems.append(f"{p}: unreadable image (not a valid image file)")
            yield img, str(p)
        return
    i = start
    for n, img in video_frames(f.path, start, stop):
        yield img, f"{f.path} frame {n}"
        i = n + 1
    end = f.n_frames if stop is None else min(stop, f.n_frames)
    for j in range(i, end):  # the container announced more frames than decode
        problems.append(f"{f.path}: frame {j} cannot be decoded")
        yield None, f"{f.path} frame {j}"


def sample_frames(f: Footage, files: list[Path | None] | None, start: int, stop: int | None,
                   count: int) -> list[np.ndarray]:
    """About ``count`` readable frames of one camera spread evenly over source frames ``start..stop-1``."""
    if f.kind == "images":
        every = [p for p in (f.files if files is None else files)[start:stop] if p is not None]
        idx = np.unique(np.linspace(0, len(every) - 1, min(count, len(every))).round().astype(int)) if every else []
        return [img for img in (read_rgb(every[i]) for i in idx) if img is not None]
    end = f.n_frames if stop is None else (min(stop, f.n_frames) if f.n_frames else stop)
    step = max(1, (end - start) // count) if end else 1
    return [img for _, img in video_frames(f.path, start, stop, step)]


