"""GenICam cameras (GigE Vision, USB3 Vision) through Aravis 0.8 and GObject introspection.

Needs the system packages ``gir1.2-aravis-0.8`` (and ``libgirepository1.0-dev``,
``libcairo2-dev`` to build PyGObject) and ``pip install 'pygobject<3.51'`` (3.51+ needs
girepository-2.0, which Debian 12 lacks). Without them :class:`AravisCamera` raises
:class:`~ingest.devices.protocol.BackendUnavailable` saying what to install.

Device ids: an Aravis device id (``Aravis-Fake-GV01``, a serial, ``192.168.0.10``), or
``fake:NAME`` for an in-process fake camera (``Aravis.FakeDevice``; it free-runs and
ignores software trigger; its timestamps are host time). The GigE Vision simulator
``Aravis.GvFakeCamera`` speaks the real protocol over UDP and honours software trigger.

Stream discipline (what users of Aravis trip over most): a pool of ``n_buffers``
buffers is pushed at start; each popped buffer is copied out and pushed back at once,
including failed ones, so the pool never starves; the stream's counters
(``n_completed_buffers``, ``n_failures``, ``n_underruns``, ``n_missing_frames``) are
exposed as :class:`~ingest.devices.protocol.Counters`, ``missing`` being the largest of
Aravis' count, the underruns and the 16-bit frame-id gaps seen here. Frame ids are GigE Vision 1.x
block ids (``gev16``: 1..65535, wrapping to 1). Host timestamps are Aravis' system
timestamps mapped to the monotonic clock of :func:`time.monotonic_ns`.
"""

from __future__ import annotations

import re
import threading
import time
from typing import Any

import numpy as np

from toolkit.checks import check_choice, check_int, check_nonnegative

from .protocol import BackendUnavailable, Counters, DeviceBase, Frame, TriggerNotSupported, frame_id_gap

__all__ = ["AravisCamera", "aravis_module", "list_aravis_devices"]

_INSTALL = ("Aravis is not available: install the system packages gir1.2-aravis-0.8 libgirepository1.0-dev "
            "libcairo2-dev and then pip install 'pygobject<3.51'")


def aravis_module() -> Any:
    """The ``gi.repository.Aravis`` module, or BackendUnavailable with the install hint."""
    try:
        import gi

        gi.require_version("Aravis", "0.8")
        from gi.repository import Aravis
    except (ImportError, ValueError) as exc:
        raise BackendUnavailable(f"{_INSTALL} ({exc})") from None
    return Aravis


def list_aravis_devices() -> list[str]:
    """Ids of the Aravis devices found now (fake interface included if enabled)."""
    Aravis = aravis_module()
    Aravis.update_device_list()
    return [Aravis.get_device_id(i) for i in range(Aravis.get_n_devices())]


def _safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "cam"


