"""Shared file input and output: atomic writes, safe reads, format tags, footage folders.

One home for what every reader and writer of studiocap's files needs (issue 12, "one
copy of each piece of logic"; issue 19, hardening):

- :func:`atomic_write`: a file written whole or not at all (a temporary file in the same
  folder renamed over the target), so a crash never leaves half a file.
- :func:`write_json` and :func:`write_toml`: the one strict JSON writer and TOML writer.
- :func:`read_bytes`, :func:`read_toml` and :func:`read_json`: inputs are read only when they are
  *regular files* (a named pipe, ``/dev/zero`` or a link to one is refused at once,
  never read), every failure an error naming the file.
- :func:`check_format_tag`: the ``format = "kind/major"`` tag of every file format
  of ``docs/FORMATS.md``.
- :data:`IMAGE_EXTENSIONS`, :data:`VIDEO_EXTENSIONS`: the one list of each.
- :func:`scan_footage`: a folder with ``<cam>/`` image folders or ``<cam>.mp4`` videos,
  cameras in natural order (``c2`` before ``c10``); image frames are matched by the
  number in their file name (``000007.png``, ``frame_7.jpg`` and ``7.png`` are frame
  7), never by their position in a listing, and gaps are reported
  (:func:`align_footage`).
- :func:`read_image` and :func:`iter_video_frames`: the one frame reader for image
  files (decoded from bytes: missing and undecodable files give different messages)
  and videos (PyAV where installed, else OpenCV).
- :func:`replace_folder`: write a new folder beside an old one, then swap them (an
  ``--overwrite`` that leaves no stale file and survives a crash with the old folder
  intact; links inside the old folder are removed, never followed).
- :class:`OutputLock`: one writer per output folder (a lock file ``.NAME.lock`` beside
  it, held with ``fcntl.flock``): a second command into the same folder refuses while the
  first runs; the lock of a process that died is free again (the kernel drops it).

Images in memory are RGB ``(h, w, 3)`` uint8 or grey ``(h, w)`` uint8; OpenCV's BGR
appears only at the cv2 call.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import stat
import threading
import tomllib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "IMAGE_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "atomic_write",
    "json_safe",
    "write_json",
    "write_toml",
    "read_bytes",
    "read_toml",
    "read_json",
    "check_ply_header",
    "check_format_tag",
    "check_output_location",
    "check_real_folders",
    "file_in_the_way",
    "explain_os_error",
    "natural_key",
    "frame_number",
    "CameraFootage",
    "AlignedFootage",
    "scan_footage",
    "camera_footage",
    "scan_image_folder",
    "align_footage",
    "read_image",
    "VideoReader",
    "iter_video_frames",
    "read_video_frame",
    "replace_folder",
    "OutputLock",
    "OutputLocked",
]

#: Image files a footage folder may hold (lower case; matched case-insensitively).
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: Video files a footage folder may hold.
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm")


# -- writing ---------------------------------------------------------------------------
def atomic_write(path: str | os.PathLike, data: bytes | str, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` whole or not at all.

    The data go to a hidden temporary file in the same folder, which is then renamed
    over ``path`` (``os.replace``, atomic on POSIX); on any failure the temporary file
    is removed and ``path`` is untouched. A ``str`` is written as UTF-8. A ``path`` that
    is a folder, a device, a FIFO or a socket is refused (``OSError``): renaming over it
    would replace the folder entry, not write to it. A symbolic link is replaced by the
    file, never written through.

    Parameters
    ----------
    path : path-like
    data : bytes or str
    fsync : bool, default False
        ``fsync`` the file before the rename (survives a power loss, not only a kill).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    p = Path(os.fspath(path))
    if p.is_dir() and not p.is_symlink():
        raise IsADirectoryError(f"{p}: is a folder; give a file name to write")
    if os.path.lexists(p) and not p.is_symlink() and not p.is_file():
        # a device, FIFO or socket: renaming over it would replace the node (/dev/null)
        raise OSError(f"{p}: not a regular file (a device, FIFO or socket); not replaced")
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}.{threading.get_ident()}")
    try:
        with open(tmp, "wb") as f:
            f.write(raw)
            if fsync:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, p)
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)
    return p


def json_safe(x: Any) -> Any:
    """``x`` ready for strict JSON: NaN and infinite floats as None, tuples and numpy
    arrays as lists, numpy scalars as Python numbers (dicts and lists recursively)."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    return x


