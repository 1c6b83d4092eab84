"""Record synchronized cameras into a take folder (paper Sect. 4: the recording studio).

:func:`record` runs one acquisition thread per device (``fetch`` with a timeout),
assigns every frame to a frame set online (:class:`ingest.sync.Synchronizer`) and
hands the images to a bounded queue drained by writer threads (OpenCV's encoders
release the GIL, so the threads encode in parallel). No frame is copied on the way: a
frame that holds a buffer of its device's pool keeps it until written, so memory is
bounded by the device pools plus the queue (``queue_frames`` images), and a pool
exhausted by a stalled consumer shows as underruns that the device counts.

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

Sources (:func:`open_source`): ``sim:N`` (simulated hardware-triggered rig),
``aravis:ID[,ID...]``, ``gentl:CTI_PATH``, ``v4l2:/dev/videoN[,...]`` and
``files:DIR`` (a folder per camera of images, or videos). Without a rig the take gets
a placeholder rig (:func:`placeholder_rig`): cameras on a circle looking at the
centre, *not* a calibration; pass the studio's ``rig.toml`` for real use.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

from toolkit.camera import Rig, look_at
from toolkit.checks import check_choice, check_int, check_positive

from .devices.protocol import Counters, Device, EndOfStream, Frame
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

__all__ = ["record", "RecordResult", "RecordProgress", "open_source", "placeholder_rig", "parse_source", "SOURCE_KINDS"]

SOURCE_KINDS = ("sim", "aravis", "gentl", "v4l2", "files")


class RecordProgress(NamedTuple):
    """A progress report, about once a second.

    Attributes
    ----------
    elapsed_s : float
        Wall time since the cameras started [s].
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
        Wall time of the acquisition [s].
    peak_queue : int
        Largest number of images waiting for a writer.
    sync : SyncResult
        Synchronization figures of the take.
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


def placeholder_rig(names: Sequence[str], size: tuple[int, int], *, radius_m: float = 3.0,
                    height_m: float = 1.5) -> Rig:
    """A stand-in rig for a take recorded without calibration.

    The cameras sit evenly on a circle of ``radius_m`` [m] at ``height_m`` [m], in the
    given order, looking at ``(0, 0, 1)`` m, focal length = image width [px], no
    distortion. The rig's metadata says ``placeholder = true``: calibrate the studio
    (``studiocap calibrate``) and replace ``rig.toml`` before reconstructing.
    """
    names = list(names)
    if not names:
        raise ValueError("names must not be empty")
    w, h = (check_int(int(s), name="size", minimum=1) for s in size)
    cams = []
    for i, n in enumerate(names):
        a = 2 * math.pi * i / len(names)
        cams.append(look_at(n, (radius_m * math.cos(a), radius_m * math.sin(a), height_m), (0.0, 0.0, 1.0),
                            size=(w, h), focal_px=float(w)))
    return Rig(tuple(cams), metadata={"placeholder": True,
                                      "note": "placeholder geometry written by studiocap record: not a calibration"})


def parse_source(spec: str) -> tuple[str, list[str]]:
    """Split ``KIND:ARG[,ARG...]`` into ``(kind, args)``; ValueError with one clear line if bad."""
    if not isinstance(spec, str) or ":" not in spec:
        raise ValueError(f"SOURCE must be one of sim:N, aravis:ID[,ID...], gentl:CTI_PATH, v4l2:/dev/videoN[,...], "
                         f"files:DIR; got {spec!r}")
    kind, _, rest = spec.partition(":")
    if kind not in SOURCE_KINDS:
        raise ValueError(f"SOURCE kind must be one of {', '.join(SOURCE_KINDS)}; got {kind!r} in {spec!r}")
    args = [a for a in rest.split(",") if a] if kind not in ("gentl", "files") else ([rest] if rest else [])
    if not args:
        raise ValueError(f"SOURCE {spec!r} names no device")
    return kind, args


