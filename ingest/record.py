"""Record synchronized cameras into a take folder (paper Sect. 4: the recording studio).

:class:`Recorder` (and the one-shot :func:`record`) runs one acquisition thread per
device (``fetch`` with a timeout), assigns every frame to a frame set online
(:class:`ingest.sync.Synchronizer`) and hands the images to a bounded queue drained by
writer threads (OpenCV's encoders release the GIL, so the threads encode in parallel).
No frame is copied on the way: a frame that holds a buffer of its device's pool keeps it
until written, so memory is bounded by the device pools plus the queue
(``queue_frames`` images), and a pool exhausted by a stalled consumer shows as
underruns that the device counts.

The three steps a reader can follow: :meth:`Recorder._acquire` (a device's frames to
the synchronizer), :meth:`Recorder._handle` (the synchronizer's verdicts to the write
queue or to declared drops) and :meth:`Recorder._write` (the queue to the take).

When the writers fall behind, a frame that finds the queue full for a moment is
dropped *by the recorder* and, with ``shed_sets`` (the default), so is the rest of its
frame set (a set missing one camera is of little use to the reconstruction, so an
overloaded recording keeps fewer but complete sets). Nothing is lost silently: every
set a camera lacks (a device drop seen as a frame-id gap, an underrun, an incomplete
frame, a recorder overflow, a timeout) is declared dropped in the take (no file,
counted in ``[sync] dropped``, which the writer keeps equal to the number of missing
files).

The take stays readable while it grows: :class:`ingest.take.TakeWriter` rewrites
``take.toml`` atomically whenever the count of complete frame sets grows, images are
renamed into place when whole and ``sync.csv`` rows are flushed with ``take.toml``, so a
recording killed with SIGKILL leaves a take readable up to its last complete frame set.
SIGINT (Ctrl-C) or SIGTERM at any moment ends the recording like the end of
``seconds``: the take is finished at the sets begun so far and
:class:`RecordInterrupted` says how many it holds.

Time comes from an injectable clock (:mod:`ingest.devices.clock`; by default the
devices' own clock when they share one, else the host's). On a
:class:`~ingest.devices.clock.VirtualClock` the recorder polls the devices from its own
thread and moves the clock itself; the writers write only while it waits for them,
after each device's poll, so tests record on virtual time: they never sleep and the take
depends neither on the machine's speed nor on how its threads are scheduled.

Sources are parsed and opened by :mod:`ingest.sources` (re-exported here).
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from toolkit.camera import Rig, look_at
from toolkit.checks import check_choice, check_int, check_positive

from .devices.clock import Clock, RealClock, VirtualClock
from .devices.protocol import Counters, Device, EndOfStream, Frame
from .sources import SOURCE_KINDS, check_fps, open_source, parse_source, placeholder_rig
from .sync import (
    Assigned,
    Dropped,
    FrameMeta,
    Rejected,
    SyncResult,
    Synchronizer,
    device_time_on_host_clock,
    has_device_time,
    plot_sync,
    sync_result,
    sync_summary,
)
from .take import TakeWriter

__all__ = ["record", "Recorder", "RecordResult", "RecordProgress", "RecordInterrupted", "open_source",
           "placeholder_rig", "parse_source", "SOURCE_KINDS"]


#: Most writer threads a recorder starts (each holds a frame set's images in flight).
MAX_WRITERS = 64


class RecordProgress(NamedTuple):
    """A progress report, about once a second.

    Attributes
    ----------
    elapsed_s : float
        Time since the cameras started on the recorder's clock [s].
    sets : int
        Frame sets begun (the synchronizer's highest set + 1).
    complete_sets : int
        Frame sets written or declared dropped for every camera.
    written : int
        Images written.
    dropped : int
        Camera-frames declared dropped.
    queued : int
        Images waiting for a writer.
    """

    elapsed_s: float
    sets: int
    complete_sets: int
    written: int
    dropped: int
    queued: int


class RecordResult(NamedTuple):
    """What :func:`record` did.

    Attributes
    ----------
    path : pathlib.Path
        The take folder.
    frames : int
        Frame sets in the take.
    written : int
        Images written.
    dropped : dict str -> int
        Frames each camera lacks in the take (= missing files).
    overflow : int
        Frames the recorder itself dropped because the writers were behind.
    incomplete : int
        Incomplete frames received (dropped, not written).
    rejected : dict str -> int
        Frames that belonged to no set, by reason (duplicate, late, collision, ...).
    counters : dict str -> Counters
        Each device's own counters at the end.
    wall_s : float
        Time of the acquisition on the recorder's clock [s].
    peak_queue : int
        Largest number of images waiting for a writer.
    sync : SyncResult
        Synchronization figures of the take.
    interrupted : bool
        Whether SIGINT or SIGTERM ended the recording early (the take is finished and
        consistent all the same, :class:`RecordInterrupted` says so).
    """

    path: Path
    frames: int
    written: int
    dropped: dict[str, int]
    overflow: int
    incomplete: int
    rejected: dict[str, int]
    counters: dict[str, Counters]
    wall_s: float
    peak_queue: int
    sync: SyncResult
    interrupted: bool = False


class RecordInterrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM ended a recording; the take is finished and consistent.

    Attributes
    ----------
    result : RecordResult
        What was recorded (``result.frames`` frame sets were kept).
    """

    def __init__(self, message: str, result: RecordResult) -> None:
        super().__init__(message)
        self.result = result



def _print_progress(p: RecordProgress, *, seconds: float, stream: Any = None) -> None:
    stream = stream or sys.stderr
    stream.write(f"\rrecord: {p.elapsed_s:6.1f}/{seconds:g} s  sets {p.sets:6d}  resolved {p.complete_sets:6d}  "
                 f"written {p.written:7d}  dropped {p.dropped:5d}  queue {p.queued:3d}")
    stream.flush()


_Item = tuple  # (camera, set index, Frame, input index, FrameMeta) waiting for a writer


class Recorder:
    """A recording of ``devices`` into the take ``out``; :meth:`run` records it once.

    Parameters are those of :func:`record`, plus

    clock : Clock, optional
        Time source (``now_ns``, ``sleep_until``). Default: the devices' clock when all
        share one (``device.clock``), else :class:`~ingest.devices.clock.RealClock`. On a
        :class:`~ingest.devices.clock.VirtualClock` the devices are polled from the
        recording thread and the clock moved by the recorder (tests on virtual time).
    handle_signals : bool, default True
        Turn SIGINT and SIGTERM into a clean end of the take (from the main thread only).
    """

    def __init__(
        self,
        devices: Sequence[Device],
        out: str | os.PathLike,
        *,
        seconds: float,
        fps: float | None = None,
        rig: Rig | None = None,
        by: str = "frame_id",
        tolerance: float = 0.25,
        image_ext: str = ".jpg",
        jpeg_quality: int = 95,
        png_compression: int = 1,
        n_writers: int = 2,
        queue_frames: int | None = None,
        software_trigger: bool = False,
        keep_incomplete: bool = False,
        overwrite: bool = False,
        fetch_timeout_s: float = 0.5,
        progress: Callable[[RecordProgress], None] | bool | None = None,
        plot: bool = True,
        time_base: str = "auto",
        shed_sets: bool = True,
        clock: Clock | None = None,
        handle_signals: bool = True,
    ) -> None:
        self.devices = list(devices)
        if not self.devices:
            raise ValueError("devices must not be empty")
        self.out = Path(os.fspath(out))
        self.seconds = check_positive(seconds, name="seconds")
        self.fps = None if fps is None else check_fps(fps)
        self.names = [d.name for d in self.devices]
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"device names must be distinct, got {self.names}")
        self.n_writers = check_int(n_writers, name="n_writers", minimum=1, maximum=MAX_WRITERS)
        self.time_base = check_choice(time_base, ("auto", "device", "host"), name="time_base")
        self.qmax = 4 * len(self.devices) if queue_frames is None else check_int(queue_frames, name="queue_frames",
                                                                              minimum=1)
        if rig is not None and not isinstance(rig, Rig):
            raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
        self.rig_given = rig
        self.by, self.tolerance = by, tolerance
        self.writer_options = dict(image_ext=image_ext, jpeg_quality=jpeg_quality, png_compression=png_compression,
                                   overwrite=overwrite)
        self.software_trigger = bool(software_trigger)
        self.keep_incomplete = bool(keep_incomplete)
        self.fetch_timeout_s = float(fetch_timeout_s)
        self.newline = progress is True
        self.progress: Callable[[RecordProgress], None] | None
        if progress is True:
            self.progress = lambda p: _print_progress(p, seconds=self.seconds)
        else:
            self.progress = progress or None
        self.plot = bool(plot)
        self.shed_sets = bool(shed_sets)
        self.handle_signals = bool(handle_signals)
        if clock is None:
            clocks = {id(getattr(d, "clock", None)): getattr(d, "clock", None) for d in self.devices}
            shared = next(iter(clocks.values())) if len(clocks) == 1 else None
            clock = shared if shared is not None and hasattr(shared, "now_ns") else RealClock()
        self.clock: Clock = clock
        self.virtual = isinstance(clock, VirtualClock)
        self._ran = False

    # -- the recording --------------------------------------------------------------
    def run(self) -> RecordResult:
        """Record the take; returns what was done.

        Raises
        ------
        RecordInterrupted
            After finishing the take, when SIGINT or SIGTERM came (a KeyboardInterrupt).
        Exception
            A device's or a writer's failure, after finishing the take at the sets
            begun so far.
        """
        if self._ran:
            raise RuntimeError("a Recorder records once: make a new one")
        self._ran = True
        self.interrupted = False
        self.stop = threading.Event()
        with self._signals(), contextlib.ExitStack() as stack:
            for d in self.devices:
                stack.enter_context(d)  # open
            self._prepare()
            self._start(stack)
            try:
                self._wait()
            except KeyboardInterrupt:  # signals not handled here (not the main thread)
                self.interrupted = True
            finally:
                self._stop_acquisition()
            result = self._finish()
        if self.interrupted:
            if result.frames == 0:
                raise RecordInterrupted(f"{self.out}: recording interrupted before the first frame set; no take "
                                        "written", result)
            raise RecordInterrupted(f"{self.out}: recording interrupted; the take holds {result.frames} frame sets",
                                    result)
        return result

    @contextlib.contextmanager
    def _signals(self) -> Any:
        if not self.handle_signals or threading.current_thread() is not threading.main_thread():
            yield
            return

        def on_signal(signum: int, frame: Any) -> None:
            self.interrupted = True
            self.stop.set()

        sigs = (signal.SIGINT, signal.SIGTERM)
        old = {s: signal.signal(s, on_signal) for s in sigs}
        # a library may have left the signals blocked in this thread: they must reach us
        mask = signal.pthread_sigmask(signal.SIG_UNBLOCK, sigs) if hasattr(signal, "pthread_sigmask") else None
        try:
            yield
        finally:
            if mask is not None:
                signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            for s, h in old.items():
                signal.signal(s, h)

    def _now_s(self) -> float:
        return self.clock.now_ns() / 1e9

    def _prepare(self) -> None:
        """Devices open: fix the rate, the rig, the synchronizer and the take writer."""
        devices, names = self.devices, self.names
        sizes = {d.name: tuple(d.size) for d in devices}
        fps = self.fps
        if fps is None:
            dev_fps = getattr(devices[0], "fps", None)
            if not dev_fps:
                raise ValueError(f"the frame rate of {names[0]!r} is unknown: pass fps")
            fps = check_fps(float(dev_fps))
        self.fps = fps
        self.n_sets = max(1, int(round(self.seconds * fps)))
        # recorded footage (record files:): frames are synced by their numbers, and the take
        # ends with the footage instead of padding --seconds with empty sets
        self.footage = all(getattr(d, "footage", False) for d in devices)
        spans = [getattr(d, "footage_frames", None) for d in devices] if self.footage else []
        if spans and all(spans):
            self.n_sets = max(1, min(self.n_sets, max(spans)))
        rig = self.rig_given
        if rig is None:
            size0 = sizes[names[0]]
            rig = placeholder_rig(names, size0)
            if any(sizes[n] != size0 for n in names):
                rig = Rig(tuple(look_at(c.name, c.centre, (0, 0, 1), size=sizes[c.name], focal_px=float(sizes[c.name][0]))
                                for c in rig.cameras), metadata=dict(rig.metadata))
            cam_names = names
        else:
            if set(names) <= set(rig.names):
                cam_names = names
            elif len(rig) == len(devices):
                cam_names = rig.names  # devices in rig order
            else:
                raise ValueError(f"rig has cameras {rig.names} but the source has {len(devices)} devices named {names}")
            rig = rig.subset(cam_names)
            for dn, cn in zip(names, cam_names):
                if tuple(rig[cn].size) != sizes[dn]:
                    raise ValueError(f"device {dn!r} gives {sizes[dn][0]}x{sizes[dn][1]} images but rig camera {cn!r} "
                                     f"is {rig[cn].size[0]}x{rig[cn].size[1]}")
        self.cam_names = cam_names
        self.to_cam = dict(zip(names, cam_names))
        styles = {self.to_cam[d.name]: d.frame_id_style for d in devices}
        # software triggers come when the host sends them, not on a period: the n-th
        # frame of each camera answers the n-th trigger, so ids alone decide the set
        if self.footage:
            self.sync = Synchronizer(cam_names, fps=fps, by="frame_id", tolerance=self.tolerance, frame_id_style=styles,
                                     realign_after=None, align="id")
        else:
            self.sync = Synchronizer(cam_names, fps=fps, by=self.by, tolerance=self.tolerance, frame_id_style=styles,
                                     realign_after=None if self.software_trigger else 3,
                                     align="first" if self.software_trigger and self.by == "frame_id" else "time")
        # flush_interval_s=0: take.toml follows every completed set (a small atomic rewrite,
        # ~0.2 ms), so a SIGKILL loses no complete set
        self.writer = TakeWriter(self.out, rig, fps=fps, flush_interval_s=0.0,
                                 metadata={"recorded_by": "studiocap record", "source_devices": names},
                                 **self.writer_options)
        self.writer.set_sync_summary({"complete": False, "max_skew_ms": 0.0})
        self.lock = threading.Lock()
        self.q: queue.Queue = queue.Queue(maxsize=self.qmax)
        # The writers' queue. On virtual time the writers get the frames only while the
        # recording thread waits for them (_drain): which frame finds the queue full then
        # depends on the frames alone, never on how the OS schedules the writer threads
        # (a test on virtual time gives the same take under any load).
        self.wq: queue.Queue = queue.Queue() if self.virtual else self.q
        self.state = dict(written=0, dropped=0, overflow=0, incomplete=0, peak=0, max_set=-1)
        self.rejected: dict[str, int] = {}
        self.cam_max = {c: -1 for c in cam_names}
        self.metas: dict[str, list[FrameMeta]] = {c: [] for c in cam_names}
        self.assigned: list[tuple[str, int, int, FrameMeta]] = []
        self.pending: dict[int, tuple[Frame, int]] = {}  # id(meta) -> (frame, input index)
        self.errors: list[BaseException] = []
        self.overflow: list[_Item] = []  # frames the queue refused under the lock: retried outside it
        self.shed: set[int] = set()  # sets given up whole when the writers fall behind
        self.ended: set[str] = set()  # devices at the end of their stream (polled mode)

    def _start(self, stack: contextlib.ExitStack) -> None:
        self.writers = [threading.Thread(target=self._write, name=f"take-writer-{i}", daemon=True)
                        for i in range(self.n_writers)]
        for t in self.writers:
            t.start()
        if self.stop.is_set():  # interrupted while opening: no stream to start
            self.threads: list[threading.Thread] = []
            self.t_start = self._now_s()
            return
        for d in self.devices:
            d.start()
        stack.callback(lambda: [d.stop() for d in self.devices])
        self.t_start = self._now_s()
        self.threads = [] if self.virtual else [
            threading.Thread(target=self._acquire, args=(d,), name=f"acquire-{d.name}", daemon=True)
            for d in self.devices]
        for t in self.threads:
            t.start()

    def _acquiring(self) -> bool:
        if self.virtual:
            return len(self.ended) < len(self.devices)
        return any(t.is_alive() for t in self.threads)

    def _wait(self) -> None:
        """The recording thread: end of take, software triggers, progress; polls the devices on virtual time."""
        fps, n_sets = self.fps, self.n_sets
        period = 1.0 / fps
        trig_next = self._now_s()
        last_report: float | None = None
        deadline = self.t_start + self.seconds + max(3.0, 10.0 / fps) + 2 * self.fetch_timeout_s
        t_done = None
        step = min(0.02, 0.25 * period) if (self.software_trigger or self.virtual) else 0.02
        while not self.stop.is_set():
            now = self._now_s()
            with self.lock:
                if t_done is None and self.state["max_set"] >= n_sets - 1:
                    t_done = now  # the last set has begun: give the other cameras a few periods
                everyone = all(v >= n_sets - 1 for v in self.cam_max.values())
            if (t_done is not None and (everyone or now > t_done + max(0.5, 3.0 / fps))) or now > deadline \
                    or not self._acquiring():
                break
            if self.software_trigger and now >= trig_next:
                for d in self.devices:
                    d.trigger()
                trig_next += period
            if self.progress and (last_report is None or now - last_report >= 1.0):
                last_report = now
                with self.lock:
                    self.progress(RecordProgress(now - self.t_start, self.state["max_set"] + 1, self.writer.frames,
                                                 self.state["written"], self.state["dropped"], self.q.qsize()))
            if self.virtual:
                for d in self.devices:  # writers take no virtual time unless they move the clock themselves
                    self._poll(d)
                    self._drain()
            self.clock.sleep_until(self.clock.now_ns() + int(round(step * 1e9)))

    def _stop_acquisition(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5 * self.fetch_timeout_s + 5)
        # stop the streams now: a camera left streaming while the writers drain
        # would count the frames nobody fetches as underruns
        for d in self.devices:
            with contextlib.suppress(Exception):
                d.stop()

    def _finish(self) -> RecordResult:
        """Streams stopped: assign what is left, drain the writers, write the [sync] summary, close the take."""
        counters = {self.to_cam[d.name]: d.counters for d in self.devices}
        wall = self._now_s() - self.t_start
        state, cam_names = self.state, self.cam_names
        if self.errors or self.interrupted:  # end the take at the sets begun so far
            with self.lock:
                self.n_sets = state["max_set"] + 1 if self.interrupted else max(1, state["max_set"] + 1)
        n_sets = self.n_sets
        with self.lock:
            self._handle(self.sync.finish(n_sets))
            late = self.overflow[:]
            self.overflow.clear()
            for fr, _ in self.pending.values():  # frames still waiting for a timeline (none normally)
                fr.release()
            self.pending.clear()
        self._hand_over()
        for item in late:
            self.wq.put(item)
        for _ in self.writers:
            self.wq.put(None)
        for t in self.writers:
            t.join()
        # The figures (skew, jitter) on device clocks mapped to the host's where every
        # frame has one: host arrival times carry transfer jitter and stall bursts that
        # say nothing of when the images were exposed. The sets were assigned live.
        metas, assigned = self.metas, self.assigned
        base = "device" if self.time_base == "device" or (self.time_base == "auto" and has_device_time(metas)) \
            else "host"
        if base == "device":
            mapped = device_time_on_host_clock(metas)
            assigned = [(c, k, i, mapped[c][i]) for c, k, i, _ in assigned]
        result = sync_result(cam_names, assigned, metas, n_sets=n_sets,
                             counts={c: self.sync.counts(c) for c in cam_names},
                             period_ns=self.sync.period_fit_ns, by=self.by, tolerance=self.tolerance)
        summary = sync_summary(result, dropped=None)
        del summary["dropped"]  # the writer's own count of missing files fills it
        summary.update(complete=not self.errors, overflow=int(state["overflow"]), wall_s=round(wall, 3),
                       time_base=base)
        if self.interrupted:
            summary["interrupted"] = True
        errors = self.errors
        if errors:
            summary["error"] = " ".join(str(errors[0]).split()) or type(errors[0]).__name__
        self.writer.set_sync_summary(summary)
        if self.interrupted and n_sets == 0 and not errors:
            # stopped before the first frame set: no take (a take has frames; one being
            # replaced stays as it was)
            self.writer.abort()
            return RecordResult(self.out, 0, 0, {c: 0 for c in cam_names}, 0, 0, self.rejected, counters, wall, 0,
                                result, True)
        try:
            self.writer.close(frames=n_sets)
        except Exception:
            if errors:  # the original failure matters more (a full disk fails both)
                raise errors[0] from None
            raise
        if errors:
            raise errors[0]
        if self.plot and result.n_sets:
            plot_sync(result, self.out / "sync.png", title=str(self.out.name))
        if self.progress:
            self.progress(RecordProgress(wall, n_sets, self.writer.frames, state["written"], state["dropped"], 0))
            if self.newline:
                sys.stderr.write("\n")
        dropped = self.writer.dropped()
        return RecordResult(self.out, self.writer.frames, state["written"], {c: len(v) for c, v in dropped.items()},
                            state["overflow"], state["incomplete"], self.rejected, counters, wall, state["peak"],
                            result, self.interrupted)

    # -- the three steps ------------------------------------------------------------
    def _drop(self, cam: str, k: int) -> None:
        # with `lock` held
        if k < self.n_sets:
            self.writer.mark_dropped(cam, k)
            self.state["dropped"] += 1

    def _handle(self, events: list[Any]) -> None:
        """The synchronizer's verdicts: a frame to the write queue, or a declared drop (``lock`` held)."""
        state = self.state
        for e in events:
            if isinstance(e, Assigned):
                img, idx = self.pending.pop(id(e.meta))
                if e.index >= self.n_sets:
                    img.release()
                    continue
                state["max_set"] = max(state["max_set"], e.index)
                self.cam_max[e.camera] = max(self.cam_max[e.camera], e.index)
                if e.meta.status != "complete" and not self.keep_incomplete:
                    state["incomplete"] += 1
                    img.release()
                    self._drop(e.camera, e.index)
                    continue
                if e.index in self.shed:  # a set given up under overload: no partial writes
                    state["overflow"] += 1
                    img.release()
                    self._drop(e.camera, e.index)
                    continue
                try:
                    self.q.put_nowait((e.camera, e.index, img, idx, e.meta))
                except queue.Full:
                    self.overflow.append((e.camera, e.index, img, idx, e.meta))
                state["peak"] = max(state["peak"], self.q.qsize())
            elif isinstance(e, Dropped):
                self._drop(e.camera, e.index)
            elif isinstance(e, Rejected):
                held = self.pending.pop(id(e.meta), None)
                if held is not None:
                    held[0].release()
                self.rejected[e.reason] = self.rejected.get(e.reason, 0) + 1

    def _take(self, cam: str, frame: Frame) -> None:
        """One fetched frame: to the synchronizer, its verdicts handled, overflow retried."""
        # A frame that holds a buffer of the device's pool keeps it until it is written
        # (no copy; the pool is the memory bound, its exhaustion an underrun the device
        # counts); back-ends that hand over their own pixels (Aravis via gi, GenTL,
        # V4L2, files) need no copy either.
        meta = FrameMeta(cam, int(frame.frame_id), int(frame.host_timestamp_ns),
                         None if frame.device_timestamp_ns is None else int(frame.device_timestamp_ns),
                         frame.status)
        with self.lock:
            self.pending[id(meta)] = (frame, len(self.metas[cam]))
            self.metas[cam].append(meta)
            self._handle(self.sync.add(meta))
            late = self.overflow[:]
            self.overflow.clear()
        # back-pressure: wait a little, then drop (recorded). Shedding whole sets waits
        # only a quarter period: a longer wait stalls this camera's stream, whose
        # buffers then overflow into scattered device underruns. On virtual time the
        # recording thread cannot wait for the writers here: it drops at once.
        period_s = 1.0 / self.fps
        for item in late:
            try:
                if self.virtual:
                    self.q.put_nowait(item)
                else:
                    self.q.put(item, timeout=period_s / 4 if self.shed_sets else period_s)
            except queue.Full:
                item[2].release()
                with self.lock:
                    self.state["overflow"] += 1
                    self._drop(item[0], item[1])
                    if self.shed_sets:
                        self.shed.add(item[1])

    def _acquire(self, dev: Device) -> None:
        """Acquisition thread of one device (real time): fetch with a timeout, until told to stop."""
        cam = self.to_cam[dev.name]
        try:
            while not self.stop.is_set():
                try:
                    frame: Frame = dev.fetch(self.fetch_timeout_s)
                except TimeoutError:
                    continue
                except EndOfStream:
                    return
                self._take(cam, frame)
        except BaseException as exc:  # noqa: BLE001 - reported by the recording thread
            self.errors.append(exc)
            self.stop.set()

    def _poll(self, dev: Device) -> None:
        """Virtual time: take every frame ``dev`` has delivered by now (``fetch(0)`` never waits)."""
        if dev.name in self.ended or self.stop.is_set():
            return
        cam = self.to_cam[dev.name]
        try:
            while not self.stop.is_set():
                try:
                    frame = dev.fetch(0.0)
                except TimeoutError:
                    return
                except EndOfStream:
                    self.ended.add(dev.name)
                    return
                self._take(cam, frame)
        except Exception as exc:  # noqa: BLE001 - as a failing acquisition thread
            self.errors.append(exc)
            self.stop.set()

    def _drain(self) -> None:
        """Virtual time: let the writers write everything queued so far, and wait for them."""
        self._hand_over()
        if not self.stop.is_set():  # (a failed writer has stopped the recording: nobody would finish them)
            self.wq.join()

    def _hand_over(self) -> None:
        """Virtual time: the queued frames to the writers' queue (nothing to do on real time)."""
        while self.wq is not self.q:
            try:
                item = self.q.get_nowait()
            except queue.Empty:
                return
            self.wq.put(item)
            self.q.task_done()

    def _write(self) -> None:
        """Writer thread: encode and write queued frames, skipping sets shed meanwhile."""
        q, state = self.wq, self.state
        try:
            while True:
                item = q.get()
                try:
                    if item is None:
                        return
                    cam, k, frame, idx, meta = item
                    with self.lock:
                        skip = k in self.shed
                        if skip:
                            state["overflow"] += 1
                            self._drop(cam, k)
                    if skip:
                        frame.release()
                        continue
                    try:
                        self.writer.write_image(cam, k, frame.image)
                    finally:
                        frame.release()
                    self.writer.write_sync_rows([(k, cam, meta.host_timestamp_ns, meta.frame_id)])
                    with self.lock:
                        state["written"] += 1
                        self.assigned.append((cam, k, idx, meta))
                finally:
                    q.task_done()
        except BaseException as exc:  # noqa: BLE001
            self.errors.append(exc)
            self.stop.set()
            with contextlib.suppress(queue.Empty):  # unblock producers
                while True:
                    it = q.get_nowait()
                    q.task_done()
                    if it is not None:
                        it[2].release()


