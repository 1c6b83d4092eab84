"""V4L2 cameras (USB/UVC webcams, capture cards) through linuxpy, OpenCV as fallback.

linuxpy (``pip install linuxpy==0.25.0``, pinned: the tests fake the kernel by patching
linuxpy's private ioctl / open / mmap / select entry points, as linuxpy's own tests
do) drives the device: ``VIDIOC_S_FMT``, ``S_PARM`` for the rate, ``mmap`` streaming
buffers (a ``VideoCapture`` buffer pool of ``n_buffers``; each buffer is copied out and
re-queued at once), ``select`` for the fetch timeout. A frame's id is the kernel's
32-bit ``sequence`` counter (``v4l2seq``; gaps = frames the driver dropped), its
device timestamp the kernel's capture time (CLOCK_MONOTONIC for UVC, so comparable to
the host clock) and its host timestamp ``time.monotonic_ns()`` at dequeue. Pixel formats
YUYV, MJPG, RGB24 and GREY are converted to RGB8 (or Mono8) with OpenCV.

Without linuxpy, ``backend='opencv'`` uses ``cv2.VideoCapture(path, cv2.CAP_V4L2)``:
no sequence numbers (ids count the frames read, so drops go unseen) and host
timestamps only.

No V4L2 device exists on the project's build machines (and vivid / v4l2loopback
cannot be loaded there): the linuxpy path is tested against a faked kernel only.
"""

from __future__ import annotations

import errno
import os
import stat
import time
from typing import Any

import cv2
import numpy as np

from toolkit.checks import check_choice, check_int, check_nonnegative

from .protocol import BackendUnavailable, DeviceBase, Frame, TriggerNotSupported, frame_id_gap

__all__ = ["V4L2Camera", "linuxpy_video"]

_INSTALL = "V4L2 through linuxpy is not available: pip install linuxpy==0.25.0 (or pass backend='opencv')"


def linuxpy_video() -> Any:
    """The ``linuxpy.video.device`` module, or BackendUnavailable with the install hint."""
    try:
        import linuxpy.video.device as vd
    except ImportError as exc:
        raise BackendUnavailable(f"{_INSTALL} ({exc})") from None
    return vd


_FOURCC = {"YUYV": "YUYV", "MJPG": "MJPG", "RGB24": "RGB3", "GREY": "GREY"}


