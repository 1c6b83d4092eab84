"""Tests of ingest.devices.v4l2 against a faked kernel.

No V4L2 device exists on this machine (and vivid / v4l2loopback cannot be loaded), so
the real linuxpy code path (Device, VideoCapture, MemoryMap: QUERYCAP, S_FMT, S_PARM,
REQBUFS, QUERYBUF, mmap, QBUF, STREAMON, select, DQBUF) runs against a fake kernel that
patches linuxpy's private entry points, as linuxpy's own tests do (linuxpy pinned at
0.25.0 for that reason).
"""

from __future__ import annotations

import errno
import os
from contextlib import ExitStack
from unittest import mock

import cv2
import numpy as np
import pytest

linuxpy = pytest.importorskip("linuxpy", reason="linuxpy is not installed (pip install linuxpy==0.25.0)")
from linuxpy.video import raw  # noqa: E402

from ingest.devices.protocol import Device, TriggerNotSupported  # noqa: E402
from ingest.devices.v4l2 import V4L2Camera  # noqa: E402

W, H = 16, 8


def yuyv_of(rgb: np.ndarray) -> bytes:
    """YUYV (YUY2) bytes of an RGB image, as a UVC camera sends them."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_YUY2).tobytes()


class FakeMap:
    def __init__(self, size: int) -> None:
        self.data = bytearray(size)

    def __getitem__(self, item):
        return bytes(self.data[item])

    def __len__(self) -> int:
        return len(self.data)

    def close(self) -> None:
        pass


class FakeKernel:
    """A V4L2 capture device: frames = list of (sequence, (secs, usecs), payload bytes, flags)."""

    def __init__(self, frames, *, width=W, height=H, fourcc=raw.PixelFormat.YUYV) -> None:
        self.frames = list(frames)
        self.width, self.height, self.fourcc = width, height, fourcc
        self.fps = (1, 30)
        self.maps: dict[int, FakeMap] = {}
        self.queued: list[int] = []
        self.streaming = False
        self.calls: list[int] = []
        self.fd = 4242

    @property
    def sizeimage(self) -> int:
        return self.width * self.height * 2

    def __enter__(self):
        self.stack = ExitStack()
        for target, new in (("linuxpy.ioctl.fcntl.ioctl", self.ioctl), ("linuxpy.io.open", self.open),
                            ("linuxpy.video.device.mmap.mmap", self.mmap),
                            ("linuxpy.device.os.get_blocking", lambda fd: False),
                            ("linuxpy.io.IO.select", self)):
            self.stack.enter_context(mock.patch(target, new))
        return self

    def __exit__(self, *exc):
        self.stack.close()

    def open(self, filename, mode, buffering=-1, opener=None):
        if os.fspath(filename) != "/dev/video7":
            raise FileNotFoundError(errno.ENOENT, "No such file or directory", filename)
        f = mock.Mock()
        f.fileno.return_value = self.fd
        f.closed = False
        return f

    def mmap(self, fd, length, offset=0):
        m = FakeMap(length)
        self.maps[offset // max(1, self.sizeimage)] = m
        return m

    def select(self, readers, writers, other, timeout=None):  # IO.select.select
        return (readers if (self.streaming and self.frames and self.queued) else []), [], []

    def ioctl(self, fd, ioc, arg):  # noqa: C901 - one branch per request
        self.calls.append(ioc)
        if ioc == raw.IOC.QUERYCAP:
            arg.driver, arg.card, arg.bus_info = b"fake", b"fake camera", b"fake:usb"
            arg.version = 6 << 16
            arg.capabilities = arg.device_caps = raw.Capability.STREAMING | raw.Capability.VIDEO_CAPTURE
        elif ioc == raw.IOC.QUERY_EXT_CTRL:
            raise OSError(errno.EINVAL, "no controls")
        elif ioc == raw.IOC.G_FMT:
            arg.fmt.pix.width, arg.fmt.pix.height = self.width, self.height
            arg.fmt.pix.pixelformat = self.fourcc
            arg.fmt.pix.sizeimage = self.sizeimage
            arg.fmt.pix.bytesperline = self.width * 2
        elif ioc == raw.IOC.S_FMT:
            self.width, self.height = arg.fmt.pix.width, arg.fmt.pix.height
            self.fourcc = arg.fmt.pix.pixelformat
        elif ioc == raw.IOC.G_PARM:
            arg.parm.capture.timeperframe.numerator, arg.parm.capture.timeperframe.denominator = self.fps
        elif ioc == raw.IOC.S_PARM:
            self.fps = (arg.parm.capture.timeperframe.numerator, arg.parm.capture.timeperframe.denominator)
        elif ioc == raw.IOC.REQBUFS:
            if arg.count == 0:
                self.maps.clear()
                self.queued.clear()
        elif ioc == raw.IOC.QUERYBUF:
            arg.length = self.sizeimage
            arg.m.offset = arg.index * self.sizeimage
        elif ioc == raw.IOC.QBUF:
            self.queued.append(arg.index)
        elif ioc == raw.IOC.DQBUF:
            if not self.frames or not self.queued:
                raise OSError(errno.EAGAIN, "no buffer ready")
            seq, (secs, usecs), payload, flags = self.frames.pop(0)
            idx = self.queued.pop(0)
            self.maps[idx].data[: len(payload)] = payload
            arg.index, arg.bytesused, arg.sequence, arg.flags = idx, len(payload), seq, flags
            arg.timestamp.secs, arg.timestamp.usecs = secs, usecs
        elif ioc == raw.IOC.STREAMON:
            self.streaming = True
        elif ioc == raw.IOC.STREAMOFF:
            self.streaming = False
        else:
            raise OSError(errno.EINVAL, f"fake kernel: unsupported ioctl {ioc}")
        return 0


def rgb_frame(k: int) -> np.ndarray:
    img = np.zeros((H, W, 3), np.uint8)
    img[:, :, 0] = 40 + 10 * k  # flat colours survive YUYV's chroma subsampling
    img[:, :, 1] = 128
    img[:, :, 2] = 200
    return img


def test_linuxpy_capture_through_fake_kernel():
    # sequence numbers wrap at 2**32 and skip one frame (a driver drop)
    seqs = [2**32 - 2, 2**32 - 1, 1, 2]
    frames = [(s, (100 + i, 250_000), yuyv_of(rgb_frame(i)), 0) for i, s in enumerate(seqs)]
    with FakeKernel(frames) as k:
        cam = V4L2Camera("/dev/video7", size=(W, H), fps=25)
        assert isinstance(cam, Device)
        with cam:
            assert cam.size == (W, H) and cam.device_pixel_format == "YUYV" and cam.fps == 25.0
            assert k.fps == (1, 25)
            cam.start()
            assert k.streaming and len(k.queued) == 4
            got = [cam.fetch(1.0) for _ in range(4)]
            with pytest.raises(TimeoutError, match="video7: no frame within 0.1 s"):
                cam.fetch(0.1)
            assert cam.try_fetch() is None
            c = cam.counters
            with pytest.raises(TriggerNotSupported, match="no software trigger"):
                cam.trigger()
        assert not k.streaming  # STREAMOFF on close
    assert [f.frame_id for f in got] == seqs
    assert got[0].device_timestamp_ns == 100 * 10**9 + 250_000 * 1000
    assert all(f.status == "complete" and f.image.shape == (H, W, 3) for f in got)
    for i, f in enumerate(got):
        np.testing.assert_allclose(f.image.astype(int), rgb_frame(i).astype(int), atol=3)
    assert c.completed == 4 and c.missing == 1  # 2**32-1 -> 1 skips sequence 0
    assert raw.IOC.REQBUFS in k.calls and raw.IOC.STREAMON in k.calls


def test_error_flag_and_short_buffer_are_incomplete():
    frames = [(0, (1, 0), yuyv_of(rgb_frame(0)), int(raw.BufferFlag.ERROR)), (1, (1, 40_000), b"\x00" * 10, 0)]
    with FakeKernel(frames):
        with V4L2Camera("/dev/video7", pixel_format="Mono8") as cam:
            cam.start()
            a, b = cam.fetch(1), cam.fetch(1)
    assert a.status == "incomplete" and b.status == "incomplete" and b.image.shape == (H, W)
    assert cam.counters.failures == 2


def test_missing_device_is_a_clear_error():
    with FakeKernel([]):
        with pytest.raises(ValueError, match="v4l2: cannot open /dev/video3"):
            V4L2Camera("/dev/video3").open()


@pytest.mark.parametrize("backend", ["linuxpy", "opencv"])
def test_a_file_or_folder_is_not_a_video_device(tmp_path, backend):
    f = tmp_path / "passwd"
    f.write_text("root:x:0:0\n")
    with pytest.raises(ValueError, match=rf"v4l2: {f} is not a video device \(a regular file; expected a capture "
                                         r"device such as /dev/video0\)"):
        V4L2Camera(str(f), backend=backend).open()
    with pytest.raises(ValueError, match=rf"v4l2: {tmp_path} is not a video device \(a folder"):
        V4L2Camera(str(tmp_path), backend=backend).open()


@pytest.mark.skipif(not os.path.exists("/dev/null"), reason="no /dev/null")
def test_a_character_device_without_v4l2_is_not_a_video_device():
    # the real kernel: /dev/null opens, and its first V4L2 ioctl fails with ENOTTY
    with pytest.raises(ValueError, match=r"v4l2: /dev/null is not a video device \(it answers no V4L2 query"):
        V4L2Camera("/dev/null").open()


def test_bad_arguments():
    with pytest.raises(ValueError, match="path must be a device path"):
        V4L2Camera("")
    with pytest.raises(ValueError, match="backend must be one of"):
        V4L2Camera("/dev/video0", backend="gstreamer")
    with pytest.raises(ValueError, match="fourcc must be one of"):
        V4L2Camera("/dev/video0", fourcc="H264")
    cam = V4L2Camera("/dev/video0")
    with pytest.raises(RuntimeError, match="open the device"):
        cam.start()


@pytest.mark.skipif(any(p.startswith("video") for p in os.listdir("/dev")), reason="a real V4L2 device exists here")
def test_opencv_fallback_reports_missing_device():
    # the fallback reader on this machine: no /dev/video*, so opening must fail clearly
    with pytest.raises(ValueError, match="OpenCV cannot open /dev/video0"):
        V4L2Camera("/dev/video0", backend="opencv").open()
