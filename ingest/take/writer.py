"""Writing a take folder incrementally: :class:`TakeWriter` (``docs/FORMATS.md``, paper Sect. 4).

The recorder and the importer write takes through it. The writer keeps ``take.toml``
current while it writes (``frames`` is the number of complete frame sets so far, every
camera's frame either written or declared dropped), rewriting it atomically
(:func:`toolkit.fileio.atomic_write`), and writes each image to a temporary name renamed
into place, so that a recording killed at any instant leaves a take readable up to its
last complete frame set.

Replacing a take (``overwrite=True``) writes the new take into a hidden sibling folder
and swaps it in at :meth:`TakeWriter.close` (:class:`toolkit.fileio.replace_folder`):
no file of the old take survives beside the new one, links in the old take are deleted,
never followed, and a crash before the end leaves the old take as it was.

Images in memory are RGB ``(h, w, 3)`` uint8 (a Mono8 camera may hand ``(h, w)`` uint8;
it is stored as a single-channel PNG and read back as grey RGB); masks ``(h, w)`` bool.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from toolkit.camera import Rig
from toolkit.rig_file import write_rig
from toolkit.checks import (
    check_camera_name,
    check_fps,
    check_image_mask,
    check_int,
    image_content_problem,
    mask_content_problem,
)
from toolkit.fileio import OutputLock, atomic_write, png_params, replace_folder, write_toml

from .format import TAKE_FORMAT, TakeError, encode_mask, format_sync_rows, frame_file_name, frame_index, toml_value

__all__ = ["TakeWriter", "interrupted_take_note", "trim_to_complete_frames"]


def trim_to_complete_frames(path: str | os.PathLike) -> int:
    """Remove a cut-short take's image and mask files of frames beyond its ``take.toml``.

    An import interrupted by Ctrl-C or SIGTERM writes camera by camera, so earlier cameras
    hold frames that later ones never reached; ``take.toml``'s ``frames`` counts the frame
    sets complete in every camera. Removing the files beyond it leaves a take that reads
    (and passes the layout check) as those complete sets. Only regular files and links
    directly inside ``images/<cam>/`` and ``masks/<cam>/`` are removed; no link is followed.

    Parameters
    ----------
    path : path-like
        The take folder.

    Returns
    -------
    int
        The number of files removed (0 when there is no readable ``take.toml``).
    """
    import tomllib

    p = Path(os.fspath(path))
    try:
        frames = int(tomllib.loads((p / "take.toml").read_text("utf-8"))["take"]["frames"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0
    removed = 0
    for kind in ("images", "masks"):
        top = p / kind
        if top.is_symlink() or not top.is_dir():
            continue
        for cam in top.iterdir():
            if cam.is_symlink() or not cam.is_dir():
                continue
            for f in cam.iterdir():
                k = frame_index(f.name)
                if k is not None and k >= frames and (f.is_symlink() or f.is_file()):
                    f.unlink()
                    removed += 1
    return removed


def interrupted_take_note(path: str | os.PathLike, *, had_take: bool = False) -> str:
    """One line saying what a writer interrupted by Ctrl-C or SIGTERM left at ``path``.

    A new take keeps its complete frame sets (``take.toml``'s ``frames``); with none
    complete nothing is kept. A take being replaced (``had_take``: one was there before
    an ``--overwrite``) stays as it was: the new one is discarded.
    """
    import tomllib

    p = Path(os.fspath(path))
    toml = p / "take.toml"
    if had_take:
        return f"{p}: the take that was there is unchanged (the new one was discarded)"
    if not toml.is_file():
        return f"{p}: nothing was kept (no frame set was complete)"
    try:
        frames = int(tomllib.loads(toml.read_text("utf-8"))["take"]["frames"])
    except (OSError, ValueError, KeyError, TypeError):
        return f"{p}: what was finished is there (see its take.toml)"
    return f"{p} keeps the {frames} complete frame set(s) imported so far (take.toml)"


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
        Frame rate [1/s], in [0.1, 1000] (:func:`toolkit.checks.check_fps`).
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
        Replace a take already at ``path``: the new take is written into a hidden
        sibling folder and swapped in whole at :meth:`close` (until then, and after a
        crash, the old take stays as it was; an exception inside ``with`` keeps it).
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
        self.fps = check_fps(fps, name="fps")
        if cameras is not None:
            cameras = list(cameras)
            unknown = [c for c in cameras if c not in rig.names]
            if unknown or not cameras:
                raise ValueError(f"cameras must be a non-empty subset of the rig's cameras {rig.names}, got {cameras!r}")
            rig = rig.subset(cameras)
        for c in rig.names:
            check_camera_name(c, name="rig camera name")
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
        self.final_path = Path(os.fspath(path))
        self.path = self.final_path
        if self.final_path.is_symlink():
            raise TakeError(f"{self.path}: is a symbolic link; give the real folder of the take")
        # one writer per take: a second recorder or importer into this folder refuses
        self._output_lock = OutputLock(self.final_path, what="take").acquire()
        try:
            self._created = not os.path.lexists(self.final_path)
            self._replacing: replace_folder | None = None
            if os.path.lexists(self.final_path / "take.toml"):
                if not overwrite:
                    raise TakeError(f"{self.path}: a take already exists there (replace it with overwrite=True, or --overwrite)")
                # the new take is written beside the old one and swapped in at close()
                self._replacing = replace_folder(self.final_path)
                self.path = self._replacing.staging
            for c in self.cameras:
                (self.path / "images" / c).mkdir(parents=True, exist_ok=True)
            write_rig(rig, self.path / "rig.toml")
        except BaseException:
            self._output_lock.release()
            raise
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
        # per camera and problem ("all black", "saturated", ...), the frames whose image or
        # mask has it: what the user is told at the end (content_warnings)
        self._content: dict[str, dict[str, list[int]]] = {c: {} for c in self.cameras}
        self._masks_written: dict[str, int] = {c: 0 for c in self.cameras}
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
        params = (png_params(level=self.png_compression) if self.image_ext == ".png"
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
        atomic_write(path, data, fsync=self.fsync)
        problem = image_content_problem(rgb)
        with self._lock:
            self._resolve(cam, frame, "written")
            if problem is not None:
                self._content[cam].setdefault(f"images {problem}", []).append(frame)
            self._advance()
        return path

    def write_encoded(self, cam: str, frame: int, data: bytes) -> Path:
        """Write an image already encoded by :meth:`encode_image` (for encoder processes)."""
        self._check_open()
        frame = check_int(frame, name="frame", minimum=0)
        self._check_cam(cam)
        path = self.path / "images" / cam / frame_file_name(frame, self.image_ext)
        atomic_write(path, bytes(data), fsync=self.fsync)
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
        atomic_write(path, encode_mask(m), fsync=self.fsync)
        problem = mask_content_problem(m)
        with self._lock:
            self._masks_written[cam] += 1
            if problem is not None:
                self._content[cam].setdefault(f"masks {problem}", []).append(frame)
        return path

    def content_warnings(self) -> list[str]:
        """What a user should be told about the content written so far, one line per
        camera and problem: images all black, saturated or uniform, masks all
        foreground or all background, in at least half of the camera's frames."""
        out = []
        with self._lock:
            for c in self.cameras:
                for what, frames in self._content[c].items():
                    n = self._masks_written[c] if what.startswith("masks") else len(self._written[c])
                    if frames and 2 * len(frames) >= n:
                        fr = sorted(frames)
                        out.append(f"camera {c!r}: {what} in {len(fr)} of its {n} frames "
                                   f"({', '.join(map(str, fr[:5]))}{', ...' if len(fr) > 5 else ''})")
        return out

    def write_background(self, cam: str, rgb: Any) -> Path:
        """Write the clean plate of ``cam`` (``(h, w, 3)`` uint8 RGB) as ``background/<cam>.png``."""
        self._check_open()
        data = cv2.imencode(".png", self._bgr_checked(rgb, cam), png_params())[1].tobytes()
        d = self.path / "background"
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{cam}.png"
        atomic_write(path, data, fsync=self.fsync)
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
                    self._sync_file.write(format_sync_rows([], header=True))
            self._sync_file.write(format_sync_rows(checked))

    def set_sync_summary(self, summary: Mapping[str, Any]) -> None:
        """Set the ``[sync]`` table of ``take.toml`` (written at the next flush).

        If ``summary`` has no ``dropped`` table the writer fills it with its own count
        of frames each camera dropped below ``frames``; a given one must agree with it at
        :meth:`close`.
        """
        if not isinstance(summary, Mapping):
            raise TypeError(f"summary must be a mapping, got {type(summary).__name__}")
        with self._lock:
            self._sync = toml_value(dict(summary))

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
            take.setdefault(str(k), toml_value(v))
        doc: dict[str, Any] = {"take": take}
        if self._sync is not None:
            sync = dict(self._sync)
            sync.setdefault("dropped", self._dropped_counts())
            doc["sync"] = sync
        return doc

    def _flush_locked(self) -> None:
        if self._sync_file is not None:
            self._sync_file.flush()
            if self.fsync:
                os.fsync(self._sync_file.fileno())
        write_toml(self.path / "take.toml", self._document(), fsync=self.fsync)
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
            try:
                if self._replacing is not None:  # the new take is whole: swap it in
                    self._replacing.commit()
                    self.path = self.final_path
            finally:
                self._output_lock.release()

    def abort(self) -> None:
        """Give the take up: delete what this writer wrote (a replaced take stays as it was).

        For a recording that ended before its first frame set. A folder the writer
        created is removed; in a folder that existed only the take's own files go.
        """
        if self._closed and self._replacing is None:
            raise ValueError(f"{self.path}: the take is already closed")
        with self._lock:
            if self._sync_file is not None:
                self._sync_file.close()
                self._sync_file = None
            self._closed = True
            try:
                self._abort_files()
            finally:
                self._output_lock.release()

    def _abort_files(self) -> None:
        """Delete this writer's files (the lock is held; see :meth:`abort`)."""
        if self._replacing is not None:
            self._replacing.abort()
            self.path = self.final_path
            return
        if self._created:
            shutil.rmtree(self.path, ignore_errors=True)
            return
        for name in ("take.toml", "rig.toml", "sync.csv"):
            (self.path / name).unlink(missing_ok=True)
        for sub in ("images", "masks"):
            d = self.path / sub
            for c in self.cameras:
                with contextlib.suppress(OSError):  # only if empty: nothing but this take's own files
                    for f in (d / c).iterdir():
                        if frame_index(f.name) is not None and not f.is_symlink():
                            f.unlink()
                    (d / c).rmdir()
            with contextlib.suppress(OSError):
                d.rmdir()

    def __enter__(self) -> "TakeWriter":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        elif issubclass(exc_type, KeyboardInterrupt) and self._frames == 0 and not self._closed:
            self.abort()  # Ctrl-C before the first complete frame set: nothing worth keeping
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
                    try:
                        if self._replacing is not None:  # replacing failed: the old take stays
                            self._replacing.abort()
                            self.path = self.final_path
                    finally:
                        self._output_lock.release()
