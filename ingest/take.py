"""The take folder of ``../shared/FORMATS.md``: synchronized multi-view footage on disk.

A take is a folder::

    take/
      take.toml                 # [take] format, fps, frames, cameras, rig, init_frames; [sync] optional
      rig.toml                  # toolkit.camera rig file
      images/<cam>/<frame>.png  # or .jpg; frame written %06d, 0-based
      masks/<cam>/<frame>.png   # optional silhouettes, 0 = background, 255 = person
      background/<cam>.png      # optional clean plate of the empty studio
      sync.csv                  # optional: frame,cam,timestamp_ns,device_frame_id

A frame that a camera dropped has no file in that camera's folder: readers report it
(:meth:`Take.dropped`) and carry on. This module holds the lazy reader :class:`Take`
and the incremental writer :class:`TakeWriter` that the recorder (paper Sect. 4) and the
importer use. The writer keeps ``take.toml`` current while it writes (``frames`` is the
number of complete frame sets so far, every camera's frame either written or declared
dropped), rewriting it atomically (temporary file + ``os.replace``), and writes each image
to a temporary name renamed into place, so that a recording killed at any instant leaves
a take readable up to its last complete frame set.

Images in memory are RGB ``(h, w, 3)`` uint8 (a Mono8 camera may hand ``(h, w)`` uint8 to
the writer; it is stored as a single-channel PNG and read back as grey RGB); masks in
memory are ``(h, w)`` bool. Conversion to OpenCV's BGR happens only at the cv2 call.
"""

from __future__ import annotations

import csv
import io
import os
import threading
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np

from toolkit.camera import Rig, RigFileError, read_rig, write_rig
from toolkit.checks import check_image_mask, check_int, check_positive
from toolkit.fileformat import check_format_tag, read_toml

__all__ = [
    "TAKE_FORMAT",
    "SYNC_CSV_HEADER",
    "TakeError",
    "DroppedFrameError",
    "Take",
    "TakeWriter",
    "TakeSummary",
    "frame_file_name",
    "write_mask",
]

TAKE_FORMAT = "studiocap-take/1"
SYNC_CSV_HEADER = ("frame", "cam", "timestamp_ns", "device_frame_id")
IMAGE_EXTS = (".png", ".jpg", ".jpeg")


class TakeError(ValueError):
    """A take that cannot be read or written: the message names the file and the problem."""


class DroppedFrameError(TakeError, LookupError):
    """The requested frame has no image file: the camera dropped it."""


class TakeSummary(NamedTuple):
    """What :meth:`Take.validate` checked.

    Attributes
    ----------
    cameras : int
        Number of cameras.
    frames : int
        Number of frame indices.
    images : int
        Image files read and checked.
    missing : int
        Frames without an image file, summed over cameras (the dropped frames).
    masks : int
        Mask files read and checked.
    """

    cameras: int
    frames: int
    images: int
    missing: int
    masks: int


def frame_file_name(frame: int, ext: str = ".png") -> str:
    """The file name of ``frame`` (``%06d`` + ``ext``), e.g. ``000042.png``."""
    frame = check_int(frame, name="frame", minimum=0)
    return f"{frame:06d}{ext}"


def _frame_index(file_name: str) -> int | None:
    stem, ext = os.path.splitext(file_name)
    if ext.lower() in IMAGE_EXTS and len(stem) == 6 and stem.isdigit():
        return int(stem)
    return None


def _check_format(fmt: Any, path: str) -> None:
    check_format_tag(fmt, TAKE_FORMAT, path=path, error=TakeError)


def _read_image_file(path: str, *, flags: int) -> np.ndarray:
    # cv2.imread returns None on failure without saying why; decode from bytes so that
    # a missing file and an undecodable one give different messages.
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except FileNotFoundError:
        raise TakeError(f"{path}: no such file") from None
    except OSError as exc:
        raise TakeError(f"{path}: cannot read: {exc}") from None
    img = cv2.imdecode(data, flags) if data.size else None
    if img is None:
        raise TakeError(f"{path}: unreadable image (not a valid PNG/JPEG)")
    return img


