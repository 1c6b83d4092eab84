"""Recorded footage behind the device protocol: image sequences and video files.

- :class:`ImageFolderCamera`: a folder of images, the n-th file in name order is the
  n-th frame (``frame_id`` = n, style ``u64``), no device timestamps.
- :class:`VideoFileCamera`: a video file read with PyAV (``pip install av``) or,
  without it, OpenCV's ``VideoCapture``; ``frame_id`` = frame number, the device
  timestamp is the frame's presentation time [ns] from the start of the stream.

Both are finite: past the last frame ``fetch`` raises
:class:`~ingest.devices.protocol.EndOfStream` and ``try_fetch`` returns None. With
``pace=True`` they deliver frames at ``fps`` on their clock, like a camera replaying
the footage (so that recording from files exercises the same timing as live cameras);
otherwise as fast as they are asked. Images come out RGB ``(h, w, 3)`` uint8 (or
``(h, w)`` for ``pixel_format='Mono8'``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from toolkit.checks import check_choice, check_nonnegative, check_positive

from .protocol import DeviceBase, EndOfStream, Frame, TriggerNotSupported
from .simulated import Clock, RealClock

__all__ = ["ImageFolderCamera", "VideoFileCamera", "open_folder_devices", "IMAGE_SUFFIXES", "VIDEO_SUFFIXES"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".webm")


class _FileCamera(DeviceBase):
    frame_id_style = "u64"

    def __init__(self, name: str, *, fps: float, pixel_format: str, pace: bool, clock: Clock | None) -> None:
        self.name = name
        self.fps = check_positive(fps, name="fps")
        self._format = check_choice(pixel_format, ("RGB8", "Mono8"), name="pixel_format")
        self.pace = bool(pace)
        self.clock: Clock = clock if clock is not None else RealClock()
        self._open = False
        self._running = False
        self._index = 0
        self._t0 = 0
        self._reset_counts()
        self._size = getattr(self, "_size", (0, 0))  # a subclass may have probed it already

    def start(self) -> None:
        if not self._open:
            raise RuntimeError(f"{self.name}: open the source (use it as a context manager) before start()")
        self._rewind()
        self._index = 0
        self._t0 = self.clock.now_ns()
        self._reset_counts()
        self._running = True

    def stop(self) -> None:
        self._running = False

    def trigger(self) -> None:
        raise TriggerNotSupported(f"{self.name}: recorded footage has no trigger")

    def _due_ns(self) -> int:
        return self._t0 + int(round(self._index * 1e9 / self.fps))

    def _to_format(self, rgb: np.ndarray) -> np.ndarray:
        if self._format == "Mono8":
            return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        return rgb

    def _next(self, wait_until_ns: int | None) -> Frame | None:
        if not self._running:
            raise RuntimeError(f"{self.name}: start() the stream before fetch()")
        if self.pace:
            due = self._due_ns()
            if self.clock.now_ns() < due:
                if wait_until_ns is None or wait_until_ns < due:
                    if wait_until_ns is not None:
                        self.clock.sleep_until(wait_until_ns)
                    return None
                self.clock.sleep_until(due)
        got = self._read(self._index)
        if got is None:
            raise EndOfStream(f"{self.name}: end of the footage after {self._index} frames")
        rgb, device_ns = got
        if rgb is None:
            w, h = self._size
            img = np.zeros((h, w, 3) if self._format == "RGB8" else (h, w), np.uint8)
            status = "incomplete"
            self._counts["failures"] += 1
        else:
            img, status = self._to_format(rgb), "complete"
            self._counts["completed"] += 1
        f = Frame(self.name, img, self._index, device_ns, self.clock.now_ns(), status)
        self._index += 1
        return f

    def fetch(self, timeout_s: float) -> Frame:
        t = check_nonnegative(timeout_s, name="timeout_s")
        f = self._next(self.clock.now_ns() + int(round(t * 1e9)))
        if f is None:
            raise TimeoutError(f"{self.name}: no frame within {t:g} s")
        return f

    def try_fetch(self) -> Frame | None:
        try:
            return self._next(None)
        except EndOfStream:
            return None

    # subclasses
    def _rewind(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _read(self, index: int) -> tuple[np.ndarray | None, int | None] | None:  # pragma: no cover - abstract
        raise NotImplementedError


class ImageFolderCamera(_FileCamera):
    """A folder of images as a camera: the n-th file (name order) is frame n.

    Parameters
    ----------
    folder : path-like
    name : str, optional
        Default: the folder's name.
    fps : float
        Frame rate for pacing and for the take [1/s].
    pixel_format : {'RGB8', 'Mono8'}
    pace : bool
        Deliver at ``fps`` on ``clock`` (default False: as fast as asked).
    clock : Clock, optional

    Notes
    -----
    An unreadable file or one whose size differs from the first image's is delivered
    as an ``'incomplete'`` frame (counted in ``failures``), so it is recorded as a drop.
    """

    def __init__(self, folder: str | os.PathLike, *, name: str | None = None, fps: float = 25.0,
                 pixel_format: str = "RGB8", pace: bool = False, clock: Clock | None = None) -> None:
        self.folder = Path(os.fspath(folder))
        if not self.folder.is_dir():
            raise ValueError(f"{self.folder}: no such image folder")
        self.files = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
                            and not p.name.startswith("."))
        if not self.files:
            raise ValueError(f"{self.folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
        super().__init__(name or self.folder.name, fps=fps, pixel_format=pixel_format, pace=pace, clock=clock)

    def __len__(self) -> int:
        return len(self.files)

    def open(self) -> None:
        if not self._open:
            first = cv2.imread(str(self.files[0]), cv2.IMREAD_COLOR)
            if first is None:
                raise ValueError(f"{self.files[0]}: unreadable image")
            self._size = (first.shape[1], first.shape[0])
            self._open = True

    def close(self) -> None:
        self.stop()
        self._open = False

    def _rewind(self) -> None:
        pass  # files are read by index: nothing to rewind

    def _read(self, index: int) -> tuple[np.ndarray | None, int | None] | None:
        if index >= len(self.files):
            return None
        bgr = cv2.imread(str(self.files[index]), cv2.IMREAD_COLOR)
        if bgr is None or (bgr.shape[1], bgr.shape[0]) != self._size:
            return None, None
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), None


class VideoFileCamera(_FileCamera):
    """A video file as a camera (PyAV if installed, else OpenCV).

    Parameters
    ----------
    path : path-like
    name : str, optional
        Default: the file's stem.
    fps : float, optional
        Default: the stream's average rate.
    pixel_format : {'RGB8', 'Mono8'}
    pace : bool
    clock : Clock, optional
    reader : {'auto', 'av', 'opencv'}
    """

    def __init__(self, path: str | os.PathLike, *, name: str | None = None, fps: float | None = None,
                 pixel_format: str = "RGB8", pace: bool = False, clock: Clock | None = None,
                 reader: str = "auto") -> None:
        self.path = Path(os.fspath(path))
        if not self.path.is_file():
            raise ValueError(f"{self.path}: no such video file")
        self.reader = check_choice(reader, ("auto", "av", "opencv"), name="reader")
        if self.reader == "auto":
            try:
                import av  # noqa: F401

                self.reader = "av"
            except ImportError:
                self.reader = "opencv"
        self._container: Any = None
        self._frames: Any = None
        self._cap: Any = None
        self._stream_fps = 0.0
        self._probe()
        super().__init__(name or self.path.stem, fps=fps or self._stream_fps or 25.0, pixel_format=pixel_format,
                         pace=pace, clock=clock)

    def _probe(self) -> None:
        if self.reader == "av":
            import av

            try:
                with av.open(str(self.path)) as c:
                    s = c.streams.video[0]
                    self._size = (int(s.codec_context.width), int(s.codec_context.height))
                    self._stream_fps = float(s.average_rate or 0)
            except (av.FFmpegError, IndexError) as exc:
                raise ValueError(f"{self.path}: not a readable video: {exc}") from None
        else:
            cap = cv2.VideoCapture(str(self.path))
            if not cap.isOpened():
                raise ValueError(f"{self.path}: not a readable video (OpenCV)")
            self._size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
            self._stream_fps = float(cap.get(cv2.CAP_PROP_FPS) or 0)
            cap.release()

    def open(self) -> None:
        self._open = True

    def close(self) -> None:
        self.stop()
        self._release()
        self._open = False

    def _release(self) -> None:
        if self._container is not None:
            self._container.close()
        if self._cap is not None:
            self._cap.release()
        self._container = self._frames = self._cap = None

    def _rewind(self) -> None:
        self._release()
        if self.reader == "av":
            import av

            self._container = av.open(str(self.path))
            self._frames = self._container.decode(video=0)
        else:
            self._cap = cv2.VideoCapture(str(self.path))

    def _read(self, index: int) -> tuple[np.ndarray | None, int | None] | None:
        if self.reader == "av":
            try:
                fr = next(self._frames)
            except StopIteration:
                return None
            t = None if fr.time is None else int(round(fr.time * 1e9))
            return fr.to_ndarray(format="rgb24"), t
        ok, bgr = self._cap.read()
        if not ok:
            return None
        t = int(round(self._cap.get(cv2.CAP_PROP_POS_MSEC) * 1e6))
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), t


def open_folder_devices(folder: str | os.PathLike, *, fps: float | None = None, pace: bool = True,
                        clock: Clock | None = None) -> list[_FileCamera]:
    """One camera per ``<cam>/`` image folder and per ``<cam>.mp4`` (etc.) video in ``folder``, by name."""
    root = Path(os.fspath(folder))
    if not root.is_dir():
        raise ValueError(f"{root}: no such folder of footage")
    out: list[_FileCamera] = []
    for p in sorted(root.iterdir()):
        if p.is_dir() and any(q.suffix.lower() in IMAGE_SUFFIXES for q in p.iterdir()):
            out.append(ImageFolderCamera(p, fps=fps or 25.0, pace=pace, clock=clock))
        elif p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
            out.append(VideoFileCamera(p, fps=fps, pace=pace, clock=clock))
    if not out:
        raise ValueError(f"{root}: no camera folders of images or video files")
    return out
