"""The device protocol every camera back-end implements, and the frames it returns.

One small surface in the spirit of harvesters (``ImageAcquirer`` → ``Buffer``): a
device is a context manager (open on enter, close on exit) that is ``start``-ed and
``stop``-ped; ``fetch(timeout_s)`` returns the next :class:`Frame` or raises
``TimeoutError``; ``try_fetch()`` returns ``None`` instead. A frame may hold a buffer of
the device's pool: use it as a context manager (or call :meth:`Frame.release`) to
re-queue the buffer, exactly as harvesters' ``with ia.fetch() as buffer:``. A frame
that is never released starves the pool and the device counts *underruns* (frames it
had to throw away for lack of a buffer), as a real GigE stream does.

Frame ids come in three styles, handled by :func:`frame_id_advance` and
:func:`frame_id_gap`:

``"gev16"``
    GigE Vision 1.x block ids: 16 bit, 1 .. 65535, wrapping 65535 → 1; 0 is invalid.
``"u64"``
    64-bit counters (GigE Vision 2, USB3 Vision, GenTL): no wrap in practice.
``"v4l2seq"``
    The V4L2 kernel's 32-bit ``sequence`` counter, from 0, wrapping 2**32 - 1 → 0.

Timestamps are integer nanoseconds; ``device_timestamp_ns`` is the camera's own clock
(None where a back-end has none), ``host_timestamp_ns`` the host's monotonic clock at
arrival.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from toolkit.checks import check_choice, check_int

__all__ = [
    "FRAME_ID_STYLES",
    "FRAME_STATUSES",
    "Frame",
    "Counters",
    "Device",
    "DeviceBase",
    "BufferPool",
    "EndOfStream",
    "BackendUnavailable",
    "TriggerNotSupported",
    "frame_id_advance",
    "frame_id_gap",
    "check_frame_id",
]

FRAME_ID_STYLES = ("gev16", "u64", "v4l2seq")
FRAME_STATUSES = ("complete", "incomplete")
_GEV16_SPAN = 65535  # valid ids 1..65535
_V4L2_SPAN = 1 << 32
_U64_SPAN = 1 << 64


class EndOfStream(EOFError):
    """A finite source (a file, a folder of images) has no more frames."""


class BackendUnavailable(ValueError):
    """A back-end whose system or Python dependency is missing; the message says what to install."""


class TriggerNotSupported(ValueError):
    """``trigger()`` on a device (or in a mode) that has no software trigger (a user's request the device cannot honour)."""


def check_frame_id(frame_id: int, style: str, *, name: str = "frame_id") -> int:
    """Check that ``frame_id`` is a valid id of ``style`` (see the module docstring)."""
    check_choice(style, FRAME_ID_STYLES, name="style")
    if style == "gev16":
        return check_int(frame_id, name=name, minimum=1, maximum=_GEV16_SPAN)
    if style == "v4l2seq":
        return check_int(frame_id, name=name, minimum=0, maximum=_V4L2_SPAN - 1)
    return check_int(frame_id, name=name, minimum=0, maximum=_U64_SPAN - 1)


def frame_id_advance(frame_id: int, style: str, n: int = 1) -> int:
    """The id ``n`` frames after ``frame_id`` in ``style``, wrapping as the style does.

    Examples: ``frame_id_advance(65535, "gev16") == 1``, ``frame_id_advance(2**32 - 1,
    "v4l2seq") == 0``.
    """
    fid = check_frame_id(frame_id, style)
    n = check_int(n, name="n", minimum=0)
    if style == "gev16":
        return (fid - 1 + n) % _GEV16_SPAN + 1
    if style == "v4l2seq":
        return (fid + n) % _V4L2_SPAN
    return (fid + n) % _U64_SPAN


def frame_id_gap(previous: int, current: int, style: str) -> int:
    """How many ids ``current`` is ahead of ``previous``, modulo the style's wrap.

    1 means consecutive, 0 a duplicate, ``k > 1`` that ``k - 1`` frames are missing in
    between. An id that went *back* by a little (a reordered frame) comes out as a
    value near the wrap span; :func:`frame_id_delta` tells the two apart.
    """
    a = check_frame_id(previous, style, name="previous")
    b = check_frame_id(current, style, name="current")
    if style == "gev16":
        return (b - a) % _GEV16_SPAN
    if style == "v4l2seq":
        return (b - a) % _V4L2_SPAN
    return (b - a) % _U64_SPAN


def frame_id_span(style: str) -> int:
    """Number of distinct ids of ``style`` (the wrap period)."""
    check_choice(style, FRAME_ID_STYLES, name="style")
    return {"gev16": _GEV16_SPAN, "v4l2seq": _V4L2_SPAN, "u64": _U64_SPAN}[style]


def frame_id_delta(previous: int, current: int, style: str) -> int:
    """Signed id difference ``current - previous`` taken the short way round the wrap.

    In ``(-span / 2, span / 2]``: ``frame_id_delta(65535, 1, "gev16") == 1``,
    ``frame_id_delta(5, 4, "u64") == -1`` (a frame that arrived late).
    """
    span = frame_id_span(style)
    g = frame_id_gap(previous, current, style)
    return g - span if g > span // 2 else g


__all__ += ["frame_id_span", "frame_id_delta"]


class Counters(NamedTuple):
    """A device's stream counters since ``start`` (names as Aravis' stream statistics).

    Attributes
    ----------
    completed : int
        Frames delivered complete.
    failures : int
        Frames delivered incomplete (missing packets, bad transfer).
    underruns : int
        Frames the device threw away because no buffer of the pool was free.
    missing : int
        Frames the device knows were lost (gaps in its own frame ids), underruns included.
    """

    completed: int = 0
    failures: int = 0
    underruns: int = 0
    missing: int = 0


@dataclass(eq=False)
class Frame:
    """One image from one camera.

    Attributes
    ----------
    camera : str
        The device's name.
    image : (h, w, 3) uint8 RGB or (h, w) uint8 Mono8
        The pixels; may be a buffer of the device's pool, valid until :meth:`release`.
    frame_id : int
        The device's frame id (style: the device's ``frame_id_style``).
    device_timestamp_ns : int or None
        The camera's clock at exposure [ns]; None if the device has no clock.
    host_timestamp_ns : int
        The host's monotonic clock when the frame arrived [ns].
    status : {'complete', 'incomplete'}
        ``'incomplete'`` for a frame with missing data (its pixels are not to be trusted).
    """

    camera: str
    image: np.ndarray
    frame_id: int
    device_timestamp_ns: int | None
    host_timestamp_ns: int
    status: str = "complete"
    _release: Callable[[], None] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        check_choice(self.status, FRAME_STATUSES, name="status")

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    def release(self) -> None:
        """Give the image buffer back to the device's pool (idempotent)."""
        rel, self._release = self._release, None
        if rel is not None:
            rel()

    def detach(self) -> "Frame":
        """A copy that owns its pixels, and release this frame's buffer."""
        out = Frame(self.camera, np.array(self.image, copy=True), self.frame_id, self.device_timestamp_ns,
                    self.host_timestamp_ns, self.status)
        self.release()
        return out

    def __enter__(self) -> "Frame":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.release()


class BufferPool:
    """A fixed set of preallocated image buffers (bounded memory, no per-frame allocation).

    Parameters
    ----------
    n_buffers : int
        Number of buffers (>= 1).
    shape : tuple of int
        Shape of each buffer, e.g. ``(h, w, 3)``.
    dtype : numpy dtype, default uint8
    """

    def __init__(self, n_buffers: int, shape: tuple[int, ...], dtype: Any = np.uint8) -> None:
        n = check_int(n_buffers, name="n_buffers", minimum=1)
        self.shape = tuple(int(s) for s in shape)
        self._free = [np.empty(self.shape, dtype) for _ in range(n)]
        self._ids = {id(b) for b in self._free}
        self.n_buffers = n
        self._lock = threading.Lock()

    @property
    def n_free(self) -> int:
        return len(self._free)

    def acquire(self) -> np.ndarray | None:
        """A free buffer, or None when every buffer is in use (an underrun)."""
        with self._lock:
            return self._free.pop() if self._free else None

    def release(self, buf: np.ndarray) -> None:
        """Return ``buf`` (one of this pool's buffers) to the pool."""
        if id(buf) not in self._ids:
            raise ValueError("buf is not a buffer of this pool")
        with self._lock:
            if any(b is buf for b in self._free):
                raise ValueError("buf was released twice")
            self._free.append(buf)

    def frame_release(self, buf: np.ndarray) -> Callable[[], None]:
        """A callback for :class:`Frame` that releases ``buf``."""
        return lambda: self.release(buf)


class DeviceBase:
    """Plumbing shared by the back-ends: the context manager, ``size``,
    ``pixel_format`` and the stream counters kept in ``self._counts``.

    A subclass sets ``self._size`` and ``self._format`` and implements ``open``,
    ``close``, ``start``, ``stop``, ``fetch``, ``try_fetch`` and ``trigger``; it calls
    :meth:`_reset_counts` when a stream starts.
    """

    _size: tuple[int, int] = (0, 0)
    _format: str = "RGB8"
    _counts: dict[str, int]

    def _reset_counts(self) -> None:
        self._counts = dict.fromkeys(Counters._fields, 0)

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` [px] of the images."""
        return self._size

    @property
    def pixel_format(self) -> str:
        return self._format

    @property
    def counters(self) -> Counters:
        return Counters(**self._counts)

    def open(self) -> None:  # pragma: no cover - every back-end overrides it
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - every back-end overrides it
        raise NotImplementedError

    def __enter__(self) -> Any:
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


@runtime_checkable
class Device(Protocol):
    """What every camera back-end implements (simulated, files, Aravis, GenTL, V4L2).

    Attributes
    ----------
    name : str
        The camera's name (becomes its folder name in a recorded take unless a rig says otherwise).
    frame_id_style : {'gev16', 'u64', 'v4l2seq'}
    size : (int, int)
        ``(width, height)`` [px] of the images.
    pixel_format : {'RGB8', 'Mono8'}
    counters : Counters
        Stream counters since :meth:`start`.
    """

    name: str
    frame_id_style: str

    @property
    def size(self) -> tuple[int, int]: ...

    @property
    def pixel_format(self) -> str: ...

    @property
    def counters(self) -> Counters: ...

    def open(self) -> None: ...

    def close(self) -> None: ...

    def __enter__(self) -> "Device": ...

    def __exit__(self, *exc: Any) -> None: ...

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def fetch(self, timeout_s: float) -> Frame: ...

    def try_fetch(self) -> Frame | None: ...

    def trigger(self) -> None: ...