class Take:
    """A take folder, read lazily: nothing but ``take.toml`` and ``rig.toml`` at open.

    Use :meth:`Take.open`. Images are read and checked (decodable, size equal to the
    rig's camera size) only when asked for; :meth:`validate` checks everything at once.

    Attributes
    ----------
    path : pathlib.Path
        The take folder.
    rig : toolkit.camera.Rig
        The take's rig; its camera names equal :attr:`cameras`.
    cameras : list of str
        Camera (folder) names, in rig order.
    frames : int
        Number of frame indices, ``0 .. frames - 1``.
    fps : float
        Frame rate [1/s].
    init_frames : list of int
        Frames that show the initialization pose.
    sync : dict or None
        The ``[sync]`` table of ``take.toml`` (a recorded take), else None.
    """

    def __init__(self, path: str | os.PathLike, *, _meta: dict[str, Any], _rig: Rig) -> None:
        self.path = Path(path)
        take = _meta["take"]
        self.rig = _rig
        self.cameras: list[str] = list(take["cameras"])
        self.frames: int = int(take["frames"])
        self.fps: float = float(take["fps"])
        self.init_frames: list[int] = [int(i) for i in take.get("init_frames", [])]
        self.sync: dict[str, Any] | None = dict(_meta["sync"]) if "sync" in _meta else None
        self.metadata: dict[str, Any] = {k: v for k, v in take.items()
                                         if k not in ("format", "fps", "frames", "cameras", "rig", "init_frames")}

    # -- opening ------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike) -> "Take":
        """Open the take folder ``path``.

        Raises
        ------
        TakeError
            Naming the file and the problem: no folder or ``take.toml``, bad TOML,
            unknown format version, missing or bad keys, missing or bad rig, cameras
            that do not match the rig, camera folders in ``images/`` that the rig lacks.
        """
        root = Path(os.fspath(path))
        if not root.is_dir():
            raise TakeError(f"{root}: no such take folder")
        toml_path = root / "take.toml"
        meta = read_toml(toml_path, missing="no take.toml in the take folder", error=TakeError)
        take = meta.get("take")
        if not isinstance(take, dict):
            raise TakeError(f"{toml_path}: no [take] table")
        _check_format(take.get("format"), str(toml_path))
        for key in ("fps", "frames", "cameras"):
            if key not in take:
                raise TakeError(f"{toml_path}: [take] lacks the key {key!r}")
        try:
            fps = float(take["fps"])
            check_positive(fps, name="fps")
            check_int(take["frames"], name="frames", minimum=0)
        except (TypeError, ValueError) as exc:
            raise TakeError(f"{toml_path}: [take] {exc}") from None
        cams = take["cameras"]
        if not isinstance(cams, list) or not cams or not all(isinstance(c, str) and c for c in cams):
            raise TakeError(f"{toml_path}: [take] cameras must be a non-empty list of names, got {cams!r}")
        if len(set(cams)) != len(cams):
            raise TakeError(f"{toml_path}: [take] cameras repeat a name: {cams!r}")
        init = take.get("init_frames", [])
        if not isinstance(init, list) or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in init):
            raise TakeError(f"{toml_path}: [take] init_frames must be a list of frame indices >= 0, got {init!r}")
        if "sync" in meta and not isinstance(meta["sync"], dict):
            raise TakeError(f"{toml_path}: sync must be a table")
        rig_name = take.get("rig", "rig.toml")
        rig_path = root / str(rig_name)
        if not rig_path.is_file():
            raise TakeError(f"{rig_path}: the take's rig file is missing")
        try:
            rig = read_rig(rig_path)
        except RigFileError as exc:
            raise TakeError(str(exc)) from None
        if rig.names != cams:
            raise TakeError(f"{toml_path}: [take] cameras {cams} do not match the rig's cameras {rig.names} ({rig_path})")
        images = root / "images"
        if images.is_dir():
            extra = sorted(p.name for p in images.iterdir() if p.is_dir() and p.name not in cams)
            if extra:
                raise TakeError(f"{images}: camera folders {extra} are not cameras of the rig {rig.names}")
        if int(take["frames"]) > 0:
            absent = [c for c in cams if not (images / c).is_dir()]
            if absent:
                raise TakeError(f"{images}: no folder for the rig's camera(s) {absent}")
        return cls(root, _meta=meta, _rig=rig)

    def __repr__(self) -> str:
        return f"Take({str(self.path)!r}, cameras={len(self.cameras)}, frames={self.frames}, fps={self.fps:g})"

    def __len__(self) -> int:
        return self.frames

    # -- paths --------------------------------------------------------------------
    def _check_cam(self, cam: str) -> str:
        if cam not in self.cameras:
            raise ValueError(f"cam must be one of the take's cameras {self.cameras}, got {cam!r}")
        return cam

    def _check_frame(self, frame: int) -> int:
        return check_int(frame, name="frame", minimum=0, maximum=self.frames - 1) if self.frames else \
            check_int(frame, name="frame", minimum=0, maximum=-1)

    def _find(self, folder: Path, frame: int) -> Path | None:
        for ext in IMAGE_EXTS:
            p = folder / f"{frame:06d}{ext}"
            if p.is_file():
                return p
        return None

    def image_path(self, cam: str, frame: int) -> Path | None:
        """Path of the image of ``cam`` at ``frame``, or None if the camera dropped it."""
        return self._find(self.path / "images" / self._check_cam(cam), self._check_frame(frame))

    def has_image(self, cam: str, frame: int) -> bool:
        """Whether ``cam`` has an image at ``frame`` (False for a dropped frame)."""
        return self.image_path(cam, frame) is not None

    def _expected_hw(self, cam: str) -> tuple[int, int]:
        w, h = self.rig[cam].size
        return h, w

    def _sized(self, img: np.ndarray, cam: str, path: Path) -> np.ndarray:
        h, w = self._expected_hw(cam)
        if img.shape[:2] != (h, w):
            raise TakeError(f"{path}: size {img.shape[1]}x{img.shape[0]} differs from the rig's size {w}x{h} of camera {cam!r}")
        return img

    # -- images -------------------------------------------------------------------
    def image(self, cam: str, frame: int) -> np.ndarray:
        """The image of ``cam`` at ``frame``.

        Returns
        -------
        (h, w, 3) uint8
            RGB; a grey (Mono8) file is returned as grey RGB.

        Raises
        ------
        DroppedFrameError
            If the camera dropped the frame (no file).
        TakeError
            If the file is unreadable or its size differs from the rig's.
        ValueError
            If ``cam`` is not a camera of the take or ``frame`` is out of range.
        """
        path = self.image_path(cam, frame)
        if path is None:
            raise DroppedFrameError(
                f"{self.path / 'images' / cam / frame_file_name(frame)}: camera {cam!r} dropped frame {frame} (no image file)"
            )
        bgr = _read_image_file(str(path), flags=cv2.IMREAD_COLOR)
        return cv2.cvtColor(self._sized(bgr, cam, path), cv2.COLOR_BGR2RGB)

    def mask(self, cam: str, frame: int) -> np.ndarray | None:
        """The silhouette of ``cam`` at ``frame``: ``(h, w)`` bool (> 127 is person), or None if absent."""
        path = self._find(self.path / "masks" / self._check_cam(cam), self._check_frame(frame))
        if path is None:
            return None
        m = _read_image_file(str(path), flags=cv2.IMREAD_GRAYSCALE)
        return check_image_mask(self._sized(m, cam, path), name=str(path))

    def has_masks(self) -> bool:
        """Whether the take has a ``masks/`` folder with at least one mask."""
        d = self.path / "masks"
        return d.is_dir() and any(any(_frame_index(f) is not None for f in os.listdir(d / c))
                                  for c in self.cameras if (d / c).is_dir())

    def background(self, cam: str) -> np.ndarray | None:
        """The clean plate of ``cam``: ``(h, w, 3)`` uint8 RGB, or None if the take has none."""
        self._check_cam(cam)
        for ext in IMAGE_EXTS:
            p = self.path / "background" / f"{cam}{ext}"
            if p.is_file():
                bgr = _read_image_file(str(p), flags=cv2.IMREAD_COLOR)
                return cv2.cvtColor(self._sized(bgr, cam, p), cv2.COLOR_BGR2RGB)
        return None

    # -- drops and iteration ------------------------------------------------------
    def frame_indices(self, cam: str) -> list[int]:
        """Sorted frame indices in ``0 .. frames - 1`` for which ``cam`` has an image file."""
        d = self.path / "images" / self._check_cam(cam)
        if not d.is_dir():
            return []
        got = {i for i in map(_frame_index, os.listdir(d)) if i is not None and i < self.frames}
        return sorted(got)

    def dropped(self) -> dict[str, list[int]]:
        """Frames each camera dropped: ``{cam: [frame, ...]}`` (every camera present, maybe empty)."""
        out = {}
        for c in self.cameras:
            have = set(self.frame_indices(c))
            out[c] = [i for i in range(self.frames) if i not in have]
        return out

    def complete_frames(self) -> list[int]:
        """Frames that every camera has an image for."""
        drop = set().union(*map(set, self.dropped().values()))
        return [i for i in range(self.frames) if i not in drop]

    def images(self, frame: int) -> dict[str, np.ndarray | None]:
        """All cameras' images at ``frame``: ``{cam: (h, w, 3) uint8 RGB or None if dropped}``."""
        self._check_frame(frame)
        return {c: (self.image(c, frame) if self.has_image(c, frame) else None) for c in self.cameras}

    def iter_frames(self, *, start: int = 0, stop: int | None = None,
                    cameras: Sequence[str] | None = None) -> Iterator[tuple[int, dict[str, np.ndarray | None]]]:
        """Yield ``(frame, {cam: RGB or None})`` for ``start <= frame < stop``, reading lazily."""
        stop = self.frames if stop is None else min(int(stop), self.frames)
        cams = list(self.cameras) if cameras is None else [self._check_cam(c) for c in cameras]
        for i in range(check_int(start, name="start", minimum=0), stop):
            yield i, {c: (self.image(c, i) if self.has_image(c, i) else None) for c in cams}

    def iter_images(self, cam: str, *, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        """Yield ``(frame, RGB)`` for the frames ``cam`` has, skipping its dropped frames."""
        stop = self.frames if stop is None else min(int(stop), self.frames)
        for i in self.frame_indices(cam):
            if start <= i < stop:
                yield i, self.image(cam, i)

    def read_sync_csv(self) -> list[tuple[int, str, int, int]]:
        """Rows of ``sync.csv`` as ``(frame, cam, timestamp_ns, device_frame_id)``; empty if absent.

        Rows for frames >= :attr:`frames` (a recording cut short) are left out.
        """
        p = self.path / "sync.csv"
        if not p.is_file():
            return []
        rows = []
        with open(p, newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header is None:
                return []
            if tuple(header) != SYNC_CSV_HEADER:
                raise TakeError(f"{p}: header must be {','.join(SYNC_CSV_HEADER)}, got {','.join(header)}")
            for n, r in enumerate(reader, start=2):
                if not r:
                    continue
                try:
                    row = (int(r[0]), str(r[1]), int(r[2]), int(r[3]))
                except (ValueError, IndexError):
                    if n > 2 and f.read(1) == "":  # a last line cut short by a crash
                        break
                    raise TakeError(f"{p}: line {n} is not frame,cam,timestamp_ns,device_frame_id: {r!r}") from None
                if row[0] < self.frames:
                    rows.append(row)
        return rows

    def validate(self) -> TakeSummary:
        """Read every image, mask and clean plate and check it; return what was checked.

        Raises
        ------
        TakeError
            Listing every problem found (unreadable or mis-sized files, bad ``sync.csv``,
            init frames out of range, a ``[sync] dropped`` count that disagrees with the
            missing files).
        """
        problems: list[str] = []
        n_img = n_mask = 0
        for i in self.init_frames:
            if i >= self.frames:
                problems.append(f"{self.path / 'take.toml'}: init frame {i} >= frames {self.frames}")
        dropped = self.dropped()
        for c in self.cameras:
            for i in self.frame_indices(c):
                try:
                    self.image(c, i)
                    n_img += 1
                except TakeError as exc:
                    problems.append(str(exc))
            if (self.path / "masks" / c).is_dir():
                for f in sorted(os.listdir(self.path / "masks" / c)):
                    i = _frame_index(f)
                    if i is None or i >= self.frames:
                        continue
                    try:
                        self.mask(c, i)
                        n_mask += 1
                    except TakeError as exc:
                        problems.append(str(exc))
            try:
                self.background(c)
            except TakeError as exc:
                problems.append(str(exc))
        if self.sync is not None and isinstance(self.sync.get("dropped"), dict):
            for c in self.cameras:
                claimed = self.sync["dropped"].get(c)
                if claimed is not None and int(claimed) != len(dropped[c]):
                    problems.append(f"{self.path / 'take.toml'}: [sync] dropped.{c} = {claimed} but "
                                    f"{len(dropped[c])} frame files of {c} are missing")
        try:
            self.read_sync_csv()
        except TakeError as exc:
            problems.append(str(exc))
        if problems:
            more = f" (and {len(problems) - 5} more)" if len(problems) > 5 else ""
            raise TakeError("; ".join(problems[:5]) + more)
        return TakeSummary(len(self.cameras), self.frames, n_img, sum(map(len, dropped.values())), n_mask)


def _atomic_write_bytes(path: Path, data: bytes, *, fsync: bool = False) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}.{threading.get_ident()}")
    with open(tmp, "wb") as f:
        f.write(data)
        if fsync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)