def write_json(path: str | os.PathLike, doc: Any, *, indent: int | None = None) -> Path:
    """Write ``doc`` as strict JSON (:func:`json_safe`: no NaN or Infinity), atomically."""
    return atomic_write(path, json.dumps(json_safe(doc), indent=indent, allow_nan=False))


def write_toml(path: str | os.PathLike, doc: Mapping[str, Any], *, fsync: bool = False) -> Path:
    """Write the table ``doc`` as a TOML file (UTF-8), atomically (:func:`atomic_write`);
    the one TOML writer, as :func:`read_toml` is the one reader."""
    import tomli_w

    return atomic_write(path, tomli_w.dumps(doc), fsync=fsync)


# -- reading ---------------------------------------------------------------------------
def read_bytes(path: str | os.PathLike, *, missing: str = "no such file",
               error: type[Exception] = ValueError) -> bytes:
    """The bytes of the regular file ``path``; every failure is ``error("<path>: <problem>")``.

    A path that is not a regular file (a folder, a named pipe, a device such as
    ``/dev/zero``, or a link to one) is refused without reading from it: opening uses
    ``O_NONBLOCK`` so a pipe cannot block, and the type is checked on the open file.
    """
    p = os.fspath(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        raise error(f"{p}: {missing}") from None
    except IsADirectoryError:
        raise error(f"{p}: cannot read: is a folder, not a file") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise error(f"{p}: cannot read: is a folder, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{p}: cannot read: not a regular file (a pipe, socket or device is not read)")
        with os.fdopen(fd, "rb", closefd=False) as f:
            return f.read()
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)


def read_toml(path: str | os.PathLike, *, missing: str, error: type[ValueError] = ValueError) -> dict[str, Any]:
    """Load a TOML file (a regular file only); every failure is ``error("<path>: <problem>")``.

    Parameters
    ----------
    path : path
    missing : str
        The problem stated when the file does not exist, e.g. ``"no such rig file"``.
    error : ValueError subclass
        The exception raised.
    """
    p = os.fspath(path)
    data = read_bytes(p, missing=missing, error=error)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise error(f"{p}: not valid TOML: not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{p}: not valid TOML: {exc}") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number of strict JSON")


def read_json(path: str | os.PathLike, *, missing: str = "no such file", error: type[ValueError] = ValueError,
              max_bytes: int = 1 << 30) -> Any:
    """Load a strict JSON file (a regular file only, UTF-8, no ``NaN`` or ``Infinity``).

    Every failure is ``error("<path>: <problem>")``: missing (``missing``), not a
    regular file, larger than ``max_bytes`` (checked before reading), not UTF-8, not
    JSON, or holding ``NaN``/``Infinity`` (which strict parsers refuse; studiocap never
    writes them, :func:`write_json`).
    """
    p = os.fspath(path)
    try:
        size = os.stat(p).st_size
    except OSError:
        size = 0
    if size > max_bytes:
        raise error(f"{p}: {size} bytes, more than the {max_bytes} a JSON file of studiocap may have")
    data = read_bytes(p, missing=missing, error=error)
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError as exc:
        raise error(f"{p}: not valid JSON: not UTF-8 text (byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{p}: not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})") from None
    except (ValueError, RecursionError) as exc:
        raise error(f"{p}: not valid JSON: {exc}") from None


