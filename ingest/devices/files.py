"""Recorded footage behind the device protocol: image sequences and video files.

- :class:`ImageFolderCamera`: a folder of images, each file's frame the number in its
  name (``frame_id`` = number - first number, style ``u64``; a missing number is an id
  gap, which the synchronizer records as a drop), no device timestamps.
- :class:`VideoFileCamera`: a video file read with :class:`toolkit.fileio.VideoReader`
  (PyAV where installed, else OpenCV); ``frame_id`` = frame number, the device
  timestamp is the frame's presentation time [ns] from the start of the stream.

Folders are scanned by :func:`toolkit.fileio.scan_footage` (cameras in natural order,
``c2`` before ``c10``; the image and video extensions of :mod:`toolkit.fileio`).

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
from toolkit.fileio import (
    IMAGE_EXTENSIONS,
    VIDEO_EXTENSIONS,
    VideoReader,
    align_footage,
    read_image,
    scan_footage,
    scan_image_folder,
)

from .protocol import DeviceBase, EndOfStream, Frame, TriggerNotSupported
from .clock import Clock, RealClock

__all__ = ["ImageFolderCamera", "VideoFileCamera", "open_folder_devices", "IMAGE_SUFFIXES", "VIDEO_SUFFIXES"]

IMAGE_SUFFIXES = IMAGE_EXTENSIONS  # the names this module exported before toolkit.fileio
VIDEO_SUFFIXES = VIDEO_EXTENSIONS


class _FileCamera(DeviceBase):
    frame_id_style = "u64"
    #: Recorded footage: its frame ids are frame numbers on one numbering for all cameras
    #: of a footage folder (the recorder syncs them by id, :class:`~ingest.sync.Synchronizer`
    #: ``align='id'``), and it ends (:attr:`footage_frames`).
    footage = True

    @property
    def footage_frames(self) -> int | None:
        """Frames the footage spans (the last frame id + 1); None where unknown."""
        return None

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

    def _frame_id(self, index: int) -> int:
        return index  # the index-th frame delivered; image folders map it to the file's number

    def _due_ns(self) -> int:
        return self._t0 + int(round(self._frame_id(self._index) * 1e9 / self.fps))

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
        f = Frame(self.name, img, self._frame_id(self._index), device_ns, self.clock.now_ns(), status)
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
    """A folder of images as a camera: the file numbered ``first + n`` is frame n.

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
    first : int, optional
        The file number of frame 0 (default the folder's smallest number); cameras of
        one footage folder share the smallest number of all (:func:`open_folder_devices`).

    Notes
    -----
    A number missing in the folder is an id gap (a dropped frame). An unreadable file or one whose size differs from the first image's is delivered
    as an ``'incomplete'`` frame (counted in ``failures``), so it is recorded as a drop.
    """

    def __init__(self, folder: str | os.PathLike, *, name: str | None = None, fps: float = 25.0,
                 pixel_format: str = "RGB8", pace: bool = False, clock: Clock | None = None,
                 first: int | None = None) -> None:
        self.folder = Path(os.fspath(folder))
        if not self.folder.is_dir():
            raise ValueError(f"{self.folder}: no such image folder")
        numbers = scan_image_folder(self.folder)
        if not numbers:
            raise ValueError(f"{self.folder}: no images ({', '.join(IMAGE_EXTENSIONS)})")
        self.files = list(numbers.values())
        self.numbers = list(numbers)
        self.first = self.numbers[0] if first is None else int(first)
        if self.first > self.numbers[0]:
            raise ValueError(f"first must be <= the folder's smallest frame number {self.numbers[0]}, got {first}")
        self.gaps = align_footage({"": numbers}).gaps[""]
        super().__init__(name or self.folder.name, fps=fps, pixel_format=pixel_format, pace=pace, clock=clock)

    def __len__(self) -> int:
        return len(self.files)

    @property
    def footage_frames(self) -> int | None:
        return self.numbers[-1] - self.first + 1

    def open(self) -> None:
        if not self._open:
            first = read_image(self.files[0])
            self._size = (first.shape[1], first.shape[0])
            self._open = True

    def _frame_id(self, index: int) -> int:
        return self.numbers[min(index, len(self.numbers) - 1)] - self.first + max(0, index - len(self.numbers) + 1)

    def close(self) -> None:
        self.stop()
        self._open = False

    def _rewind(self) -> None:
        pass  # files are read by index: nothing to rewind

    def _read(self, index: int) -> tuple[np.ndarray | None, int | None] | None:
        if index >= len(self.files):
            return None
        try:
            rgb = read_image(self.files[index])
        except ValueError:
            return None, None
        if (rgb.shape[1], rgb.shape[0]) != self._size:
            return None, None
        return rgb, None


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
        check_choice(reader, ("auto", "av", "opencv"), name="reader")
        self._video = VideoReader(self.path, reader=reader)
        self.reader = self._video.reader
        self._size = self._video.size
        self._stream_fps = self._video.fps
        self._frames: Any = None
        super().__init__(name or self.path.stem, fps=fps or self._stream_fps or 25.0, pixel_format=pixel_format,
                         pace=pace, clock=clock)

    def open(self) -> None:
        self._open = True

    @property
    def footage_frames(self) -> int | None:
        return self._video.frame_count or None  # the container's count (0: it does not say)

    def close(self) -> None:
        self.stop()
        self._release()
        self._open = False

    def _release(self) -> None:
        if self._frames is not None:
            self._frames.close()  # closes the container or capture
        self._frames = None

    def _rewind(self) -> None:
        self._release()
        self._frames = self._video.frames()

    def _read(self, index: int) -> tuple[np.ndarray | None, int | None] | None:
        try:
            return next(self._frames)
        except StopIteration:
            return None


def open_folder_devices(folder: str | os.PathLike, *, fps: float | None = None, pace: bool = True,
                        clock: Clock | None = None) -> list[_FileCamera]:
    """One camera per ``<cam>/`` image folder and per ``<cam>.mp4`` (etc.) video in ``folder``.

    Cameras come in natural order of their names (``c2`` before ``c10``); the image
    folders share one frame numbering (the smallest file number of any is frame 0).
    """
    root = Path(os.fspath(folder))
    found = scan_footage(root)  # natural order: c2 before c10
    first = align_footage({k: v for k, v in found.items() if v.kind == "images"}, where=root).first
    out: list[_FileCamera] = []
    for f in found.values():
        if f.kind == "images":
            out.append(ImageFolderCamera(f.path, fps=fps or 25.0, pace=pace, clock=clock, first=first))
        else:
            out.append(VideoFileCamera(f.path, fps=fps, pace=pace, clock=clock))
    if not out:
        raise ValueError(f"{root}: no camera folders of images or video files")
    return out