def open_source(spec: str, *, fps: float | None = None, size: tuple[int, int] | None = None,
                software_trigger: bool = False, rng: Any = None) -> list[Device]:
    """The devices of a SOURCE string (not yet opened).

    ``sim:N``: N simulated cameras on a hardware trigger line (real clock), default
    1004x1004 RGB8 at 25 fps; with ``software_trigger`` they wait for ``trigger()``
    (ms-scale delays and jitter) instead. ``software_trigger`` also arms Aravis cameras
    for it; the other back-ends have no software trigger. ``aravis:ID,...``: Aravis cameras (``fake:NAME`` for an
    in-process fake camera). ``gentl:CTI_PATH``: every device of the GenTL producer.
    ``v4l2:/dev/videoN,...``: V4L2 devices. ``files:DIR``: image sequences / videos.
    """
    kind, args = parse_source(spec)
    if kind == "sim":
        from .devices.simulated import RealClock, SimulatedRig

        try:
            n = int(args[0])
        except ValueError:
            raise ValueError(f"SOURCE sim:N needs a camera count, got {spec!r}") from None
        if n < 1 or len(args) != 1:
            raise ValueError(f"SOURCE sim:N needs one camera count >= 1, got {spec!r}")
        rig = SimulatedRig(n, size=size or (1004, 1004), fps=fps or 25.0,
                           trigger_mode="software" if software_trigger else "hardware",
                           clock=RealClock(), rng=rng, trigger_jitter_ns=2000.0, host_jitter_ns=200_000.0,
                           timestamp_jitter_ns=1000.0, software_delay_ns=1_500_000.0, software_jitter_ns=500_000.0,
                           n_buffers=8)
        return list(rig.cameras)
    if kind == "aravis":
        from .devices.aravis import AravisCamera

        return [AravisCamera(a, fps=fps, size=size, trigger="software" if software_trigger else "free") for a in args]
    if kind == "gentl":
        from .devices.gentl import open_gentl_devices

        return open_gentl_devices(args[0], fps=fps, size=size)
    if kind == "v4l2":
        from .devices.v4l2 import V4L2Camera

        return [V4L2Camera(a, fps=fps, size=size) for a in args]
    from .devices.files import open_folder_devices

    return open_folder_devices(args[0], fps=fps)


def _print_progress(p: RecordProgress, *, seconds: float, stream: Any = None) -> None:
    stream = stream or sys.stderr
    stream.write(f"\rrecord: {p.elapsed_s:6.1f}/{seconds:g} s  sets {p.sets:6d}  complete {p.complete_sets:6d}  "
                 f"written {p.written:7d}  dropped {p.dropped:5d}  queue {p.queued:3d}")
    stream.flush()