def check_ply_header(path: str | os.PathLike, *, error: type[ValueError] = ValueError,
                     what: str = "not a readable mesh file") -> dict[str, int]:
    """Check a PLY file's header before a reader allocates for it; returns element -> count.

    The file must be a regular file starting with ``ply``, with a header ending in
    ``end_header`` within 64 KiB, and element counts the file can hold: every element
    takes at least one byte, so a header that announces more elements than the file
    has bytes (``element vertex 100000000000`` in a small file) is refused before a
    reader sizes its arrays by it. Raises ``error`` naming the file (``what`` says what a
    file that is not PLY at all is not).
    """
    p = os.fspath(path)
    fd = None
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{p}: cannot read: not a regular file (a pipe, socket or device is not read)")
        head = os.pread(fd, 65536, 0)
    except FileNotFoundError:
        raise error(f"{p}: no such mesh file") from None
    except IsADirectoryError:
        raise error(f"{p}: cannot read: is a folder, not a file") from None
    except OSError as exc:
        raise error(f"{p}: cannot read: {exc.strerror or exc}") from None
    finally:
        if fd is not None:
            os.close(fd)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise error(f"{p}: {what} (no 'ply' ... 'end_header' header in its first 64 KiB)")
    counts: dict[str, int] = {}
    for line in head[:end].decode("ascii", "replace").splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == "element":
            try:
                n = int(parts[2])
            except ValueError:
                raise error(f"{p}: PLY header: element {parts[1]!r} has no count ({parts[2]!r})") from None
            if n < 0 or n > st.st_size:
                raise error(f"{p}: PLY header announces {n} {parts[1]} elements, more than the file's "
                            f"{st.st_size} bytes can hold (a damaged or truncated file)")
            counts[parts[1]] = n
    return counts


def check_format_tag(tag: Any, expected: str, *, path: str | os.PathLike, key: str = "format",
                     error: type[ValueError] = ValueError) -> None:
    """Check a format tag against ``expected`` (``"kind/major"``): same kind, same major.

    Minor versions (``"kind/1.2"``) are accepted. Raises ``error`` naming the file,
    the key (e.g. ``"metadata.format"``) and the tag found.
    """
    kind, _, major = expected.partition("/")
    p = os.fspath(path)
    if tag is None:
        raise error(f"{p}: lacks the key {key!r} (expected {key} = \"{expected}\")")
    got_kind, _, got_major = str(tag).partition("/")
    if got_kind != kind:
        raise error(f"{p}: {key} is {tag!r}, not a {kind}")
    if got_major.split(".")[0] != major:
        raise error(f"{p}: {kind.removeprefix('studiocap-')} format version {tag!r} is not supported "
                    f"(this studiocap reads {expected})")


# -- footage folders -------------------------------------------------------------------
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


# -- frames ----------------------------------------------------------------------------
def read_image(path: str | os.PathLike, *, grey: bool = False, error: type[ValueError] = ValueError) -> np.ndarray:
    """Read an image file as RGB ``(h, w, 3)`` uint8, or grey ``(h, w)`` uint8 with ``grey``.

    A grey file is returned as grey RGB. Raises ``error`` naming the file: missing,
    not a regular file, or not a decodable image.
    """
    import cv2

    data = np.frombuffer(read_bytes(path, error=error), dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_GRAYSCALE if grey else cv2.IMREAD_COLOR) if data.size else None
    if img is None:
        raise error(f"{os.fspath(path)}: unreadable image (not a valid image file)")
    return img if grey else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _have_av() -> bool:
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


