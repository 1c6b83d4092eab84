"""Footage into a take: a folder per camera (or a video per camera) plus clean plates.

The import half of the paper's recording step (Sect. 4) for footage recorded
elsewhere: ``SOURCE_DIR`` holds, for every camera of the rig,

- ``<cam>/`` with one image per frame (PNG, JPEG, BMP or TIFF), matched across cameras
  by the number in the file name (``frame7.png`` is the frame numbered 7; the smallest
  number of any camera is the take's frame 0; a number a camera lacks is a gap, written
  as dropped and reported), or ``<cam>.mp4`` (also ``.avi``, ``.mov``, ``.mkv``,
  ``.webm``; the n-th decoded frame is frame n);
- ``background/<cam>.png`` (or ``.jpg``), a clean plate of the empty studio, or
  ``background/<cam>/`` with several images of it, whose per-pixel median is the plate.

:func:`import_footage` writes a take (``ingest.take.TakeWriter``): images, clean plates,
optionally the rig's colour transforms applied (then the take's rig carries none, its
images being in the reference colour space already) and silhouettes by background
subtraction (:func:`ingest.background.subtract_background`). Problems are named with the
file or folder: a rig camera without footage, or an unreadable plate, is an error; a
frame that cannot be read or has the wrong size is reported, written as dropped, and the
import carries on.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from toolkit.camera import Camera, Rig, read_rig
from toolkit.checks import check_camera_name, check_positive, check_progress
from toolkit.fileio import (
    IMAGE_EXTENSIONS,
    VIDEO_EXTENSIONS,
    VideoReader,
    align_footage,
    read_image,
    scan_image_folder,
)

from .background import median_background, subtract_background
from .take import TakeWriter

__all__ = ["ImportSummary", "FootageError", "find_footage", "import_footage", "IMAGE_EXTENSIONS", "VIDEO_EXTENSIONS"]



class FootageError(ValueError):
    """Footage that cannot be imported: the message names the file or folder and the problem."""


class ImportSummary(NamedTuple):
    """What :func:`import_footage` did.

    Attributes
    ----------
    take : pathlib.Path
        The take folder written.
    frames : int
        Frame indices in the take.
    cameras : list of str
    dropped : dict of str to list of int
        Per camera, frames written as dropped (unreadable, mis-sized, or missing at the end).
    problems : list of str
        One line per frame that could not be imported, naming the file and the problem.
    masks : int
        Silhouettes written.
    """

    take: Path
    frames: int
    cameras: list[str]
    dropped: dict[str, list[int]]
    problems: list[str]
    masks: int


def _image_files(folder: Path) -> dict[int, Path]:
    return scan_image_folder(folder, error=FootageError)


class _Footage(NamedTuple):
    cam: str
    kind: str  # 'images' or 'video'
    path: Path
    files: list[Path]  # images only, in increasing frame number
    n_frames: int
    numbers: dict[int, Path] = {}  # images only: frame number -> file


def find_footage(source_dir: str | os.PathLike, rig: Rig) -> dict[str, _Footage]:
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
        an unreadable video), naming the folder or file.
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
        videos = [root / f"{cam}{ext}" for ext in VIDEO_EXTENSIONS if (root / f"{cam}{ext}").is_file()]
        if folder.is_dir():
            numbers = _image_files(folder)
            if not numbers:
                raise FootageError(f"{folder}: no images (expected {', '.join(IMAGE_EXTENSIONS)}) for camera {cam!r}")
            out[cam] = _Footage(cam, "images", folder, list(numbers.values()), len(numbers), numbers)
        elif videos:
            try:
                n = VideoReader(videos[0], reader="opencv", error=FootageError).frame_count
            except FootageError:
                raise FootageError(f"{videos[0]}: cannot open the video of camera {cam!r}") from None
            out[cam] = _Footage(cam, "video", videos[0], [], n)
        else:
            raise FootageError(
                f"{root}: no footage for the rig's camera {cam!r} (expected the folder {folder.name}/ "
                f"or the video {cam}.mp4)"
            )
    return out


def _read_rgb(path: Path) -> np.ndarray | None:
    try:
        return read_image(path, error=FootageError)
    except FootageError:
        return None


def _frames(f: _Footage, problems: list[str], files: list[Path | None] | None = None,
            first: int = 0) -> Iterator[tuple[np.ndarray | None, str]]:
    """Yield ``(rgb or None, where)`` per frame of one camera's footage.

    ``files`` are the camera's images on the common numbering (None for a gap, see
    :func:`toolkit.fileio.align_footage`), ``first`` the number of frame 0.
    """
    if f.kind == "images":
        for i, p in enumerate(f.files if files is None else files):
            if p is None:
                problems.append(f"{f.path}: camera {f.cam!r} has no frame {i} (no image numbered {first + i})")
                yield None, f"{f.path} frame {i}"
                continue
            img = _read_rgb(p)
            if img is None:
                problems.append(f"{p}: unreadable image (not a valid image file)")
            yield img, str(p)
        return
    # OpenCV here, as the frame count of find_footage: the two agree on what is a frame
    i = 0
    for img, _ in VideoReader(f.path, reader="opencv", error=FootageError).frames():
        yield img, f"{f.path} frame {i}"
        i += 1
    for j in range(i, f.n_frames):  # the container announced more frames than decode
        problems.append(f"{f.path}: frame {j} cannot be decoded")
        yield None, f"{f.path} frame {j}"


def _plate(root: Path, cam: Camera) -> np.ndarray | None:
    d = root / "background"
    for ext in IMAGE_EXTENSIONS:
        p = d / f"{cam.name}{ext}"
        if p.is_file():
            img = _read_rgb(p)
            if img is None:
                raise FootageError(f"{p}: unreadable clean plate of camera {cam.name!r}")
            _check_size(img, cam, p)
            return img
    folder = d / cam.name
    if folder.is_dir():
        files = _image_files(folder)
        if not files:
            raise FootageError(f"{folder}: no images of the empty studio for camera {cam.name!r}")
        imgs = []
        for p in files.values():
            img = _read_rgb(p)
            if img is None:
                raise FootageError(f"{p}: unreadable image of the empty studio")
            _check_size(img, cam, p)
            imgs.append(img)
        return median_background(imgs)
    return None


def _check_size(img: np.ndarray, cam: Camera, where: Any) -> None:
    h, w = img.shape[:2]
    if (w, h) != tuple(cam.size):
        raise FootageError(f"{where}: size {w}x{h} differs from the rig's size {cam.width}x{cam.height} of camera {cam.name!r}")




def import_footage(
    source_dir: str | os.PathLike,
    rig: Rig | str | os.PathLike,
    out: str | os.PathLike,
    *,
    apply_color: bool = False,
    masks: bool = True,
    fps: float = 25.0,
    init_frames: Any = (),
    overwrite: bool = False,
    background_options: Mapping[str, Any] | None = None,
    progress: bool | Callable[[str], None] = False,
) -> ImportSummary:
    """Import multi-view footage into a take.

    Parameters
    ----------
    source_dir : path
        ``<cam>/`` image folders or ``<cam>.mp4`` videos per rig camera, and
        ``background/<cam>.png`` or ``background/<cam>/`` clean plates.
    rig : Rig or path of a ``rig.toml``
        The cameras; the take gets their names, sizes and geometry.
    out : path
        The take folder to write.
    apply_color : bool
        Map every image and plate through the camera's ``color_transform`` (the
        reference colour space of a colour-calibrated rig, Sect. 4); the take's rig then
        has no colour transforms. An error if the rig has none.
    masks : bool
        Extract silhouettes by background subtraction (needs every camera's plate).
    fps : float
        Frame rate of the footage [1/s] (written to ``take.toml``).
    init_frames : sequence of int
        Frames that show the initialization pose.
    overwrite : bool
        Replace an existing take at ``out``.
    background_options : mapping, optional
        Keyword options of :func:`ingest.background.subtract_background`.
    progress : bool or callable
        True prints progress lines to stderr; a callable receives them.

    Returns
    -------
    ImportSummary

    Raises
    ------
    FootageError
        Naming the folder or file: missing footage for a camera, missing or unreadable
        plates (with ``masks``), ``apply_color`` without colour transforms in the rig.
    """
    rig_obj = rig if isinstance(rig, Rig) else read_rig(rig)
    rate = check_positive(fps, name="fps")
    say = check_progress(progress)
    root = Path(os.fspath(source_dir))
    footage = find_footage(root, rig_obj)
    known = set(rig_obj.names) | {"background"}
    extra = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in known)
    if extra:
        say(f"ignoring folders that are not cameras of the rig: {extra}")
    if apply_color:
        lacking = [c.name for c in rig_obj if c.color_transform is None]
        if lacking:
            raise FootageError(f"apply_color: the rig has no color_transform for camera(s) {lacking}; "
                               "calibrate the rig's colours first or import without --apply-color")
    plates: dict[str, np.ndarray | None] = {c.name: _plate(root, c) for c in rig_obj}
    if masks:
        missing = [c for c, p in plates.items() if p is None]
        if missing:
            raise FootageError(
                f"{root / 'background'}: no clean plate for camera(s) {missing} (expected background/<cam>.png "
                "or background/<cam>/ images of the empty studio); silhouettes need one"
            )

    def colour(cam: Camera, img: np.ndarray) -> np.ndarray:
        return cam.apply_color_transform(img) if apply_color else img

    out_rig = Rig(tuple(replace(c, color_transform=None) for c in rig_obj), error_px=rig_obj.error_px,
                  metadata=dict(rig_obj.metadata)) if apply_color else rig_obj
    plates_ref = {c.name: (None if plates[c.name] is None else colour(c, plates[c.name])) for c in rig_obj}
    opts = dict(background_options or {})
    aligned = align_footage({c: f.numbers for c, f in footage.items() if f.kind == "images"})
    announced = max(len(aligned.frames[c]) if f.kind == "images" else f.n_frames for c, f in footage.items())
    problems: list[str] = []
    n_masks = 0
    got: dict[str, int] = {}
    say(f"importing {len(rig_obj)} cameras, {announced} frames from {root} into {out}")
    with TakeWriter(out, out_rig, fps=rate, init_frames=init_frames, overwrite=overwrite) as w:
        for c in rig_obj:
            if plates_ref[c.name] is not None:
                w.write_background(c.name, plates_ref[c.name])
        for c in rig_obj:
            f = footage[c.name]
            n_here = 0
            for i, (img, where) in enumerate(_frames(f, problems, aligned.frames.get(c.name), aligned.first)):
                n_here = i + 1
                if img is not None and tuple(img.shape[1::-1]) != tuple(c.size):
                    problems.append(f"{where}: size {img.shape[1]}x{img.shape[0]} differs from the rig's size "
                                    f"{c.width}x{c.height} of camera {c.name!r}")
                    img = None
                if img is None:
                    say(f"{problems[-1]}: frame {i} of camera {c.name!r} written as dropped")
                    w.mark_dropped(c.name, i)
                    continue
                w.write_image(c.name, i, colour(c, img))
                if masks:
                    # on the camera's own colours: a colour transform can clip, and
                    # subtraction compares a camera only with its own plate
                    w.write_mask(c.name, i, subtract_background(img, plates[c.name], **opts))
                    n_masks += 1
            got[c.name] = n_here
            say(f"{c.name}: {n_here} frames from {f.path}" + (f", {n_masks} masks so far" if masks else ""))
        # a video may hold more (or fewer) frames than its container announced: the take
        # spans the longest footage, shorter cameras get their missing frames as dropped
        n_frames = max(got.values())
        for c in rig_obj:
            for i in range(got[c.name], n_frames):
                problems.append(f"{footage[c.name].path}: camera {c.name!r} has no frame {i} "
                                f"(its footage has {got[c.name]} frames)")
                w.mark_dropped(c.name, i)
        w.close(frames=n_frames)
        dropped = w.dropped()
    say(f"done: {n_frames} frames, {sum(map(len, dropped.values()))} dropped, {n_masks} masks")
    return ImportSummary(take=Path(os.fspath(out)), frames=n_frames, cameras=rig_obj.names, dropped=dropped,
                         problems=problems, masks=n_masks)