def _check_device_node(path: str) -> None:
    """Refuse an existing ``path`` that is no character device (a file, a folder): it is not
    opened, and the message says so rather than the ioctl's "Inappropriate ioctl for device".
    A path that does not exist is left to the opening, which names it."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return
    if not stat.S_ISCHR(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a regular file" if stat.S_ISREG(mode) else "not a character device"
        raise ValueError(f"v4l2: {path} is not a video device ({kind}; expected a capture device such as /dev/video0)")


class V4L2Camera(DeviceBase):
    """A V4L2 capture device behind :class:`ingest.devices.protocol.Device`.

    Parameters
    ----------
    path : str
        ``/dev/videoN``.
    fps : float, optional
        Frame rate to ask for [1/s].
    size : (int, int), optional
        ``(width, height)`` [px] to ask for.
    pixel_format : {'RGB8', 'Mono8'}
        Output format.
    fourcc : {'YUYV', 'MJPG', 'RGB24', 'GREY'}, optional
        Format to ask the device for (default: YUYV when ``size`` is given, else the device's).
    n_buffers : int
        Kernel streaming buffers.
    backend : {'linuxpy', 'opencv'}
    name : str, optional
        Default ``videoN``.
    """

    frame_id_style = "v4l2seq"

    def __init__(self, path: str, *, fps: float | None = None, size: tuple[int, int] | None = None,
                 pixel_format: str = "RGB8", fourcc: str | None = None, n_buffers: int = 4,
                 backend: str = "linuxpy", name: str | None = None) -> None:
        if not isinstance(path, str) or not path:
            raise ValueError(f"path must be a device path like /dev/video0, got {path!r}")
        self.path = path
        self.backend = check_choice(backend, ("linuxpy", "opencv"), name="backend")
        if self.backend == "linuxpy":
            self._vd = linuxpy_video()
        self.fps = fps
        self._want_size = size
        self._format = check_choice(pixel_format, ("RGB8", "Mono8"), name="pixel_format")
        self._fourcc = None if fourcc is None else check_choice(fourcc, tuple(_FOURCC), name="fourcc")
        self.n_buffers = check_int(n_buffers, name="n_buffers", minimum=1)
        self.name = name or os.path.basename(path)
        self._dev: Any = None
        self._cap: Any = None
        self._cv: Any = None
        self._size = (0, 0)
        self._running = False
        self._dev_fourcc = ""
        self._reset_counts()
        self._last_seq: int | None = None
        self._n_read = 0

    # -- protocol -----------------------------------------------------------------
    @property
    def device_pixel_format(self) -> str:
        """The device's pixel format (e.g. ``YUYV``)."""
        return self._dev_fourcc

    def open(self) -> None:
        if self._dev is not None or self._cv is not None:
            return
        if self.backend == "opencv":
            self._open_opencv()
            return
        vd = self._vd
        _check_device_node(self.path)
        dev = vd.Device(self.path)
        try:
            dev.open()
        except OSError as exc:
            raise ValueError(f"v4l2: cannot open {self.path}: {exc.strerror or exc}") from None
        try:
            if self._want_size is not None or self._fourcc is not None:
                fmt = dev.get_format(vd.BufferType.VIDEO_CAPTURE)
                w, h = self._want_size or (fmt.width, fmt.height)
                dev.set_format(vd.BufferType.VIDEO_CAPTURE, int(w), int(h), _FOURCC[self._fourcc or "YUYV"])
            if self.fps is not None:
                dev.set_fps(vd.BufferType.VIDEO_CAPTURE, float(self.fps))
            fmt = dev.get_format(vd.BufferType.VIDEO_CAPTURE)
            self._size = (int(fmt.width), int(fmt.height))
            self._dev_fourcc = vd.PixelFormat(fmt.pixel_format).name
            if self._dev_fourcc not in ("YUYV", "MJPEG", "RGB24", "GREY"):
                raise ValueError(f"v4l2: {self.path} delivers {self._dev_fourcc}; studiocap reads YUYV, MJPG, RGB24, GREY")
            if self.fps is None:
                self.fps = float(dev.get_fps(vd.BufferType.VIDEO_CAPTURE))
        except OSError as exc:
            dev.close()
            if exc.errno == errno.ENOTTY:  # a character device, but no V4L2 one (/dev/null, a tty)
                raise ValueError(f"v4l2: {self.path} is not a video device (it answers no V4L2 query; "
                                 "expected a capture device such as /dev/video0)") from None
            raise ValueError(f"v4l2: {self.path}: {exc.strerror or exc}") from None
        except BaseException:
            dev.close()
            raise
        self._dev = dev

    def _open_opencv(self) -> None:
        _check_device_node(self.path)
        cap = cv2.VideoCapture(self.path, cv2.CAP_V4L2)
        if not cap.isOpened():
            raise ValueError(f"v4l2: OpenCV cannot open {self.path} (no such V4L2 device?)")
        if self._want_size is not None:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, int(self._want_size[0]))
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, int(self._want_size[1]))
        if self.fps is not None:
            cap.set(cv2.CAP_PROP_FPS, float(self.fps))
        self._size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        self.fps = self.fps or float(cap.get(cv2.CAP_PROP_FPS) or 30.0)
        self._dev_fourcc = "opencv"
        self._cv = cap

    def close(self) -> None:
        self.stop()
        if self._dev is not None:
            self._dev.close()
            self._dev = None
        if self._cv is not None:
            self._cv.release()
            self._cv = None

    def start(self) -> None:
        if self._dev is None and self._cv is None:
            raise RuntimeError(f"{self.name}: open the device (use it as a context manager) before start()")
        if self._running:
            return
        self._reset_counts()
        self._last_seq = None
        self._n_read = 0
        if self._dev is not None:
            self._cap = self._vd.VideoCapture(self._dev, size=self.n_buffers)
            self._cap.open()  # REQBUFS, mmap, QBUF all, STREAMON
        self._running = True

    def stop(self) -> None:
        if self._running and self._cap is not None:
            self._cap.close()  # STREAMOFF, unmap, free
            self._cap = None
        self._running = False

    def trigger(self) -> None:
        raise TriggerNotSupported(f"{self.name}: V4L2 devices have no software trigger")

    # -- frames -------------------------------------------------------------------
    def _convert(self, data: Any) -> np.ndarray | None:
        w, h = self._size
        buf = np.frombuffer(data, dtype=np.uint8)
        f = self._dev_fourcc
        if f == "YUYV":
            if buf.size < w * h * 2:
                return None
            rgb = cv2.cvtColor(buf[: w * h * 2].reshape(h, w, 2), cv2.COLOR_YUV2RGB_YUYV)
        elif f == "MJPEG":
            bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR)
            if bgr is None or bgr.shape[:2] != (h, w):
                return None
            rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        elif f == "RGB24":
            if buf.size < w * h * 3:
                return None
            rgb = buf[: w * h * 3].reshape(h, w, 3).copy()
        else:  # GREY
            if buf.size < w * h:
                return None
            grey = buf[: w * h].reshape(h, w).copy()
            return grey if self._format == "Mono8" else cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if self._format == "Mono8" else rgb

    def _read(self, timeout_s: float) -> Frame | None:
        if not self._running:
            raise RuntimeError(f"{self.name}: start() the stream before fetch()")
        if self._cv is not None:
            return self._read_opencv()
        ready, _, _ = self._dev.io.select.select((self._dev,), (), (), timeout_s)
        if not ready:
            return None
        frame = self._cap.buffer.raw_read()  # DQBUF, copy out, QBUF
        host = time.monotonic_ns()
        seq = int(frame.frame_nb) % (1 << 32)
        ts = frame.buff.timestamp
        dev_ns = int(ts.secs) * 1_000_000_000 + int(ts.usecs) * 1000 if (ts.secs or ts.usecs) else None
        img = self._convert(frame.data)
        error = bool(int(frame.buff.flags) & int(self._vd.BufferFlag.ERROR))
        status = "complete" if img is not None and not error else "incomplete"
        if img is None:
            w, h = self._size
            img = np.zeros((h, w, 3) if self._format == "RGB8" else (h, w), np.uint8)
        if self._last_seq is not None:
            g = frame_id_gap(self._last_seq, seq, "v4l2seq")
            if 1 < g < (1 << 31):
                self._counts["missing"] += g - 1
        self._last_seq = seq
        self._counts["completed" if status == "complete" else "failures"] += 1
        return Frame(self.name, img, seq, dev_ns, host, status)

    def _read_opencv(self) -> Frame | None:
        ok, bgr = self._cv.read()
        host = time.monotonic_ns()
        if not ok:
            return None
        img = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY if self._format == "Mono8" else cv2.COLOR_BGR2RGB)
        seq = self._n_read % (1 << 32)
        self._n_read += 1
        self._counts["completed"] += 1
        return Frame(self.name, img, seq, None, host, "complete")

    def fetch(self, timeout_s: float) -> Frame:
        t = check_nonnegative(timeout_s, name="timeout_s")
        f = self._read(t)
        if f is None:
            raise TimeoutError(f"{self.name}: no frame within {t:g} s")
        return f

    def try_fetch(self) -> Frame | None:
        return self._read(0.0)

    def __repr__(self) -> str:
        return f"V4L2Camera({self.path!r}, {self.backend}, {self._size[0]}x{self._size[1]} {self._dev_fourcc})"