class VideoReader:
    """A video file read frame by frame: PyAV (``pip install av``) where installed, else OpenCV.

    Parameters
    ----------
    path : path-like
    reader : {'auto', 'av', 'opencv'}
    error : ValueError subclass

    Attributes
    ----------
    size : (int, int)
        ``(width, height)`` [px].
    fps : float
        The stream's average rate [1/s] (0 if unknown).
    frame_count : int
        Frames the container announces (0 if unknown; decoding may give fewer or more).
    """

    def __init__(self, path: str | os.PathLike, *, reader: str = "auto", error: type[ValueError] = ValueError) -> None:
        self.path = Path(os.fspath(path))
        self.error = error
        if reader not in ("auto", "av", "opencv"):
            raise ValueError(f"reader must be one of {{'auto', 'av', 'opencv'}}, got {reader!r}")
        if not self.path.is_file():
            raise error(f"{self.path}: no such video file")
        self.reader = ("av" if _have_av() else "opencv") if reader == "auto" else reader
        if self.reader == "av":
            import av

            try:
                with av.open(str(self.path)) as c:
                    s = c.streams.video[0]
                    self.size = (int(s.codec_context.width), int(s.codec_context.height))
                    self.fps = float(s.average_rate or 0)
                    self.frame_count = int(s.frames or 0)
            except (av.FFmpegError, IndexError) as exc:
                raise error(f"{self.path}: not a readable video: {exc}") from None
        else:
            import cv2

            cap = cv2.VideoCapture(str(self.path))
            try:
                if not cap.isOpened():
                    raise error(f"{self.path}: not a readable video (OpenCV)")
                self.size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
                self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0)
                self.frame_count = max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
            finally:
                cap.release()

    def frames(self, *, grey: bool = False) -> Iterator[tuple[np.ndarray, int | None]]:
        """Yield ``(image, time_ns)`` per decoded frame: RGB ``(h, w, 3)`` (or grey
        ``(h, w)``) uint8 and the presentation time [ns] from the stream's start (None
        if unknown)."""
        import cv2

        if self.reader == "av":
            import av

            with av.open(str(self.path)) as c:
                try:
                    for fr in c.decode(video=0):
                        t = None if fr.time is None else int(round(fr.time * 1e9))
                        yield fr.to_ndarray(format="gray" if grey else "rgb24"), t
                except av.FFmpegError:
                    return  # a damaged tail ends the stream: callers count what they got
            return
        cap = cv2.VideoCapture(str(self.path))
        try:
            while True:
                ok, bgr = cap.read()
                if not ok:
                    return
                t = int(round(cap.get(cv2.CAP_PROP_POS_MSEC) * 1e6))
                yield cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY if grey else cv2.COLOR_BGR2RGB), t
        finally:
            cap.release()


def iter_video_frames(path: str | os.PathLike, *, grey: bool = False, reader: str = "auto",
                      error: type[ValueError] = ValueError) -> Iterator[np.ndarray]:
    """Yield the frames of a video as RGB ``(h, w, 3)`` (or grey ``(h, w)``) uint8."""
    for img, _ in VideoReader(path, reader=reader, error=error).frames(grey=grey):
        yield img


def read_video_frame(path: str | os.PathLike, index: int, *, error: type[ValueError] = ValueError) -> np.ndarray:
    """Frame ``index`` (0-based) of a video as RGB ``(h, w, 3)`` uint8 (OpenCV seek)."""
    import cv2

    cap = cv2.VideoCapture(os.fspath(path))
    try:
        if not cap.isOpened():
            raise error(f"{os.fspath(path)}: cannot open the video")
        cap.set(cv2.CAP_PROP_POS_FRAMES, int(index))
        ok, img = cap.read()
    finally:
        cap.release()
    if not ok:
        raise error(f"{os.fspath(path)}: cannot read frame {index}")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


# -- where an output may go -------------------------------------------------------------
def check_output_location(out: str | os.PathLike, inputs: Mapping[str, str | os.PathLike | None], *,
                          replaces: bool = False, error: type[ValueError] = ValueError) -> Path:
    """Refuse an output path that would write over a command's own inputs.

    ``out`` (a folder or a file, existing or not; links resolved) must not be the
    filesystem root, nor any of ``inputs`` (name -> path; None entries are skipped),
    nor lie inside one: a take written into its own footage folder, renders into the
    take's ``images/``, keypoints into a camera folder. With ``replaces`` (an output
    that is swapped in whole, ``--overwrite``), ``out`` must not hold an input either:
    replacing it would delete the input.

    Returns
    -------
    pathlib.Path
        ``out`` as given.

    Raises
    ------
    error
        Naming ``out`` and the input.
    """
    o = Path(os.fspath(out))
    r = o.resolve()
    if r == Path(r.anchor):
        raise error(f"{o}: is the filesystem root; give a folder of its own")
    for name, given in inputs.items():
        if given is None:
            continue
        i = Path(os.fspath(given)).resolve()
        if r == i:
            raise error(f"{o}: is the {name} itself ({given}); give another output")
        if i in r.parents:
            raise error(f"{o}: lies inside the {name} ({given}); give an output outside it")
        if replaces and r in i.parents:
            raise error(f"{o}: holds the {name} ({given}), which replacing it would delete; give another output")
    return o


