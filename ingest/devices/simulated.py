"""A simulated camera driver behind the device protocol (issue 4's driver, used by issue 5).

:class:`SimulatedCamera` behaves like a GigE / USB3 camera on a stream with a buffer
pool: exposures happen on a schedule (free run at a frame rate, on a software trigger,
or on the pulses of a shared hardware :class:`TriggerLine`), each exposure becomes a
frame with a frame id in one of the three styles of :mod:`ingest.devices.protocol`, a
device timestamp from the camera's own drifting, jittering clock and a host timestamp
at arrival (transfer latency plus jitter). Faults are injectable per frame: drops (the
frame never arrives, its id is skipped), incomplete frames, duplicates, reordering and
stalls (nothing arrives for a while, then a burst; frames that find no free buffer are
lost as underruns).

Time comes from an injectable clock (:mod:`ingest.devices.clock`): :class:`VirtualClock`
for tests (``fetch`` advances it instead of sleeping, so tests never sleep) or
:class:`RealClock` for recording.
Frames are made lazily when the consumer polls: an exposure whose arrival time has
passed is turned into a frame then, which is exact for the schedule and timestamps and
only approximates *when* a buffer became free (the pool is checked at poll time).

Pixels come from a source (:mod:`ingest.devices.frame_sources`): :class:`PatternSource`
(a smooth texture shifted per frame, the exposure index as a bar code in the top rows)
or :class:`TakeSource` (the frames of an existing take). This module holds the trigger
line, the faults, the camera and the rig; the clocks and sources are re-exported here.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from toolkit.checks import check_choice, check_int, check_nonnegative, check_positive, check_rng

from .clock import Clock, RealClock, VirtualClock
from .frame_sources import FrameSource, PatternSource, TakeSource, decode_frame_number
from .protocol import (
    DeviceBase,
    FRAME_ID_STYLES,
    BufferPool,
    Frame,
    TriggerNotSupported,
    check_frame_id,
    frame_id_advance,
)

__all__ = [
    "Clock",
    "VirtualClock",
    "RealClock",
    "TriggerLine",
    "Faults",
    "FrameSource",
    "PatternSource",
    "TakeSource",
    "SimulatedCamera",
    "SimulatedRig",
    "decode_frame_number",
    "TRIGGER_MODES",
]

TRIGGER_MODES = ("free", "software", "hardware")


class TriggerLine:
    """A hardware trigger line shared by several cameras: every pulse exposes all of them.

    Parameters
    ----------
    clock : Clock
    period_s : float, optional
        With a period the line pulses by itself every ``period_s`` [s] from
        :meth:`start` (a trigger generator); without one it pulses only on :meth:`pulse`.
    """

    def __init__(self, clock: Clock, *, period_s: float | None = None) -> None:
        self.clock = clock
        self.period_ns = None if period_s is None else int(round(check_positive(period_s, name="period_s") * 1e9))
        self._t0: int | None = None
        self._pulses: list[int] = []
        self._listeners: list[Any] = []
        self._lock = threading.Lock()

    def start(self) -> None:
        """Arm the periodic pulses: the first comes one period from now (no effect if started).

        The delay lets every camera started in the meantime catch the first pulse.
        """
        with self._lock:
            if self._t0 is None:
                self._t0 = self.clock.now_ns() + (self.period_ns or 0)

    def pulse(self) -> int:
        """Pulse the line now; returns the pulse time [ns]."""
        if self.period_ns is not None:
            raise TriggerNotSupported("a periodic trigger line pulses by itself; create it without period_s to pulse by hand")
        t = self.clock.now_ns()
        with self._lock:
            self._pulses.append(t)
        for cam in list(self._listeners):  # wake cameras waiting on a real clock
            cam._notify()
        return t

    def first_index_after(self, t_ns: int) -> int:
        """Index of the first pulse at or after ``t_ns``."""
        if self.period_ns is None:
            with self._lock:
                return next((i for i, p in enumerate(self._pulses) if p >= t_ns), len(self._pulses))
        self.start()
        assert self._t0 is not None
        return max(0, math.ceil((t_ns - self._t0) / self.period_ns))

    def pulse_time(self, index: int) -> int | None:
        """Time [ns] of pulse ``index``, or None if it has not happened (hand pulses) yet."""
        if self.period_ns is None:
            with self._lock:
                return self._pulses[index] if index < len(self._pulses) else None
        self.start()
        assert self._t0 is not None
        return self._t0 + index * self.period_ns


# -- faults ----------------------------------------------------------------------------
def _index_set(x: Any, name: str) -> frozenset[int]:
    try:
        return frozenset(check_int(int(i) if isinstance(i, np.integer) else i, name=name, minimum=0) for i in x)
    except TypeError:
        raise TypeError(f"{name} must be a collection of exposure indices, got {x!r}") from None


@dataclass(frozen=True)
class Faults:
    """Faults to inject, per exposure index (0 = the first exposure after ``start``).

    Each kind is given as a probability per frame and/or an explicit set of indices.

    Attributes
    ----------
    drop, incomplete, duplicate, reorder, stall : float
        Probabilities in [0, 1] per exposure.
    stall_s : float
        Length of a stall [s]: nothing arrives until the stall ends, then the frames
        exposed meanwhile arrive together (those finding no buffer are lost as underruns).
    drop_frames, incomplete_frames, duplicate_frames, reorder_frames, stall_frames : set of int
        Explicit exposure indices.
    """

    drop: float = 0.0
    incomplete: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    stall: float = 0.0
    stall_s: float = 0.2
    drop_frames: frozenset[int] = frozenset()
    incomplete_frames: frozenset[int] = frozenset()
    duplicate_frames: frozenset[int] = frozenset()
    reorder_frames: frozenset[int] = frozenset()
    stall_frames: frozenset[int] = frozenset()

    KINDS = ("drop", "incomplete", "duplicate", "reorder", "stall")

    def __post_init__(self) -> None:
        for k in self.KINDS:
            p = check_nonnegative(getattr(self, k), name=f"faults.{k}")
            if p > 1:
                raise ValueError(f"faults.{k} must be a probability in [0, 1], got {p}")
            object.__setattr__(self, k, p)
            object.__setattr__(self, f"{k}_frames", _index_set(getattr(self, f"{k}_frames"), f"faults.{k}_frames"))
        object.__setattr__(self, "stall_s", check_positive(self.stall_s, name="faults.stall_s"))

    def draw(self, index: int, rng: np.random.Generator) -> frozenset[str]:
        """The faults that hit exposure ``index`` (consumes random numbers only for nonzero probabilities)."""
        hit = set()
        for k in self.KINDS:
            p = getattr(self, k)
            if index in getattr(self, f"{k}_frames") or (p > 0 and rng.random() < p):
                hit.add(k)
        return frozenset(hit)



# -- the camera ------------------------------------------------------------------------
class _Exposure(NamedTuple):
    index: int
    t_ns: int  # true exposure time (the clock's time base)
    arrival_ns: int
    device_ns: int
    faults: frozenset[str]


class SimulatedCamera(DeviceBase):
    """A simulated camera implementing :class:`ingest.devices.protocol.Device`.

    Parameters
    ----------
    name : str
    size : (int, int)
        ``(width, height)`` [px]; ignored if ``source`` is given (its size is used).
    fps : float
        Free-run frame rate [1/s].
    pixel_format : {'RGB8', 'Mono8'}
    source : FrameSource, optional
        Default: a :class:`PatternSource` seeded from ``rng``.
    clock : Clock, optional
        Default :class:`RealClock`; tests pass a :class:`VirtualClock`.
    trigger_mode : {'free', 'software', 'hardware'}
    trigger_line : TriggerLine, optional
        Required for ``'hardware'``.
    frame_id_style : {'gev16', 'u64', 'v4l2seq'}
    first_frame_id : int, optional
        Id of the first frame (default 65400 for gev16 so the wrap comes early, else 0).
    drift_ppm : float
        Device clock rate error [ppm]: ``device = offset + t * (1 + drift_ppm 1e-6) + jitter``.
    clock_offset_ns : int
        Device clock offset [ns].
    timestamp_jitter_ns : float
        Standard deviation of the device timestamp noise [ns].
    latency_ns : int
        Transfer latency from exposure to host arrival [ns].
    host_jitter_ns : float
        Scale of the extra (non-negative) arrival jitter [ns].
    phase_s : float
        Free run: time of the first exposure after ``start`` [s].
    trigger_delay_ns, trigger_jitter_ns : float
        Hardware trigger: fixed delay and jitter (µs-scale) from pulse to exposure [ns].
    software_delay_ns, software_jitter_ns : float
        Software trigger: delay and jitter (ms-scale) from ``trigger()`` to exposure [ns].
    faults : Faults
    n_buffers : int
        Size of the buffer pool.
    max_frames : int, optional
        Stop exposing after this many exposures (the stream then times out).
    rng : Generator, int or None
    """

    def __init__(
        self,
        name: str,
        *,
        size: tuple[int, int] = (64, 48),
        fps: float = 25.0,
        pixel_format: str = "RGB8",
        source: FrameSource | None = None,
        clock: Clock | None = None,
        trigger_mode: str = "free",
        trigger_line: TriggerLine | None = None,
        frame_id_style: str = "gev16",
        first_frame_id: int | None = None,
        drift_ppm: float = 0.0,
        clock_offset_ns: int = 0,
        timestamp_jitter_ns: float = 0.0,
        latency_ns: int = 2_000_000,
        host_jitter_ns: float = 0.0,
        phase_s: float = 0.0,
        trigger_delay_ns: float = 10_000.0,
        trigger_jitter_ns: float = 0.0,
        software_delay_ns: float = 1_000_000.0,
        software_jitter_ns: float = 0.0,
        faults: Faults | None = None,
        n_buffers: int = 16,
        max_frames: int | None = None,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"name must be a non-empty string, got {name!r}")
        self.name = name
        self._format = check_choice(pixel_format, ("RGB8", "Mono8"), name="pixel_format")
        self.fps = check_positive(fps, name="fps")
        self.frame_id_style = check_choice(frame_id_style, FRAME_ID_STYLES, name="frame_id_style")
        if first_frame_id is None:
            first_frame_id = 65400 if frame_id_style == "gev16" else 0
        self.first_frame_id = check_frame_id(first_frame_id, self.frame_id_style, name="first_frame_id")
        self.trigger_mode = check_choice(trigger_mode, TRIGGER_MODES, name="trigger_mode")
        if trigger_mode == "hardware" and not isinstance(trigger_line, TriggerLine):
            raise ValueError("trigger_line must be a TriggerLine for trigger_mode='hardware'")
        self.trigger_line = trigger_line
        self._rng = check_rng(rng)
        channels = 3 if pixel_format == "RGB8" else 1
        if source is None:
            source = PatternSource(size, channels=channels, rng=self._rng.integers(1 << 31))
        if getattr(source, "channels", channels) != channels:
            raise ValueError(f"source gives {source.channels} channel(s) but pixel_format is {pixel_format!r}")
        self.source = source
        self._size = (int(source.size[0]), int(source.size[1]))
        self.clock: Clock = clock if clock is not None else RealClock()
        self.drift_ppm = float(drift_ppm)
        self.clock_offset_ns = int(clock_offset_ns)
        self.timestamp_jitter_ns = check_nonnegative(timestamp_jitter_ns, name="timestamp_jitter_ns")
        self.latency_ns = check_int(int(latency_ns), name="latency_ns", minimum=0)
        self.host_jitter_ns = check_nonnegative(host_jitter_ns, name="host_jitter_ns")
        self.phase_ns = int(round(check_nonnegative(phase_s, name="phase_s") * 1e9))
        self.trigger_delay_ns = check_nonnegative(trigger_delay_ns, name="trigger_delay_ns")
        self.trigger_jitter_ns = check_nonnegative(trigger_jitter_ns, name="trigger_jitter_ns")
        self.software_delay_ns = check_nonnegative(software_delay_ns, name="software_delay_ns")
        self.software_jitter_ns = check_nonnegative(software_jitter_ns, name="software_jitter_ns")
        self.faults = faults if faults is not None else Faults()
        if not isinstance(self.faults, Faults):
            raise TypeError(f"faults must be a Faults, got {type(self.faults).__name__}")
        self.n_buffers = check_int(n_buffers, name="n_buffers", minimum=1)
        self.max_frames = None if max_frames is None else check_int(max_frames, name="max_frames", minimum=0)
        self._lock = threading.RLock()
        self._cond = threading.Condition(self._lock)
        if trigger_line is not None:
            trigger_line._listeners.append(self)
        self._pool: BufferPool | None = None
        self._open = False
        self._running = False
        self._reset_stream()

    def _notify(self) -> None:
        with self._cond:
            self._cond.notify_all()

    def _reset_stream(self) -> None:
        self._index = 0  # next exposure index
        self._next: _Exposure | None = None
        self._sw_triggers: deque[int] = deque()
        self._line_index = 0
        self._t_start = 0
        self._stall_until = -1
        self._ready: deque[Frame] = deque()
        self._held: Frame | None = None
        self._reset_counts()

    # -- protocol -----------------------------------------------------------------
    @property
    def is_open(self) -> bool:
        return self._open

    def open(self) -> None:
        if not self._open:
            w, h = self._size
            shape = (h, w, 3) if self.pixel_format == "RGB8" else (h, w)
            self._pool = BufferPool(self.n_buffers, shape)
            self._open = True

    def close(self) -> None:
        self.stop()
        self._open = False
        self._pool = None

    def start(self) -> None:
        """Start the stream: exposure index 0 is the first exposure from now."""
        if not self._open:
            raise RuntimeError(f"{self.name}: open the camera (use it as a context manager) before start()")
        with self._lock:
            self._reset_stream()
            self._t_start = self.clock.now_ns()
            if self.trigger_mode == "hardware":
                assert self.trigger_line is not None
                self._line_index = self.trigger_line.first_index_after(self._t_start)
            self._running = True

    def stop(self) -> None:
        with self._lock:
            self._running = False
            for f in list(self._ready) + ([self._held] if self._held is not None else []):
                f.release()
            self._ready.clear()
            self._held = None

    def trigger(self) -> None:
        """Software trigger: one exposure a (jittered) software delay from now."""
        if self.trigger_mode != "software":
            raise TriggerNotSupported(f"{self.name}: trigger() needs trigger_mode='software', the camera is in {self.trigger_mode!r}")
        if not self._running:
            raise RuntimeError(f"{self.name}: start() the stream before trigger()")
        with self._cond:
            self._sw_triggers.append(self.clock.now_ns())
            self._cond.notify_all()

    def try_fetch(self) -> Frame | None:
        """The next frame that has arrived, or None."""
        with self._lock:
            self._pump(self.clock.now_ns())
            return self._ready.popleft() if self._ready else None

    def fetch(self, timeout_s: float) -> Frame:
        """The next frame, waiting up to ``timeout_s`` [s] (on a virtual clock, jumping ahead).

        Raises
        ------
        TimeoutError
            If no frame arrives in time.
        """
        timeout_s = check_nonnegative(timeout_s, name="timeout_s")
        if not self._running:
            raise RuntimeError(f"{self.name}: start() the stream before fetch()")
        deadline = self.clock.now_ns() + int(round(timeout_s * 1e9))
        virtual = isinstance(self.clock, VirtualClock)
        while True:
            with self._cond:
                now = self.clock.now_ns()
                self._pump(now)
                if self._ready:
                    return self._ready.popleft()
                nxt = self._peek()
                due = None if nxt is None else nxt.arrival_ns
                if now >= deadline:
                    raise TimeoutError(f"{self.name}: no frame within {timeout_s:g} s")
                until = deadline if due is None else min(max(due, now), deadline)
                if not virtual:
                    # a real clock: wait, but wake for a trigger arriving meanwhile
                    self._cond.wait((until - now) / 1e9)
                    continue
            self.clock.sleep_until(until)

    # -- the schedule -------------------------------------------------------------
    def _exposure_time(self) -> int | None:
        if self.max_frames is not None and self._index >= self.max_frames:
            return None
        if self.trigger_mode == "free":
            return self._t_start + self.phase_ns + int(round(self._index * 1e9 / self.fps))
        if self.trigger_mode == "software":
            if not self._sw_triggers:
                return None
            t = self._sw_triggers[0]
            return t + int(round(self.software_delay_ns + abs(self._rng.normal(0.0, self.software_jitter_ns))
                                 if self.software_jitter_ns else self.software_delay_ns))
        assert self.trigger_line is not None
        p = self.trigger_line.pulse_time(self._line_index)
        if p is None:
            return None
        jit = self._rng.normal(0.0, self.trigger_jitter_ns) if self.trigger_jitter_ns else 0.0
        return p + int(round(self.trigger_delay_ns + jit))

    def _peek(self) -> _Exposure | None:
        if self._next is None:
            t = self._exposure_time()
            if t is None:
                return None
            faults = self.faults.draw(self._index, self._rng)
            arrival = t + self.latency_ns + (int(abs(self._rng.normal(0.0, self.host_jitter_ns))) if self.host_jitter_ns else 0)
            noise = self._rng.normal(0.0, self.timestamp_jitter_ns) if self.timestamp_jitter_ns else 0.0
            device = self.clock_offset_ns + int(round(t * (1.0 + self.drift_ppm * 1e-6) + noise))
            if "stall" in faults:  # the stream stalls from this frame's arrival on
                self._stall_until = arrival + int(round(self.faults.stall_s * 1e9))
            self._next = _Exposure(self._index, t, arrival, device, faults)
        nxt = self._next
        if nxt.arrival_ns < self._stall_until:
            nxt = nxt._replace(arrival_ns=self._stall_until)
            self._next = nxt
        return nxt

    def _consume(self) -> None:
        self._next = None
        self._index += 1
        if self.trigger_mode == "software":
            self._sw_triggers.popleft()
        elif self.trigger_mode == "hardware":
            self._line_index += 1

    def _pump(self, now: int) -> None:
        # turn every exposure that has arrived by `now` into a frame (lock held)
        if not self._running:
            return
        while True:
            e = self._peek()
            if e is None or e.arrival_ns > now:
                return
            self._consume()
            self._deliver(e)

    def _deliver(self, e: _Exposure) -> None:
        fid = frame_id_advance(self.first_frame_id, self.frame_id_style, e.index)
        if "drop" in e.faults:
            self._counts["missing"] += 1
            return
        assert self._pool is not None
        buf = self._pool.acquire()
        if buf is None:
            self._counts["underruns"] += 1
            self._counts["missing"] += 1
            return
        self.source.render(e.index, buf)
        status = "complete"
        if "incomplete" in e.faults:
            buf[buf.shape[0] // 2:] = 0  # the lost packets: the lower half never arrived
            status = "incomplete"
            self._counts["failures"] += 1
        else:
            self._counts["completed"] += 1
        frame = Frame(self.name, buf, fid, e.device_ns, e.arrival_ns, status, self._pool.frame_release(buf))
        out = [frame]
        if "duplicate" in e.faults:
            dup = self._pool.acquire()
            if dup is not None:
                np.copyto(dup, buf)
                out.append(Frame(self.name, dup, fid, e.device_ns, e.arrival_ns, status, self._pool.frame_release(dup)))
        if self._held is not None:  # a reordered frame arrives just after its successor
            held, self._held = self._held, None
            held.host_timestamp_ns = e.arrival_ns + 1
            out.append(held)
        if "reorder" in e.faults and self._held is None and len(out) == 1:
            self._held = frame  # goes out after the next frame
            return
        self._ready.extend(out)

    def __repr__(self) -> str:
        w, h = self._size
        return (f"SimulatedCamera({self.name!r}, {w}x{h} {self.pixel_format}, {self.trigger_mode}, "
                f"{self.fps:g} fps, ids {self.frame_id_style})")


class SimulatedRig:
    """``n`` simulated cameras on one clock, optionally on one hardware trigger line.

    Parameters
    ----------
    n : int
        Number of cameras, named ``c0 .. c{n-1}`` unless ``names`` is given.
    size : (int, int)
        ``(width, height)`` [px].
    fps : float
        Frame rate [1/s] (free run, or the period of the trigger line).
    trigger_mode : {'hardware', 'free', 'software'}
        ``'hardware'``: a periodic :class:`TriggerLine` exposes all cameras together
        (µs jitter). ``'free'``: each camera free-runs with its own phase. ``'software'``:
        :meth:`trigger` triggers each camera (ms-scale offsets).
    clock : Clock, optional
        Default :class:`RealClock`.
    drift_ppm : float
        Scale of the random per-camera device clock drift [ppm].
    phase_spread_s : float
        Free run: phases drawn uniformly in ``[0, phase_spread_s)`` [s].
    faults : Faults or mapping name -> Faults, optional
    names : sequence of str, optional
    rng : Generator, int or None
    **camera_options
        Passed to every :class:`SimulatedCamera` (``frame_id_style``, ``pixel_format``,
        ``n_buffers``, jitters, ...).
    """

    def __init__(
        self,
        n: int,
        *,
        size: tuple[int, int] = (64, 48),
        fps: float = 25.0,
        trigger_mode: str = "hardware",
        clock: Clock | None = None,
        drift_ppm: float = 20.0,
        phase_spread_s: float = 0.002,
        faults: Faults | Mapping[str, Faults] | None = None,
        names: Sequence[str] | None = None,
        rng: np.random.Generator | int | None = None,
        **camera_options: Any,
    ) -> None:
        n = check_int(n, name="n", minimum=1)
        self.clock: Clock = clock if clock is not None else RealClock()
        self.fps = check_positive(fps, name="fps")
        self.trigger_mode = check_choice(trigger_mode, TRIGGER_MODES, name="trigger_mode")
        names = [f"c{i}" for i in range(n)] if names is None else list(names)
        if len(names) != n or len(set(names)) != n:
            raise ValueError(f"names must be {n} distinct camera names, got {names!r}")
        gen = check_rng(rng)
        self.trigger_line = TriggerLine(self.clock, period_s=1.0 / self.fps) if trigger_mode == "hardware" else None
        self.cameras: list[SimulatedCamera] = []
        for i, name in enumerate(names):
            f = faults.get(name) if isinstance(faults, Mapping) else faults
            opts = dict(camera_options)
            opts.setdefault("drift_ppm", float(gen.uniform(-drift_ppm, drift_ppm)) if drift_ppm else 0.0)
            opts.setdefault("clock_offset_ns", int(gen.integers(0, 10**12)))
            if trigger_mode == "free":
                opts.setdefault("phase_s", float(gen.uniform(0.0, phase_spread_s)) if phase_spread_s else 0.0)
            opts.setdefault("source", PatternSource(size, channels=3 if opts.get("pixel_format", "RGB8") == "RGB8" else 1,
                                                    rng=int(gen.integers(1 << 31))))
            self.cameras.append(SimulatedCamera(
                name, size=size, fps=self.fps, clock=self.clock, trigger_mode=trigger_mode,
                trigger_line=self.trigger_line, faults=f, rng=int(gen.integers(1 << 31)), **opts))

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self) -> Iterator[SimulatedCamera]:
        return iter(self.cameras)

    def __getitem__(self, i: int | str) -> SimulatedCamera:
        if isinstance(i, str):
            for c in self.cameras:
                if c.name == i:
                    return c
            raise KeyError(f"no camera named {i!r} (cameras: {[c.name for c in self.cameras]})")
        return self.cameras[i]

    def open(self) -> None:
        for c in self.cameras:
            c.open()

    def close(self) -> None:
        for c in self.cameras:
            c.close()

    def __enter__(self) -> "SimulatedRig":
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def start(self) -> None:
        """Start the trigger line (if any) and every camera."""
        if self.trigger_line is not None:
            self.trigger_line.start()
        for c in self.cameras:
            c.start()

    def stop(self) -> None:
        for c in self.cameras:
            c.stop()

    def trigger(self) -> None:
        """Software-trigger every camera (``trigger_mode='software'``)."""
        for c in self.cameras:
            c.trigger()
