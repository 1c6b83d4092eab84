"""Footage folders: cameras in natural order, frames by the number in their names.

Part of :mod:`toolkit.fileio`; import from there.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np


#: Image files a footage folder may hold (lower case; matched case-insensitively).
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: Video files a footage folder may hold.
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm")


def natural_key(name: str) -> tuple[Any, ...]:
    """Sort key of natural order: digit runs compare as numbers (``c2`` before ``c10``)."""
    return tuple((0, int(t), "") if t.isdigit() else (1, 0, t.lower()) for t in re.split(r"(\d+)", name) if t)


_DIGITS = re.compile(r"(\d+)")


def frame_number(file_name: str) -> int | None:
    """The frame number of an image file: the last run of digits in its stem, or None.

    ``000042.png`` -> 42, ``frame_7.jpg`` -> 7, ``cam2_0013.tif`` -> 13, ``plate.png``
    -> None.
    """
    runs = _DIGITS.findall(os.path.splitext(os.path.basename(file_name))[0])
    return int(runs[-1]) if runs else None


class CameraFootage(NamedTuple):
    """One camera's footage in a footage folder.

    Attributes
    ----------
    name : str
        The camera's name (the folder's name, or the video's stem).
    kind : {'images', 'video'}
    path : pathlib.Path
        The image folder or the video file.
    files : dict of int to pathlib.Path
        Images only: frame number -> file, in increasing number (empty for a video).
    """

    name: str
    kind: str
    path: Path
    files: dict[int, Path]


class AlignedFootage(NamedTuple):
    """Image footage of several cameras on one frame numbering (:func:`align_footage`).

    Attributes
    ----------
    first : int
        The smallest frame number over all cameras: frame index 0.
    frames : dict of str to list
        Per camera, index ``i`` -> the file numbered ``first + i``, or None (a gap);
        every list spans the common range ``first .. last``.
    gaps : dict of str to list of int
        Per camera, the frame indices without a file (empty lists where none).
    """

    first: int
    frames: dict[str, list[Path | None]]
    gaps: dict[str, list[int]]


def _visible(p: Path) -> bool:
    return not p.name.startswith(".")


def scan_image_folder(folder: str | os.PathLike, *, error: type[ValueError] = ValueError) -> dict[int, Path]:
    """The image files of ``folder`` by frame number (:func:`frame_number`), in increasing number.

    Hidden files are ignored. Raises ``error`` naming the folder and the files when an
    image has no number or two images share one (``7.png`` and ``007.png``), and naming
    the entry when an image name is not a regular file (a named pipe, a device, a
    broken link): it is never opened.
    """
    d = Path(os.fspath(folder))
    got: dict[int, Path] = {}
    for p in d.iterdir():
        if not (_visible(p) and p.suffix.lower() in IMAGE_EXTENSIONS) or p.is_dir():
            continue
        if not p.is_file():  # a named pipe, socket or device (or a link to one, or a broken link)
            raise error(f"{p}: not a regular file (a pipe, socket, device or broken link is not read as an image)")
        n = frame_number(p.name)
        if n is None:
            raise error(f"{p}: an image without a frame number in its name (expected e.g. 000000.png)")
        if n in got:
            a, b = sorted((got[n].name, p.name))
            raise error(f"{d}: two images of frame {n} ({a} and {b})")
        got[n] = p
    out = {n: got[n] for n in sorted(got)}
    _check_numbering(list(out), lambda n: out[n], where=d, error=error)
    return out


#: Largest span of frame numbers per image, beyond a slack (:func:`_check_numbering`): the
#: numbering of a camera's images may have gaps (dropped frames), but not of this size.
MAX_SPAN_PER_IMAGE = 4
_SPAN_SLACK = 100
#: Most frames a numbering may span at all (a take of ten million frames is not footage).
MAX_SPAN_FRAMES = 10_000_000


def _check_numbering(numbers: list[int], file_of: Any, *, where: Any, error: type[ValueError]) -> None:
    """Refuse a numbering with one gap far wider than the others (sorted ``numbers``):
    one stray file (``IMG_20241225_081500.png`` among ``000000.png``...) would otherwise
    make a take of tens of thousands of empty frames, or exhaust memory. An even sparse
    numbering (every 100th frame kept) is fine, up to :data:`MAX_SPAN_FRAMES`."""
    if len(numbers) < 2:
        return
    span = numbers[-1] - numbers[0] + 1
    gaps = np.diff(np.asarray(numbers, dtype=object))
    k = int(np.argmax(gaps))
    odd = file_of(numbers[0] if k == 0 and len(numbers) > 2 else numbers[k + 1])  # the file beyond the wide gap
    wide = span > MAX_SPAN_PER_IMAGE * len(numbers) + _SPAN_SLACK and gaps[k] > 100 * np.median(gaps) + 100
    if wide or span > MAX_SPAN_FRAMES:
        raise error(f"{where}: {len(numbers)} images numbered {numbers[0]}..{numbers[-1]} span {span} frames; "
                    f"{Path(str(odd)).name} lies far from the others (a stray file? the frame number is the last "
                    "run of digits in the name)")


#: The folder of clean plates in a footage folder (``background/<cam>.png``, ``<cam>/`` or
#: ``<cam>.mp4``): not a camera.
PLATES_FOLDER = "background"


def scan_footage(root: str | os.PathLike, *, error: type[ValueError] = ValueError,
                 what: str = "footage") -> dict[str, CameraFootage]:
    """The cameras of a footage folder: ``<cam>/`` folders of images and ``<cam>.<video>`` files.

    Parameters
    ----------
    root : path
    error : ValueError subclass
    what : str
        What the folder holds, for the messages (``"calibration images"``).

    Returns
    -------
    dict of str to CameraFootage
        In natural order of the camera names (``c2`` before ``c10``). Folders without
        images are left out, as are hidden entries and ``background/`` (the clean plates
        of the footage layout, :data:`PLATES_FOLDER`, never a camera).

    Raises
    ------
    error
        If ``root`` is not a folder, if a camera has two sources of footage (a folder of
        images and a video, or two videos: :func:`camera_footage`), or as
        :func:`scan_image_folder`.
    """
    r = Path(os.fspath(root))
    if not r.is_dir():
        raise error(f"{r}: no such folder of {what}")
    folders: dict[str, Path] = {}
    videos: dict[str, list[Path]] = {}
    for p in r.iterdir():
        if not _visible(p) or p.name == PLATES_FOLDER:
            continue
        if p.is_dir():
            folders[p.name] = p
        elif p.suffix.lower() in VIDEO_EXTENSIONS and p.is_file():
            videos.setdefault(p.stem, []).append(p)
    found = (_one_source(r, n, folders.get(n), videos.get(n, []), error=error) for n in folders.keys() | videos.keys())
    out = {f.name: f for f in found if f is not None}
    return {k: out[k] for k in sorted(out, key=natural_key)}


def camera_footage(root: str | os.PathLike, name: str, *,
                   error: type[ValueError] = ValueError) -> CameraFootage | None:
    """The footage of the camera ``name`` in the footage folder ``root``, as :func:`scan_footage`
    finds it: the folder ``root/<name>/`` of images or the video ``root/<name>.<ext>``
    (:data:`VIDEO_EXTENSIONS`, any case); None where there is neither (a folder without
    images is none).

    Raises
    ------
    error
        If the camera has two sources of footage, a folder with images and a video or two
        videos (``c0/`` and ``c0.mp4``, ``c0.mp4`` and ``c0.avi``), naming both: which one
        is the camera's is not for studiocap to guess. Or as :func:`scan_image_folder`.
    """
    r = Path(os.fspath(root))
    folder = r / name
    videos = [p for p in r.iterdir()
              if p.stem == name and p.suffix.lower() in VIDEO_EXTENSIONS and _visible(p) and p.is_file()]
    return _one_source(r, name, folder if folder.is_dir() else None, videos, error=error)


def _one_source(root: Path, name: str, folder: Path | None, videos: list[Path], *,
                error: type[ValueError]) -> CameraFootage | None:
    files = scan_image_folder(folder, error=error) if folder is not None else {}
    sources = ([folder] if files else []) + sorted(videos)
    if len(sources) > 1:
        kinds = "an image folder and a video" if files else "two videos"
        raise error(f"{sources[0]} and {sources[1]}: footage of camera {name!r} twice ({kinds}); keep one of them "
                    f"(move the other out of {root})")
    if folder is not None and files:
        return CameraFootage(name, "images", folder, files)
    return CameraFootage(name, "video", videos[0], {}) if videos else None


def align_footage(cameras: Mapping[str, CameraFootage] | Mapping[str, Mapping[int, Path]], *,
                  error: type[ValueError] = ValueError, where: Any = None) -> AlignedFootage:
    """Put image footage of several cameras on one frame numbering, gaps as None.

    Frame index 0 is the smallest frame number of any camera; every camera's list runs
    to the largest number of any camera. A camera's missing numbers are its gaps.
    Videos (no files) get empty lists. Raises ``error`` where the cameras' numbers
    together span far more frames than any camera has images (cameras numbered from
    different starts, ``0..99`` and ``5000..5099``): they would not line up; ``where``
    (the footage folder) leads the message.
    """
    files = {k: (v.files if isinstance(v, CameraFootage) else dict(v)) for k, v in cameras.items()}
    numbers = [n for f in files.values() for n in f]
    if not numbers:
        return AlignedFootage(0, {k: [] for k in files}, {k: [] for k in files})
    most = max(len(f) for f in files.values())
    lo, hi = min(numbers), max(numbers)
    if most >= 2 and hi - lo + 1 > MAX_SPAN_PER_IMAGE * most + _SPAN_SLACK:
        firsts = ", ".join(f"{k} {min(f)}..{max(f)}" for k, f in files.items() if f)
        raise error(f"{'' if where is None else f'{where}: '}the cameras' image numbers do not line up ({firsts}): "
                    f"together they span {hi - lo + 1} "
                    f"frames for at most {most} images per camera")
    first, last = min(numbers), max(numbers)
    frames = {k: [f.get(n) for n in range(first, last + 1)] for k, f in files.items()}
    gaps = {k: [i for i, p in enumerate(v) if p is None] for k, v in frames.items()}
    return AlignedFootage(first, frames, gaps)