def file_in_the_way(path: str | os.PathLike) -> Path | None:
    """The first part of ``path``, from the root down and ``path`` itself last, that
    exists and is not a folder (a file, a device, a broken link): where a folder of
    ``path`` would have to be. None where there is no such part."""
    p = Path(os.fspath(path))
    for q in (*reversed(p.parents), p):
        if os.path.lexists(q) and not q.is_dir():
            return q
    return None


def explain_os_error(exc: OSError) -> str:
    """One line for a user saying what an ``OSError`` means, naming the file.

    A folder that could not be made because a file stands where it or one of its parents
    must be (errno's ``[Errno 17] File exists`` or ``[Errno 20] Not a directory``, from
    any ``mkdir`` or ``open`` of an output) says so: ``cannot create OUT/x: OUT is a
    file, not a folder``. Any other error is its own text.
    """
    if isinstance(exc, (FileExistsError, NotADirectoryError)):
        for name in (exc.filename, exc.filename2):
            if name is None:
                continue
            target = Path(os.fsdecode(name))
            q = file_in_the_way(target)
            if q is None:
                continue
            if q.is_file():
                what = "a file, not a folder"
            elif q.is_symlink() and not q.exists():
                what = "a broken link, not a folder"
            else:
                what = "not a folder (a device, pipe or socket)"
            if q == target:
                return f"cannot create the folder {target}: it is {what}" if isinstance(exc, FileExistsError) \
                    else f"{target}: is {what}"
            return f"cannot create {target}: {q} is {what}"
    return " ".join(str(exc).split()) or type(exc).__name__


def check_real_folders(folder: str | os.PathLike, names: Sequence[str], *,
                       error: type[ValueError] = ValueError) -> None:
    """Refuse symbolic links among the sub-folders ``names`` of an output ``folder``:
    a command that writes and deletes files in them must not do so through a link into
    another folder."""
    d = Path(os.fspath(folder))
    for n in names:
        if (d / n).is_symlink():
            raise error(f"{d / n}: is a symbolic link; studiocap writes and deletes files only in real folders "
                        "of its output (remove the link)")