def record(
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
) -> RecordResult:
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
        Frame rate [1/s] of the cameras (the synchronizer's period); default the first
        device's ``fps`` once opened.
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
        Replace an existing take at ``out``.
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
    """
    devices = list(devices)
    if not devices:
        raise ValueError("devices must not be empty")
    seconds = check_positive(seconds, name="seconds")
    if fps is not None:
        fps = check_positive(fps, name="fps")
    names = [d.name for d in devices]
    if len(set(names)) != len(names):
        raise ValueError(f"device names must be distinct, got {names}")
    n_writers = check_int(n_writers, name="n_writers", minimum=1)
    check_choice(time_base, ("auto", "device", "host"), name="time_base")
    qmax = 4 * len(devices) if queue_frames is None else check_int(queue_frames, name="queue_frames", minimum=1)
    newline = progress is True
    if progress is True:
        progress = lambda p: _print_progress(p, seconds=seconds)  # noqa: E731

    with contextlib.ExitStack() as stack:
        for d in devices:
            stack.enter_context(d)  # open
        sizes = {d.name: tuple(d.size) for d in devices}
        if fps is None:
            dev_fps = getattr(devices[0], "fps", None)
            if not dev_fps:
                raise ValueError(f"the frame rate of {names[0]!r} is unknown: pass fps")
            fps = check_positive(float(dev_fps), name="fps")
        n_sets = max(1, int(round(seconds * fps)))
        if rig is None:
            size0 = sizes[names[0]]
            rig = placeholder_rig(names, size0)
            if any(sizes[n] != size0 for n in names):
                rig = Rig(tuple(look_at(c.name, c.centre, (0, 0, 1), size=sizes[c.name], focal_px=float(sizes[c.name][0]))
                                for c in rig.cameras), metadata=dict(rig.metadata))
            cam_names = names
        else:
            if not isinstance(rig, Rig):
                raise TypeError(f"rig must be a Rig, got {type(rig).__name__}")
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
        to_cam = dict(zip(names, cam_names))
        styles = {to_cam[d.name]: d.frame_id_style for d in devices}
        # software triggers come when the host sends them, not on a period: the n-th
        # frame of each camera answers the n-th trigger, so ids alone decide the set
        sync = Synchronizer(cam_names, fps=fps, by=by, tolerance=tolerance, frame_id_style=styles,
                            realign_after=None if software_trigger else 3,
                            align="first" if software_trigger and by == "frame_id" else "time")
        # flush_interval_s=0: take.toml follows every completed set (a small atomic rewrite,
        # ~0.2 ms), so a SIGKILL loses no complete set
        writer = TakeWriter(out, rig, fps=fps, image_ext=image_ext, jpeg_quality=jpeg_quality,
                            png_compression=png_compression, overwrite=overwrite, flush_interval_s=0.0,
                            metadata={"recorded_by": "studiocap record", "source_devices": names})
        writer.set_sync_summary({"complete": False, "max_skew_ms": 0.0})
        lock = threading.Lock()
        stop = threading.Event()
        q: queue.Queue = queue.Queue(maxsize=qmax)
        state = dict(written=0, dropped=0, overflow=0, incomplete=0, peak=0, max_set=-1)
        rejected: dict[str, int] = {}
        cam_max = {c: -1 for c in cam_names}
        metas: dict[str, list[FrameMeta]] = {c: [] for c in cam_names}
        assigned: list[tuple[str, int, int, FrameMeta]] = []
        pending: dict[int, tuple[Frame, int]] = {}  # id(meta) -> (frame, input index)
        errors: list[BaseException] = []
        overflow: list[Any] = []  # frames the queue refused under the lock: retried outside it
        shed: set[int] = set()  # sets given up whole when the writers fall behind

        def drop(cam: str, k: int) -> None:
            if k < n_sets:
                writer.mark_dropped(cam, k)
                state["dropped"] += 1

        def handle(events: list[Any]) -> None:
            # called with `lock` held
            for e in events:
                if isinstance(e, Assigned):
                    img, idx = pending.pop(id(e.meta))
                    if e.index >= n_sets:
                        img.release()
                        continue
                    state["max_set"] = max(state["max_set"], e.index)
                    cam_max[e.camera] = max(cam_max[e.camera], e.index)
                    if e.meta.status != "complete" and not keep_incomplete:
                        state["incomplete"] += 1
                        img.release()
                        drop(e.camera, e.index)
                        continue
                    if e.index in shed:  # a set given up under overload: no partial writes
                        state["overflow"] += 1
                        img.release()
                        drop(e.camera, e.index)
                        continue
                    try:
                        q.put_nowait((e.camera, e.index, img, idx, e.meta))
                    except queue.Full:
                        overflow.append((e.camera, e.index, img, idx, e.meta))
                    state["peak"] = max(state["peak"], q.qsize())
                elif isinstance(e, Dropped):
                    drop(e.camera, e.index)
                elif isinstance(e, Rejected):
                    held = pending.pop(id(e.meta), None)
                    if held is not None:
                        held[0].release()
                    rejected[e.reason] = rejected.get(e.reason, 0) + 1

        def acquire(dev: Device) -> None:
            cam = to_cam[dev.name]
            period_s = 1.0 / fps
            try:
                while not stop.is_set():
                    try:
                        frame: Frame = dev.fetch(fetch_timeout_s)
                    except TimeoutError:
                        continue
                    except EndOfStream:
                        return
                    # A frame that holds a buffer of the device's pool keeps it until it is
                    # written (no copy; the pool is the memory bound, its exhaustion an
                    # underrun the device counts); back-ends that hand over their own
                    # pixels (Aravis via gi, GenTL, V4L2, files) need no copy either.
                    meta = FrameMeta(cam, int(frame.frame_id), int(frame.host_timestamp_ns),
                                     None if frame.device_timestamp_ns is None else int(frame.device_timestamp_ns),
                                     frame.status)
                    with lock:
                        pending[id(meta)] = (frame, len(metas[cam]))
                        metas[cam].append(meta)
                        handle(sync.add(meta))
                        late = overflow[:]
                        overflow.clear()
                    # back-pressure: wait a little, then drop (recorded). Shedding whole sets
                    # waits only a quarter period: a longer wait stalls this camera's
                    # stream, whose buffers then overflow into scattered device underruns.
                    for item in late:
                        try:
                            q.put(item, timeout=period_s / 4 if shed_sets else period_s)
                        except queue.Full:
                            item[2].release()
                            with lock:
                                state["overflow"] += 1
                                drop(item[0], item[1])
                                if shed_sets:
                                    shed.add(item[1])
            except BaseException as exc:  # noqa: BLE001 - reported by the main thread
                errors.append(exc)
                stop.set()

        def write() -> None:
            try:
                while True:
                    item = q.get()
                    if item is None:
                        return
                    cam, k, frame, idx, meta = item
                    with lock:
                        skip = k in shed
                        if skip:
                            state["overflow"] += 1
                            drop(cam, k)
                    if skip:
                        frame.release()
                        continue
                    try:
                        writer.write_image(cam, k, frame.image)
                    finally:
                        frame.release()
                    writer.write_sync_rows([(k, cam, meta.host_timestamp_ns, meta.frame_id)])
                    with lock:
                        state["written"] += 1
                        assigned.append((cam, k, idx, meta))
            except BaseException as exc:  # noqa: BLE001
                errors.append(exc)
                stop.set()
                with contextlib.suppress(queue.Empty):  # unblock producers
                    while True:
                        it = q.get_nowait()
                        if it is not None:
                            it[2].release()

        writers = [threading.Thread(target=write, name=f"take-writer-{i}", daemon=True) for i in range(n_writers)]
        for t in writers:
            t.start()
        for d in devices:
            d.start()
        stack.callback(lambda: [d.stop() for d in devices])
        t_start = time.monotonic()
        threads = [threading.Thread(target=acquire, args=(d,), name=f"acquire-{d.name}", daemon=True) for d in devices]
        for t in threads:
            t.start()
        trig_next = time.monotonic()
        last_report = 0.0
        deadline = t_start + seconds + max(3.0, 10.0 / fps) + 2 * fetch_timeout_s
        t_done = None
        interrupted = False
        try:
            while not stop.is_set():
                now = time.monotonic()
                with lock:
                    if t_done is None and state["max_set"] >= n_sets - 1:
                        t_done = now  # the last set has begun: give the other cameras a few periods
                    everyone = all(v >= n_sets - 1 for v in cam_max.values())
                if (t_done is not None and (everyone or now > t_done + max(0.5, 3.0 / fps))) or now > deadline \
                        or not any(t.is_alive() for t in threads):
                    break
                if software_trigger and now >= trig_next:
                    for d in devices:
                        d.trigger()
                    trig_next += 1.0 / fps
                if progress and now - last_report >= 1.0:
                    last_report = now
                    with lock:
                        progress(RecordProgress(now - t_start, state["max_set"] + 1, writer.frames, state["written"],
                                                state["dropped"], q.qsize()))
                time.sleep(min(0.02, 0.25 / fps) if software_trigger else 0.02)
        except KeyboardInterrupt:
            # Ctrl-C: end the take at the sets begun so far, finished and consistent
            interrupted = True
            with lock:
                n_sets = max(1, state["max_set"] + 1)
        finally:
            stop.set()
            for t in threads:
                t.join(timeout=5 * fetch_timeout_s + 5)
            # stop the streams now: a camera left streaming while the writers drain
            # would count the frames nobody fetches as underruns
            for d in devices:
                with contextlib.suppress(Exception):
                    d.stop()
        counters = {to_cam[d.name]: d.counters for d in devices}
        wall = time.monotonic() - t_start
        if errors:  # a device or writer failed: end the take at the sets begun so far
            with lock:
                n_sets = max(1, state["max_set"] + 1)
        with lock:
            handle(sync.finish(n_sets))
            late = overflow[:]
            overflow.clear()
            for fr, _ in pending.values():  # frames still waiting for a timeline (none normally)
                fr.release()
            pending.clear()
        for item in late:
            q.put(item)
        for _ in writers:
            q.put(None)
        for t in writers:
            t.join()
        # The figures (skew, jitter) on device clocks mapped to the host's where every
        # frame has one: host arrival times carry transfer jitter and stall bursts that
        # say nothing of when the images were exposed. The sets were assigned live.
        base = "device" if time_base == "device" or (time_base == "auto" and has_device_time(metas)) else "host"
        if base == "device":
            mapped = device_time_on_host_clock(metas)
            assigned = [(c, k, i, mapped[c][i]) for c, k, i, _ in assigned]
        result = sync_result(cam_names, assigned, metas, n_sets=n_sets, counts={c: sync.counts(c) for c in cam_names},
                             period_ns=sync.period_fit_ns, by=by, tolerance=tolerance)
        summary = sync_summary(result, dropped=None)
        del summary["dropped"]  # the writer's own count of missing files fills it
        summary.update(complete=not errors, overflow=int(state["overflow"]), wall_s=round(wall, 3), time_base=base)
        if errors:
            summary["error"] = " ".join(str(errors[0]).split()) or type(errors[0]).__name__
        writer.set_sync_summary(summary)
        try:
            writer.close(frames=n_sets)
        except Exception:
            if errors:  # the original failure matters more (a full disk fails both)
                raise errors[0] from None
            raise
        if errors:
            raise errors[0]
        if plot and result.n_sets:
            plot_sync(result, Path(out) / "sync.png", title=str(Path(out).name))
        if progress:
            progress(RecordProgress(wall, n_sets, writer.frames, state["written"], state["dropped"], 0))
            if newline:
                sys.stderr.write("\n")
        if interrupted:
            raise KeyboardInterrupt(f"{out}: recording interrupted; the take holds {n_sets} frame sets")
    dropped = writer.dropped()
    return RecordResult(Path(out), writer.frames, state["written"], {c: len(v) for c, v in dropped.items()},
                        state["overflow"], state["incomplete"], rejected, counters, wall, state["peak"], result)