def record(devices: Sequence[Device], out: str | os.PathLike, *, seconds: float, **options: Any) -> RecordResult:
    """Record ``seconds`` of synchronized frames from ``devices`` into the take ``out``.

    Parameters
    ----------
    devices : sequence of Device
        Not yet opened; opened, started, stopped and closed here.
    out : path-like
        The take folder to write.
    seconds : float
        Length of the take [s]: ``round(seconds * fps)`` frame sets.
    fps : float, optional
        Frame rate [1/s] of the cameras (the synchronizer's period), in ``[0.1, 1000]``;
        default the first device's ``fps`` once opened.
    rig : Rig, optional
        The studio's rig; its camera names must match the devices' names (or, if none
        match, the devices are taken in rig order). Default :func:`placeholder_rig`.
    by : {'frame_id', 'timestamp'}
        How frames are grouped into sets (:class:`ingest.sync.Synchronizer`).
    tolerance : float
        Matching tolerance [frame periods].
    image_ext : {'.jpg', '.png'}
        JPEG keeps up with 8 cameras at 1004x1004 on 2 cores (about 3 ms per RGB frame);
        PNG is lossless but 15-50 ms per frame at that size.
    jpeg_quality, png_compression : int
    n_writers : int
        Writer (encoder) threads.
    queue_frames : int, optional
        Images that may wait for a writer (default 4 per camera): the memory bound.
    software_trigger : bool
        Call every device's ``trigger()`` once per period.
    keep_incomplete : bool
        Write incomplete frames (default: drop them, counted).
    overwrite : bool
        Replace an existing take at ``out`` (as a whole: see :class:`ingest.take.TakeWriter`).
    fetch_timeout_s : float
        Timeout of each ``fetch`` [s].
    progress : callable, True or None
        Called with a :class:`RecordProgress` about once a second; True prints to stderr.
    plot : bool
        Write ``sync.png`` (matplotlib) beside ``sync.csv``.
    shed_sets : bool
        When the writers fall behind and a frame must be dropped, drop its whole set
        (the other cameras' frames of that set too, queued ones included), so that the
        sets that are kept are complete; False drops single frames only.
    time_base : {'auto', 'device', 'host'}
        Clock of the synchronization figures in ``[sync]`` and ``sync.png`` (skew,
        jitter): device clocks mapped to the host's (``'auto'``: where every frame has a
        device timestamp) or host arrival times. Sets are assigned live on host time
        either way, and ``sync.csv`` holds the host arrival times.
    clock : Clock, optional
        See :class:`Recorder` (default: the devices' shared clock, else real time).
    handle_signals : bool, default True
        SIGINT and SIGTERM end the take cleanly (then :class:`RecordInterrupted`).

    Raises
    ------
    RecordInterrupted
        After a SIGINT or SIGTERM, once the take is finished (``.result`` says what it holds).
    """
    return Recorder(devices, out, seconds=seconds, **options).run()