# -- replacing a folder ----------------------------------------------------------------
class replace_folder:
    """Build a folder beside ``path`` and swap it in when done (a whole-folder overwrite).

    ``staging`` is a new, empty hidden sibling folder; write everything there, then call
    :meth:`commit`: the old folder (if any) is renamed aside, the new one renamed to
    ``path``, and the old one deleted. The deletion removes links inside the old folder
    and never follows them (``shutil.rmtree`` does not descend into linked folders), so
    nothing outside it is touched. :meth:`abort` deletes the staging folder and leaves
    the old one as it was; a crash before :meth:`commit` also leaves the old one intact
    (the staging folder stays behind as ``.NAME.new-PID``).

    Raises
    ------
    ValueError
        If ``path`` is a symbolic link (the link is not replaced, nor its target).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(os.fspath(path))
        if self.path.is_symlink():
            raise ValueError(f"{self.path}: is a symbolic link; refusing to replace it (give the real folder)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.staging = self.path.with_name(f".{self.path.name}.new-{os.getpid()}-{threading.get_ident()}")
        if os.path.lexists(self.staging):
            _remove_tree(self.staging)
        self.staging.mkdir()
        self.done = False

    def commit(self) -> Path:
        """Swap the staging folder in at ``path``; delete the old folder. Returns ``path``."""
        if self.done:
            return self.path
        old = None
        if os.path.lexists(self.path):
            old = self.path.with_name(f".{self.path.name}.old-{os.getpid()}-{threading.get_ident()}")
            os.replace(self.path, old)
        os.replace(self.staging, self.path)
        self.done = True
        if old is not None:
            _remove_tree(old)
        return self.path

    def abort(self) -> None:
        """Delete the staging folder; the old folder stays as it was."""
        if not self.done:
            _remove_tree(self.staging)
            self.done = True


def _remove_tree(p: Path) -> None:
    if p.is_symlink() or not p.is_dir():
        p.unlink(missing_ok=True)
    else:
        shutil.rmtree(p)


# -- one writer per output folder ------------------------------------------------------
class OutputLocked(OSError):
    """Another process holds the lock of an output folder (:class:`OutputLock`)."""


class OutputLock:
    """An exclusive lock on the output folder ``path``, held while a command writes it.

    The lock is ``fcntl.flock`` on the file ``.NAME.lock`` beside the folder (in its
    parent, so that a folder swapped in by :class:`replace_folder` keeps it). A second
    lock of the same folder, from any process, raises :class:`OutputLocked` naming the
    folder and the holder's pid at once (it does not wait). The kernel drops the lock of
    a process that dies, even by SIGKILL, so a stale lock file of a dead process never
    blocks: it is simply locked again. The file is opened without following a link.
    Reentrant within one process (nested writers of the same folder, e.g. a session
    and its take, share it).

    Use as a context manager, or :meth:`acquire` and :meth:`release`.
    """

    _held: dict[str, list[Any]] = {}
    _guard = threading.Lock()

    def __init__(self, path: str | os.PathLike, *, what: str = "output folder") -> None:
        self.path = Path(os.path.abspath(os.fspath(path)))
        self.lock_path = self.path.with_name(f".{self.path.name}.lock")
        self.what = what
        self._mine = False

    def acquire(self) -> "OutputLock":
        import fcntl

        key = str(self.lock_path)
        with OutputLock._guard:
            held = OutputLock._held.get(key)
            if held is not None:  # this process holds it already
                held[1] += 1
                self._mine = True
                return self
            self.lock_path.parent.mkdir(parents=True, exist_ok=True)
            for _ in range(5):
                try:
                    fd = os.open(key, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0), 0o644)
                except OSError as exc:
                    raise OSError(f"{self.path}: cannot lock the {self.what} ({self.lock_path.name}: "
                                  f"{exc.strerror or exc})") from None
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    try:
                        pid = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
                    except OSError:
                        pid = "?"
                    os.close(fd)
                    raise OutputLocked(f"{self.path}: another studiocap process (pid {pid}) is writing this "
                                       f"{self.what}; wait for it to end (or stop it) and try again") from None
                except OSError as exc:
                    os.close(fd)
                    raise OSError(f"{self.path}: cannot lock the {self.what}: {exc.strerror or exc}") from None
                # the holder before us may have removed the file after we opened it: lock the file on disk
                try:
                    same = os.stat(key, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
                except FileNotFoundError:
                    same = False
                if same:
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                    OutputLock._held[key] = [fd, 1]
                    self._mine = True
                    return self
                os.close(fd)
            raise OutputLocked(f"{self.path}: cannot lock the {self.what} (its lock file keeps changing)")

    def release(self) -> None:
        if not self._mine:
            return
        key = str(self.lock_path)
        with OutputLock._guard:
            self._mine = False
            held = OutputLock._held.get(key)
            if held is None:
                return
            held[1] -= 1
            if held[1] > 0:
                return
            del OutputLock._held[key]
            try:
                os.unlink(key)  # while still holding it: a waiter re-checks the inode
            except OSError:
                pass
            os.close(held[0])

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()