def _remove_take_files(root: Path) -> None:
    # Replacing a take: stale frame files would pass for frames of the new take (a new
    # drop would show an old image), so remove the old take's own files, and only those.
    for sub in ("images", "masks"):
        d = root / sub
        if d.is_dir():
            for cam in d.iterdir():
                if cam.is_dir():
                    for f in cam.iterdir():
                        if _frame_index(f.name) is not None or ".tmp" in f.name:
                            f.unlink()
    bg = root / "background"
    if bg.is_dir():
        for f in bg.iterdir():
            if f.suffix.lower() in IMAGE_EXTS:
                f.unlink()
    for name in ("sync.csv", "sync.png", "take.toml"):
        (root / name).unlink(missing_ok=True)


def _toml_value(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _toml_value(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_toml_value(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return x


def write_mask(take: Take, cam: str, frame: int, mask: Any) -> Path:
    """Write (or replace) the silhouette of ``cam`` at ``frame`` in an existing take.

    For adding masks to a take after the fact (background subtraction over a recorded
    take); :meth:`TakeWriter.write_mask` is the same for a take being written.

    Parameters
    ----------
    take : Take
    cam : str
    frame : int
        In ``0 .. take.frames - 1``.
    mask : (h, w) bool or uint8
        > 127 (uint8) or True is person; ``(h, w)`` must match the rig's camera size.

    Returns
    -------
    pathlib.Path
        ``masks/<cam>/<frame>.png``, written atomically (temporary file renamed).
    """
    if not isinstance(take, Take):
        raise TypeError(f"take must be a Take, got {type(take).__name__}")
    take._check_cam(cam)
    frame = take._check_frame(frame)
    w, h = take.rig[cam].size
    m = check_image_mask(mask, name="mask", shape=(h, w))
    d = take.path / "masks" / cam
    d.mkdir(parents=True, exist_ok=True)
    path = d / frame_file_name(frame, ".png")
    _atomic_write_bytes(path, _encode_mask(m))
    return path


def _encode_mask(m: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", m.astype(np.uint8) * 255, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:  # pragma: no cover - cv2 encodes any (h, w) uint8
        raise TakeError("cannot encode a mask")
    return buf.tobytes()


class TakeWriter:
    """Write a take folder incrementally, keeping ``take.toml`` current.

    Parameters
    ----------
    path : path-like
        The take folder; created if absent. An existing non-empty take is refused
        unless ``overwrite``.
    rig : toolkit.camera.Rig
        The rig; written as ``rig.toml``. With ``cameras``, only that subset.
    fps : float
        Frame rate [1/s].
    cameras : sequence of str, optional
        Camera names to write (default: all of the rig's, in rig order).
    init_frames : sequence of int
        Frames that show the initialization pose.
    image_ext : {'.png', '.jpg'}
        Image file type.
    png_compression : int, default 1
        PNG compression level 0..9 (1 is fast, and on camera images nearly as small as 9).
    jpeg_quality : int, default 95
        JPEG quality 0..100.
    overwrite : bool, default False
        Allow writing into a folder that already holds a ``take.toml``.
    flush_interval_s : float, default 0.2
        ``take.toml`` is rewritten when the count of complete frame sets grows, at most
        this often [s]; :meth:`flush` and :meth:`close` always rewrite it.
    fsync : bool, default False
        ``fsync`` each file before renaming it (survives power loss, not only SIGKILL).
    metadata : dict, optional
        Extra keys for the ``[take]`` table.

    Notes
    -----
    ``frames`` in ``take.toml`` is the number of complete frame sets: the largest ``n``
    such that for every frame below ``n`` every camera's image is written or declared
    dropped (:meth:`mark_dropped`). :meth:`close` declares dropped every frame below
    the highest frame written that a camera lacks. The methods are thread-safe: several
    writer threads may call :meth:`write_image` at once (encoding runs unlocked).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        rig: Rig,
        *,
        fps: float,
        cameras: Sequence[str] | None = None,
        init_frames: Iterable[int] = (),
        image_ext: str = ".png",
        png_compression: int = 1,
        jpeg_quality: int = 95,
        overwrite: bool = False,
        flush_interval_s: float = 0.2,
        fsync: bool = False,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(rig, Rig):
            raise TypeError(f"rig must be a toolkit.camera.Rig, got {type(rig).__name__}")
        self.fps = check_positive(fps, name="fps")
        if cameras is not None:
            cameras = list(cameras)
            unknown = [c for c in cameras if c not in rig.names]
            if unknown or not cameras:
                raise ValueError(f"cameras must be a non-empty subset of the rig's cameras {rig.names}, got {cameras!r}")
            rig = rig.subset(cameras)
        self.rig = rig
        self.cameras = rig.names
        ext = str(image_ext).lower()
        if ext not in (".png", ".jpg"):
            raise ValueError(f"image_ext must be one of {{'.png', '.jpg'}}, got {image_ext!r}")
        self.image_ext = ext
        self.png_compression = check_int(png_compression, name="png_compression", minimum=0, maximum=9)
        self.jpeg_quality = check_int(jpeg_quality, name="jpeg_quality", minimum=0, maximum=100)
        self.init_frames = [check_int(i, name="init_frames", minimum=0) for i in init_frames]
        self.flush_interval_s = float(flush_interval_s)
        if not self.flush_interval_s >= 0:
            raise ValueError(f"flush_interval_s must be >= 0, got {flush_interval_s!r}")
        self.fsync = bool(fsync)
        self.metadata = dict(metadata or {})
        self.path = Path(os.fspath(path))
        if (self.path / "take.toml").exists():
            if not overwrite:
                raise TakeError(f"{self.path}: a take already exists there (replace it with overwrite=True, or --overwrite)")
            _remove_take_files(self.path)
        for c in self.cameras:
            (self.path / "images" / c).mkdir(parents=True, exist_ok=True)
        write_rig(rig, self.path / "rig.toml")
        self._lock = threading.RLock()
        self._resolved: dict[str, set[int]] = {c: set() for c in self.cameras}  # written or dropped, >= _frames
        self._written: dict[str, set[int]] = {c: set() for c in self.cameras}
        self._dropped: dict[str, set[int]] = {c: set() for c in self.cameras}
        self._frames = 0
        self._flushed_frames = -1
        self._last_flush = 0.0
        self._sync: dict[str, Any] | None = None
        self._sync_file: io.TextIOWrapper | None = None
        self._closed = False
        self.flush()

    # -- state --------------------------------------------------------------------
    @property
    def frames(self) -> int:
        """Number of complete frame sets so far (what ``take.toml`` says after a flush)."""
        return self._frames

    @property
    def closed(self) -> bool:
        return self._closed

    def dropped(self) -> dict[str, list[int]]:
        """Frames declared dropped so far, per camera."""
        with self._lock:
            return {c: sorted(self._dropped[c]) for c in self.cameras}

    def written(self, cam: str) -> int:
        """Number of images written for ``cam``."""
        return len(self._written[self._check_cam(cam)])

    def _check_cam(self, cam: str) -> str:
        if cam not in self._written:
            raise ValueError(f"cam must be one of the take's cameras {self.cameras}, got {cam!r}")
        return cam

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the take writer is closed")

    def _advance(self) -> None:
        # called with the lock held: move the complete-set count past every frame that
        # all cameras have resolved, forgetting them (bounded bookkeeping).
        while all(self._frames in self._resolved[c] for c in self.cameras):
            for c in self.cameras:
                self._resolved[c].discard(self._frames)
            self._frames += 1
        if self._frames != self._flushed_frames and time.monotonic() - self._last_flush >= self.flush_interval_s:
            self._flush_locked()

    def _resolve(self, cam: str, frame: int, kind: str) -> None:
        if frame in self._written[cam] or frame in self._dropped[cam]:
            raise ValueError(f"{cam} frame {frame} is already {'written' if frame in self._written[cam] else 'dropped'}")
        (self._written if kind == "written" else self._dropped)[cam].add(frame)
        if frame >= self._frames:
            self._resolved[cam].add(frame)

    # -- writing ------------------------------------------------------------------
    def encode_image(self, rgb: Any, cam: str) -> bytes:
        """Encode ``rgb`` for ``cam`` (checked against the rig's size) as this take's image file."""
        img = np.asarray(rgb)
        w, h = self.rig[self._check_cam(cam)].size
        if img.dtype != np.uint8:
            raise TypeError(f"rgb must be uint8, got dtype {img.dtype}")
        if img.shape not in ((h, w, 3), (h, w)):
            raise ValueError(f"rgb for camera {cam!r} must have shape ({h}, {w}, 3) or ({h}, {w}), got {img.shape}")
        out = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        params = ([cv2.IMWRITE_PNG_COMPRESSION, self.png_compression] if self.image_ext == ".png"
                  else [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        ok, buf = cv2.imencode(self.image_ext, out, params)
        if not ok:  # pragma: no cover - cv2 fails only on unsupported input, checked above
            raise TakeError(f"cannot encode an image for camera {cam!r}")
        return buf.tobytes()

    def write_image(self, cam: str, frame: int, rgb: Any) -> Path:
        """Write ``rgb`` (``(h, w, 3)`` uint8 RGB, or ``(h, w)`` uint8 grey) as ``cam``'s ``frame``.

        Returns the file's path. Raises ValueError for an unknown camera, a frame
        already written or dropped, or an image of the wrong shape.
        """
        self._check_open()
        frame = check_int(frame, name="frame", minimum=0)
        self._check_cam(cam)
        with self._lock:
            if frame in self._written[cam] or frame in self._dropped[cam]:
                raise ValueError(f"{cam} frame {frame} is already written or dropped")
        data = self.encode_image(rgb, cam)
        path = self.path / "images" / cam / frame_file_name(frame, self.image_ext)
        _atomic_write_bytes(path, data, fsync=self.fsync)
        with self._lock:
            self._resolve(cam, frame, "written")
            self._advance()
        return path

    def write_encoded(self, cam: str, frame: int, data: bytes) -> Path:
        """Write an image already encoded by :meth:`encode_image` (for encoder processes)."""
        self._check_open()
        frame = check_int(frame, name="frame", minimum=0)
        self._check_cam(cam)
        path = self.path / "images" / cam / frame_file_name(frame, self.image_ext)
        _atomic_write_bytes(path, bytes(data), fsync=self.fsync)
        with self._lock:
            self._resolve(cam, frame, "written")
            self._advance()
        return path

    def mark_dropped(self, cam: str, frame: int) -> None:
        """Declare that ``cam`` dropped ``frame``: it gets no file, and the frame set can complete."""
        self._check_open()
        frame = check_int(frame, name="frame", minimum=0)
        with self._lock:
            self._resolve(self._check_cam(cam), frame, "dropped")
            self._advance()

    def write_mask(self, cam: str, frame: int, mask: Any) -> Path:
        """Write a silhouette ``(h, w)`` bool (or uint8, > 127 is person) as ``masks/<cam>/<frame>.png``."""
        self._check_open()
        frame = check_int(frame, name="frame", minimum=0)
        w, h = self.rig[self._check_cam(cam)].size
        m = check_image_mask(mask, name="mask", shape=(h, w))
        d = self.path / "masks" / cam
        d.mkdir(parents=True, exist_ok=True)
        path = d / frame_file_name(frame, ".png")
        _atomic_write_bytes(path, _encode_mask(m), fsync=self.fsync)
        return path

    def write_background(self, cam: str, rgb: Any) -> Path:
        """Write the clean plate of ``cam`` (``(h, w, 3)`` uint8 RGB) as ``background/<cam>.png``."""
        self._check_open()
        data = cv2.imencode(".png", self._bgr_checked(rgb, cam), [cv2.IMWRITE_PNG_COMPRESSION, 3])[1].tobytes()
        d = self.path / "background"
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{cam}.png"
        _atomic_write_bytes(path, data, fsync=self.fsync)
        return path

    def _bgr_checked(self, rgb: Any, cam: str) -> np.ndarray:
        img = np.asarray(rgb)
        w, h = self.rig[self._check_cam(cam)].size
        if img.dtype != np.uint8:
            raise TypeError(f"rgb must be uint8, got dtype {img.dtype}")
        if img.shape != (h, w, 3):
            raise ValueError(f"rgb for camera {cam!r} must have shape ({h}, {w}, 3), got {img.shape}")
        return cv2.cvtColor(img, cv2.COLOR_RGB2BGR)

    def write_sync_rows(self, rows: Iterable[tuple[int, str, int, int]]) -> None:
        """Append rows ``(frame, cam, timestamp_ns, device_frame_id)`` to ``sync.csv``.

        The file gets its header on first use; rows reach the disk at :meth:`flush`.
        """
        self._check_open()
        checked = []
        for r in rows:
            if len(r) != 4:
                raise ValueError(f"rows must be (frame, cam, timestamp_ns, device_frame_id), got {r!r}")
            frame, cam, ts, fid = r
            checked.append((check_int(frame, name="frame", minimum=0), self._check_cam(cam),
                            check_int(ts, name="timestamp_ns"), check_int(fid, name="device_frame_id")))
        with self._lock:
            if self._sync_file is None:
                p = self.path / "sync.csv"
                new = not p.exists() or p.stat().st_size == 0
                self._sync_file = open(p, "a", newline="")
                if new:
                    self._sync_file.write(",".join(SYNC_CSV_HEADER) + "\n")
            self._sync_file.writelines(f"{a},{b},{c},{d}\n" for a, b, c, d in checked)

    def set_sync_summary(self, summary: Mapping[str, Any]) -> None:
        """Set the ``[sync]`` table of ``take.toml`` (written at the next flush).

        If ``summary`` has no ``dropped`` table the writer fills it with its own count
        of frames each camera dropped below ``frames``; a given one must agree with it at
        :meth:`close`.
        """
        if not isinstance(summary, Mapping):
            raise TypeError(f"summary must be a mapping, got {type(summary).__name__}")
        with self._lock:
            self._sync = _toml_value(dict(summary))

    def _dropped_counts(self) -> dict[str, int]:
        return {c: sum(1 for i in self._dropped[c] if i < self._frames) for c in self.cameras}

    def _document(self) -> dict[str, Any]:
        take: dict[str, Any] = {
            "format": TAKE_FORMAT,
            "fps": float(self.fps),
            "frames": int(self._frames),
            "cameras": list(self.cameras),
            "rig": "rig.toml",
            "init_frames": [i for i in self.init_frames],
        }
        for k, v in self.metadata.items():
            take.setdefault(str(k), _toml_value(v))
        doc: dict[str, Any] = {"take": take}
        if self._sync is not None:
            sync = dict(self._sync)
            sync.setdefault("dropped", self._dropped_counts())
            doc["sync"] = sync
        return doc

    def _flush_locked(self) -> None:
        import tomli_w

        if self._sync_file is not None:
            self._sync_file.flush()
            if self.fsync:
                os.fsync(self._sync_file.fileno())
        _atomic_write_bytes(self.path / "take.toml", tomli_w.dumps(self._document()).encode(), fsync=self.fsync)
        self._flushed_frames = self._frames
        self._last_flush = time.monotonic()

    def flush(self) -> None:
        """Rewrite ``take.toml`` now (atomically) and push ``sync.csv`` rows to the disk."""
        with self._lock:
            self._flush_locked()

    def close(self, *, frames: int | None = None) -> None:
        """Finish the take: declare missing frames dropped, write ``take.toml`` a last time.

        Parameters
        ----------
        frames : int, optional
            The final frame count; default one past the highest frame any camera wrote or
            dropped. Every frame below it that a camera lacks is declared dropped.
        """
        if self._closed:
            return
        with self._lock:
            top = max((max(s) + 1 for s in (*self._written.values(), *self._dropped.values()) if s), default=0)
            n = top if frames is None else check_int(frames, name="frames", minimum=0)
            for c in self.cameras:
                for i in range(self._frames, n):
                    if i not in self._written[c] and i not in self._dropped[c]:
                        self._resolve(c, i, "dropped")
            self._advance()
            self._frames = min(self._frames, n) if frames is not None else self._frames
            if self._sync is not None and isinstance(self._sync.get("dropped"), Mapping):
                mine = self._dropped_counts()
                given = {c: int(v) for c, v in self._sync["dropped"].items()}
                if given != mine:
                    raise TakeError(f"{self.path}: [sync] dropped {given} disagrees with the frames missing on disk {mine}")
            self._flush_locked()
            if self._sync_file is not None:
                self._sync_file.close()
                self._sync_file = None
            self._closed = True

    def __enter__(self) -> "TakeWriter":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            # keep what was written readable, without raising over the original error
            with self._lock:
                try:
                    self._flush_locked()
                finally:
                    if self._sync_file is not None:
                        self._sync_file.close()
                        self._sync_file = None
                    self._closed = True
