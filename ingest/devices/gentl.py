"""GenTL producers (``.cti`` files) through harvesters.

Needs ``pip install harvesters genicam`` (the ``gentl`` extra); without them the
constructors raise :class:`~ingest.devices.protocol.BackendUnavailable`. Tested with
the sample producer that the genicam wheel ships (``viky.cti`` beside
``genicam/__init__.py``): 3 devices, up to 800x800, RGBa8 / Mono8, no trigger, no
timestamps (``device_timestamp_ns`` is None; the host timestamp is taken at fetch).

One :class:`harvesters.core.Harvester` per producer file is shared by the devices of
:func:`open_gentl_devices` and reset when the last one closes. Buffers follow
harvesters' discipline: the pixels are copied out inside ``with ia.fetch() as b:``, so
the buffer is re-queued at once. Frame ids are GenTL's 64-bit ids (``u64``); gaps in
them are the frames the producer dropped (viky drops at high rates).
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

import numpy as np

from toolkit.checks import check_choice, check_int, check_nonnegative

from .protocol import BackendUnavailable, DeviceBase, Frame, TriggerNotSupported, frame_id_gap

__all__ = ["GenTLCamera", "open_gentl_devices", "sample_producer_path"]

_INSTALL = "GenTL is not available: pip install harvesters genicam"


def _harvester_class() -> Any:
    try:
        from harvesters.core import Harvester
    except ImportError as exc:
        raise BackendUnavailable(f"{_INSTALL} ({exc})") from None
    return Harvester


def sample_producer_path() -> str:
    """Path of the sample GenTL producer shipped in the genicam wheel (``viky.cti``)."""
    try:
        import genicam
    except ImportError as exc:
        raise BackendUnavailable(f"{_INSTALL} ({exc})") from None
    return os.path.join(os.path.dirname(genicam.__file__), "viky.cti")


class _Producer:
    """A Harvester on one .cti file, shared by its devices (reference counted)."""

    def __init__(self, cti: str) -> None:
        if not os.path.isfile(cti):
            raise ValueError(f"{cti}: no such GenTL producer (.cti) file")
        self.cti = cti
        self._h: Any = None
        self._users = 0
        self._lock = threading.Lock()

    def acquire(self) -> Any:
        with self._lock:
            if self._h is None:
                h = _harvester_class()()
                h.add_file(self.cti)
                h.update()
                self._h = h
            self._users += 1
            return self._h

    def release(self) -> None:
        with self._lock:
            self._users -= 1
            if self._users <= 0 and self._h is not None:
                self._h.reset()
                self._h = None
                self._users = 0

    def device_ids(self) -> list[str]:
        h = self.acquire()
        try:
            return [str(d.id_) for d in h.device_info_list]
        finally:
            self.release()


class GenTLCamera(DeviceBase):
    """A GenTL device behind :class:`ingest.devices.protocol.Device`.

    Parameters
    ----------
    producer : str or _Producer
        The ``.cti`` path (or a shared producer from :func:`open_gentl_devices`).
    index : int
        Device index in the producer's list.
    fps : float, optional
        ``AcquisitionFrameRate`` to set [1/s], where the device has it.
    size : (int, int), optional
        ``(width, height)`` [px] to set.
    pixel_format : {'RGB8', 'Mono8'}
        Output format; RGBa8 devices are read as RGB8 (alpha dropped).
    n_buffers : int
    name : str, optional
    """

    frame_id_style = "u64"

    def __init__(self, producer: str | _Producer, index: int = 0, *, fps: float | None = None,
                 size: tuple[int, int] | None = None, pixel_format: str = "RGB8", n_buffers: int = 8,
                 name: str | None = None) -> None:
        _harvester_class()
        self._producer = producer if isinstance(producer, _Producer) else _Producer(os.fspath(producer))
        self.index = check_int(index, name="index", minimum=0)
        self.fps = fps
        self._want_size = size
        self._format = check_choice(pixel_format, ("RGB8", "Mono8"), name="pixel_format")
        self.n_buffers = check_int(n_buffers, name="n_buffers", minimum=1)
        self.name = name or f"gentl{self.index}"
        self._ia: Any = None
        self._size = (0, 0)
        self._running = False
        self._reset_counts()
        self._last_id: int | None = None

    def open(self) -> None:
        if self._ia is not None:
            return
        h = self._producer.acquire()
        try:
            n = len(h.device_info_list)
            if self.index >= n:
                raise ValueError(f"{self._producer.cti}: no GenTL device {self.index} (the producer has {n})")
            ia = h.create(self.index)
            nm = ia.remote_device.node_map
            if self._want_size is not None:
                w, hh = (int(s) for s in self._want_size)
                nm.Width.value, nm.Height.value = w, hh
            fmts = tuple(nm.PixelFormat.symbolics)
            want = "Mono8" if self._format == "Mono8" else ("RGB8" if "RGB8" in fmts else "RGBa8")
            if want not in fmts:
                raise ValueError(f"gentl device {self.index}: pixel formats {fmts} lack {want}")
            nm.PixelFormat.value = want
            if self.fps is not None and hasattr(nm, "AcquisitionFrameRate"):
                nm.AcquisitionFrameRate.value = float(self.fps)
            elif self.fps is None and hasattr(nm, "AcquisitionFrameRate"):
                self.fps = float(nm.AcquisitionFrameRate.value)
            self._size = (int(nm.Width.value), int(nm.Height.value))
            ia.num_buffers = self.n_buffers
        except ValueError:
            self._producer.release()
            raise
        except Exception as exc:  # genicam's OutOfRange and friends: a user's bad setting
            self._producer.release()
            raise ValueError(f"gentl device {self.index}: {' '.join(str(exc).split())}") from None
        self._ia = ia

    def close(self) -> None:
        if self._ia is None:
            return
        self.stop()
        self._ia.destroy()
        self._ia = None
        self._producer.release()

    def start(self) -> None:
        if self._ia is None:
            raise RuntimeError(f"{self.name}: open the device (use it as a context manager) before start()")
        if not self._running:
            self._reset_counts()
            self._last_id = None
            self._ia.start()
            self._running = True

    def stop(self) -> None:
        if self._running:
            self._ia.stop()
            self._running = False

    def trigger(self) -> None:
        raise TriggerNotSupported(f"{self.name}: this GenTL back-end has no software trigger")

    def _convert(self, buffer: Any) -> tuple[int, np.ndarray, str]:
        comp = buffer.payload.components[0]
        w, h = int(comp.width), int(comp.height)
        ch = int(round(comp.num_components_per_pixel)) or 1
        data = np.asarray(comp.data)
        complete = data.size >= w * h * ch
        img = np.zeros((h, w, 3) if self._format == "RGB8" else (h, w), np.uint8)
        if complete:
            px = data[: w * h * ch].reshape(h, w, ch) if ch > 1 else data[: w * h].reshape(h, w)
            if self._format == "Mono8":
                img = np.array(px if px.ndim == 2 else px[..., 0], dtype=np.uint8, copy=True)
            else:
                img = np.array(px[..., :3] if px.ndim == 3 else np.repeat(px[..., None], 3, axis=2), np.uint8, copy=True)
        return int(buffer.frame_id), img, "complete" if complete else "incomplete"

    def _fetch(self, timeout_s: float) -> Frame | None:
        if not self._running:
            raise RuntimeError(f"{self.name}: start() the stream before fetch()")
        try:
            buffer = self._ia.try_fetch(timeout=timeout_s) if timeout_s > 0 else self._ia.try_fetch(timeout=1e-4)
        except Exception as exc:  # the producer's own errors
            raise RuntimeError(f"{self.name}: fetch failed: {exc}") from None
        if buffer is None:
            return None
        with buffer:  # re-queued on exit
            fid, img, status = self._convert(buffer)
        host = time.monotonic_ns()
        if self._last_id is not None:
            g = frame_id_gap(self._last_id, fid, "u64")
            if 1 < g < (1 << 63):
                self._counts["missing"] += g - 1
        self._last_id = fid
        self._counts["completed" if status == "complete" else "failures"] += 1
        return Frame(self.name, img, fid, None, host, status)

    def fetch(self, timeout_s: float) -> Frame:
        t = check_nonnegative(timeout_s, name="timeout_s")
        f = self._fetch(max(t, 1e-4))
        if f is None:
            raise TimeoutError(f"{self.name}: no frame within {t:g} s")
        return f

    def try_fetch(self) -> Frame | None:
        return self._fetch(0.0)

    def __repr__(self) -> str:
        return f"GenTLCamera({self._producer.cti!r}, {self.index}, {self._size[0]}x{self._size[1]} {self._format})"


def open_gentl_devices(cti: str, *, fps: float | None = None, size: tuple[int, int] | None = None,
                       pixel_format: str = "RGB8", indices: list[int] | None = None) -> list[GenTLCamera]:
    """Every device of the producer ``cti`` (or those at ``indices``), not yet opened."""
    _harvester_class()
    prod = _Producer(os.fspath(cti))
    ids = prod.device_ids()
    if not ids:
        raise ValueError(f"{cti}: the GenTL producer lists no device")
    idx = list(range(len(ids))) if indices is None else list(indices)
    return [GenTLCamera(prod, i, fps=fps, size=size, pixel_format=pixel_format, name=f"gentl{i}") for i in idx]