class AravisCamera(DeviceBase):
    """An Aravis camera behind :class:`ingest.devices.protocol.Device`.

    Parameters
    ----------
    device_id : str
        Aravis device id, or ``fake:NAME`` for an in-process fake camera.
    fps : float, optional
        Frame rate to set [1/s] (free run).
    size : (int, int), optional
        ``(width, height)`` [px] of the region to set (from the sensor's top left).
    pixel_format : {'Mono8', 'RGB8'}, optional
        Pixel format to set (default: the camera's, which must be one of these).
    trigger : {'free', 'software'}
        ``'software'`` arms ``FrameStart`` on the ``Software`` source; :meth:`trigger` fires it.
    n_buffers : int
        Stream buffers.
    name : str, optional
        Name of the camera (default: from the id).
    """

    frame_id_style = "gev16"

    def __init__(self, device_id: str, *, fps: float | None = None, size: tuple[int, int] | None = None,
                 pixel_format: str | None = None, trigger: str = "free", n_buffers: int = 16,
                 name: str | None = None) -> None:
        if not isinstance(device_id, str) or not device_id:
            raise ValueError(f"device_id must be a non-empty string, got {device_id!r}")
        self.Aravis = aravis_module()
        self.device_id = device_id
        self.name = name or _safe_name(device_id.split(":", 1)[1] if device_id.startswith("fake:") else device_id)
        self.fps = fps
        self._want_size = size
        self._want_format = None if pixel_format is None else check_choice(pixel_format, ("Mono8", "RGB8"), name="pixel_format")
        self.trigger_mode = check_choice(trigger, ("free", "software"), name="trigger")
        self.n_buffers = check_int(n_buffers, name="n_buffers", minimum=1)
        self._cam: Any = None
        self._stream: Any = None
        self._running = False
        self._last_id: int | None = None
        self._gaps = 0
        self._lock = threading.Lock()
        self._size = (0, 0)
        self._format = ""
        self._clock_offset_ns = 0
        self._info_names: set[str] = set()

    # -- protocol -----------------------------------------------------------------
    def open(self) -> None:
        if self._cam is not None:
            return
        A = self.Aravis
        try:
            if self.device_id.startswith("fake:"):
                A.enable_interface("Fake")
                cam = A.Camera.new_with_device(A.FakeDevice.new(self.device_id[5:]))
            else:
                cam = A.Camera.new(self.device_id)
        except Exception as exc:  # GLib.Error: the message names the device
            raise ValueError(f"aravis: cannot open camera {self.device_id!r}: {exc}") from None
        if cam is None:
            raise ValueError(f"aravis: no camera {self.device_id!r} (found: {list_aravis_devices()})")
        try:
            if self._want_format is not None:
                cam.set_pixel_format_from_string(self._want_format)
            if self._want_size is not None:
                w, h = (int(s) for s in self._want_size)
                cam.set_region(0, 0, w, h)
            if self.fps is not None:
                cam.set_frame_rate(float(self.fps))
            if self.trigger_mode == "software":
                if not cam.is_software_trigger_supported():
                    raise TriggerNotSupported(f"aravis: camera {self.device_id!r} has no software trigger")
                cam.set_trigger("Software")
        except TriggerNotSupported:
            raise
        except Exception as exc:
            raise ValueError(f"aravis: camera {self.device_id!r} refused the settings: {exc}") from None
        fmt = cam.get_pixel_format_as_string()
        if fmt not in ("Mono8", "RGB8"):
            raise ValueError(f"aravis: camera {self.device_id!r} delivers {fmt}; studiocap records Mono8 or RGB8 "
                             f"(pass pixel_format)")
        region = cam.get_region()
        self._size = (int(region.width), int(region.height))
        self._format = fmt
        if self.fps is None:
            self.fps = float(cam.get_frame_rate())
        self._cam = cam

    def close(self) -> None:
        self.stop()
        self._stream = None
        self._cam = None

    @property
    def camera(self) -> Any:
        """The underlying ``Aravis.Camera`` (None when closed)."""
        return self._cam

    def _info(self, key: str) -> int:
        if self._stream is None or key not in self._info_names:
            return 0  # the fake stream lacks some statistics; asking logs a CRITICAL
        try:
            return int(self._stream.get_info_uint64_by_name(key))
        except Exception:  # the fake stream lacks some statistics
            return 0

    @property
    def counters(self) -> Counters:
        under = self._info("n_underruns")
        # the fake cameras do not advance their ids for a frame lost to an underrun, a GigE
        # camera does: the largest of the three counts is what is surely missing
        return Counters(self._info("n_completed_buffers"), self._info("n_failures"), under,
                        max(self._info("n_missing_frames"), self._gaps, under))

    def start(self) -> None:
        if self._cam is None:
            raise RuntimeError(f"{self.name}: open the camera (use it as a context manager) before start()")
        if self._running:
            return
        A = self.Aravis
        self._stream = self._cam.create_stream(None, None)
        self._info_names = {self._stream.get_info_name(i) for i in range(self._stream.get_n_infos())}
        payload = self._cam.get_payload()
        for _ in range(self.n_buffers):
            self._stream.push_buffer(A.Buffer.new_allocate(payload))
        self._last_id = None
        self._gaps = 0
        # Aravis' system timestamps are CLOCK_REALTIME: map them to the monotonic clock
        self._clock_offset_ns = time.time_ns() - time.monotonic_ns()
        self._cam.start_acquisition()
        self._running = True

    def stop(self) -> None:
        if self._running and self._cam is not None:
            self._cam.stop_acquisition()
        self._running = False

    def trigger(self) -> None:
        if self.trigger_mode != "software":
            raise TriggerNotSupported(f"{self.name}: trigger() needs trigger='software'")
        if not self._running:
            raise RuntimeError(f"{self.name}: start() the stream before trigger()")
        self._cam.software_trigger()

    def _pop(self, timeout_us: int) -> Frame | None:
        if not self._running:
            raise RuntimeError(f"{self.name}: start() the stream before fetch()")
        A = self.Aravis
        buf = self._stream.timeout_pop_buffer(timeout_us) if timeout_us > 0 else self._stream.try_pop_buffer()
        if buf is None:
            return None
        try:
            status = buf.get_status()
            fid = int(buf.get_frame_id())
            if status == A.BufferStatus.SUCCESS:
                w, h = int(buf.get_image_width()), int(buf.get_image_height())
                data = np.frombuffer(buf.get_image_data(), dtype=np.uint8)  # gi hands a copy: safe to re-queue
                img = data[: w * h * (3 if self._format == "RGB8" else 1)]
                img = img.reshape((h, w, 3) if self._format == "RGB8" else (h, w))
                state = "complete"
            else:
                w, h = self._size
                img = np.zeros((h, w, 3) if self._format == "RGB8" else (h, w), np.uint8)
                state = "incomplete"
            dev_ts = int(buf.get_timestamp()) or None
            host_ts = int(buf.get_system_timestamp()) - self._clock_offset_ns
        finally:
            self._stream.push_buffer(buf)  # always re-queue, failed buffers included
        if 1 <= fid <= 65535:
            with self._lock:
                if self._last_id is not None:
                    g = frame_id_gap(self._last_id, fid, "gev16")
                    if 1 < g < 32768:
                        self._gaps += g - 1
                    if 0 < g < 32768:
                        self._last_id = fid
                else:
                    self._last_id = fid
        else:
            fid = 65535 if self._last_id is None else self._last_id  # 0 is invalid in GigE Vision: keep order
            state = "incomplete"
        return Frame(self.name, img, fid, dev_ts, host_ts, state)

    def fetch(self, timeout_s: float) -> Frame:
        t = check_nonnegative(timeout_s, name="timeout_s")
        f = self._pop(max(1, int(t * 1e6)))
        if f is None:
            raise TimeoutError(f"{self.name}: no frame within {t:g} s")
        return f

    def try_fetch(self) -> Frame | None:
        return self._pop(0)

    def __repr__(self) -> str:
        return f"AravisCamera({self.device_id!r}, {self._size[0]}x{self._size[1]} {self._format})"
