"""Group frames of several cameras into synchronized frame sets (paper Sect. 4, recording).

Each camera delivers frames with a frame id (``gev16`` / ``u64`` / ``v4l2seq``, see
:mod:`ingest.devices.protocol`), a host timestamp and maybe a device timestamp. A
*frame set* (a take's frame index) holds at most one frame per camera, taken at one
instant. :class:`Synchronizer` assigns frames to sets online, as they arrive (the
recorder names each file by its set index at once):

- The timeline starts when every camera has delivered a first frame (or a few frames
  have queued up): set 0 is at the earliest of these times, and set ``k`` is expected at
  ``t0 + k * period``; the period is refined by a running least-squares fit of the
  assigned frames, so a rate that differs from the nominal one does not accumulate.
- ``by='frame_id'`` (trigger): after its first frame, a camera's set index follows its
  own frame ids (gap = drop, 16-bit wrap included), as with a hardware trigger where
  every pulse exposes every camera. A frame whose time strays from its set's expected
  time by more than ``tolerance`` periods waits; if ``realign_after`` frames in a row
  stray by the same number of sets, the camera is re-aligned by time (counted), else
  (a burst after a stall, a late frame) they keep the sets their ids give.
  ``align='first'`` (software trigger) puts every camera's first frame in set 0.
- ``by='timestamp'`` (approximate, like ROS message_filters' approximate-time policy
  with a pivot timeline): the set is the nearest expected time; a frame further than
  ``tolerance`` periods from it is not matched (counted as unmatched).
- Duplicates (an id seen again), reordering (an id that goes back) and collisions (two
  frames of one camera for one set) are detected and counted; a set that a camera has
  passed by more than ``reorder_window`` sets without a frame is declared dropped.

:func:`synchronize` runs the same logic over recorded metadata and adds per-camera
statistics (frame rate, jitter, clock drift against the host, drops) and the largest
inter-camera skew; :func:`sync_summary` makes the ``[sync]`` table of ``take.toml``,
:func:`sync_rows` the rows of ``sync.csv`` and :func:`plot_sync` a PNG.
"""

from __future__ import annotations

import heapq
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from toolkit.checks import check_choice, check_int, check_positive

from .devices.protocol import FRAME_ID_STYLES, frame_id_delta

__all__ = [
    "FrameMeta",
    "Assigned",
    "Dropped",
    "Rejected",
    "Synchronizer",
    "CameraSync",
    "SyncResult",
    "synchronize",
    "sync_result",
    "device_time_on_host_clock",
    "has_device_time",
    "sync_summary",
    "sync_rows",
    "plot_sync",
    "SYNC_MODES",
]

SYNC_MODES = ("frame_id", "timestamp")


class FrameMeta(NamedTuple):
    """What synchronization needs of a frame (no pixels).

    ``timestamp_ns`` is the time used for matching (host time, or device time mapped to
    the host clock); ``device_timestamp_ns`` is kept for the drift estimate.
    """

    camera: str
    frame_id: int
    host_timestamp_ns: int
    device_timestamp_ns: int | None = None
    status: str = "complete"

    @classmethod
    def of(cls, frame: Any) -> "FrameMeta":
        """The metadata of a :class:`ingest.devices.protocol.Frame`."""
        return cls(frame.camera, int(frame.frame_id), int(frame.host_timestamp_ns),
                   None if frame.device_timestamp_ns is None else int(frame.device_timestamp_ns), frame.status)


class Assigned(NamedTuple):
    """Event: ``meta`` is camera ``camera``'s frame of set ``index``."""

    camera: str
    index: int
    meta: FrameMeta


class Dropped(NamedTuple):
    """Event: camera ``camera`` has no frame for set ``index`` (declared once, final)."""

    camera: str
    index: int


class Rejected(NamedTuple):
    """Event: ``meta`` belongs to no set; ``reason`` in {'duplicate', 'collision', 'late', 'unmatched', 'early'}."""

    camera: str
    reason: str
    meta: FrameMeta


@dataclass
class _Cam:
    style: str
    last_id: int | None = None  # highest id seen (in unwrapped order)
    u_last: int = 0  # unwrapped value of last_id
    u0: int = 0  # unwrapped id of the camera's set-0 reference
    s0: int | None = None  # set index of u0
    seen: set[int] = field(default_factory=set)  # unwrapped ids within the window
    filled: set[int] = field(default_factory=set)  # set indices >= resolved
    resolved: int = 0  # every set below this is decided for this camera
    max_set: int = -1
    held: list[tuple[FrameMeta, int, int, int, int]] = field(default_factory=list)  # (meta, u, k by id, shift, k by time)
    counts: dict[str, int] = field(default_factory=lambda: dict(
        duplicates=0, reordered=0, collisions=0, late=0, unmatched=0, early=0, realigned=0, id_gaps=0,
        incomplete=0, assigned=0, dropped=0))


class Synchronizer:
    """Online assignment of frames to frame sets (see the module docstring).

    Parameters
    ----------
    cameras : sequence of str
        Camera names.
    fps : float
        Nominal frame rate [1/s].
    by : {'frame_id', 'timestamp'}
    tolerance : float
        Largest distance of a frame from its set's expected time, in periods (0 < t <= 0.5).
    frame_id_style : str or mapping camera -> str
        ``'gev16'``, ``'u64'`` or ``'v4l2seq'``.
    reorder_window : int
        Sets a camera may run ahead before a set it lacks is declared dropped.
    start_after : int
        Frames queued before the timeline starts even if a camera is still silent.
    realign_after : int or None
        ``by='frame_id'``: consecutive frames off their expected time by the same number
        of sets before the camera is re-aligned by time. None: never (software-triggered
        cameras, whose frame times follow the irregular triggers, not a period).
    align : {'time', 'first'}
        How a camera's first frame finds its set: by its time on the timeline, or
        ``'first'``: it is set 0 (software trigger: the first frame of every camera
        answers the first trigger; a camera that lost that frame is then off by one).
    """

    def __init__(self, cameras: Sequence[str], *, fps: float, by: str = "frame_id", tolerance: float = 0.25,
                 frame_id_style: str | Mapping[str, str] = "gev16", reorder_window: int = 2,
                 start_after: int | None = None, realign_after: int | None = 3, align: str = "time") -> None:
        cams = list(cameras)
        if not cams or len(set(cams)) != len(cams):
            raise ValueError(f"cameras must be distinct names, got {cams!r}")
        self.cameras = cams
        self.period_ns = 1e9 / check_positive(fps, name="fps")
        self.by = check_choice(by, SYNC_MODES, name="by")
        tol = check_positive(tolerance, name="tolerance")
        if tol > 0.5:
            raise ValueError(f"tolerance must be <= 0.5 periods, got {tolerance}")
        self.tolerance = tol
        styles = {c: frame_id_style for c in cams} if isinstance(frame_id_style, str) else dict(frame_id_style)
        for c in cams:
            check_choice(styles.get(c), FRAME_ID_STYLES, name=f"frame_id_style[{c!r}]")
        self.reorder_window = check_int(reorder_window, name="reorder_window", minimum=0)
        self.start_after = 3 * len(cams) if start_after is None else check_int(start_after, name="start_after", minimum=1)
        self.align = check_choice(align, ("time", "first"), name="align")
        if self.align == "first" and self.by != "frame_id":
            raise ValueError("align='first' needs by='frame_id'")
        self.realign_after = None if realign_after is None else check_int(realign_after, name="realign_after", minimum=1)
        self._cams = {c: _Cam(styles[c]) for c in cams}
        self._pending: list[FrameMeta] = []
        self._t0: float | None = None
        # running least squares t = t0 + a + b k over assigned frames (k, t - t0)
        self._sums = np.zeros(5)  # n, sum k, sum t, sum kk, sum kt
        self.period_fit_ns = self.period_ns
        self._offset_fit_ns = 0.0

    @property
    def started(self) -> bool:
        return self._t0 is not None

    @property
    def t0_ns(self) -> float | None:
        return self._t0

    def expected_time_ns(self, index: int) -> float:
        """Expected time of set ``index`` [ns] (after the timeline started)."""
        if self._t0 is None:
            raise RuntimeError("the timeline has not started yet")
        return self._t0 + self._offset_fit_ns + index * self.period_fit_ns

    def counts(self, cam: str) -> dict[str, int]:
        """Per-camera event counts (duplicates, reordered, collisions, late, unmatched, ...)."""
        return dict(self._cams[cam].counts)

    def add(self, meta: FrameMeta) -> list[Assigned | Dropped | Rejected]:
        """Take one frame's metadata; return the events it settles."""
        if not isinstance(meta, FrameMeta):
            raise TypeError(f"meta must be a FrameMeta, got {type(meta).__name__}")
        if meta.camera not in self._cams:
            raise ValueError(f"meta.camera must be one of {self.cameras}, got {meta.camera!r}")
        if self._t0 is None:
            self._pending.append(meta)
            have = {m.camera for m in self._pending}
            if len(have) < len(self.cameras) and len(self._pending) < self.start_after:
                return []
            self._t0 = float(min(m.host_timestamp_ns for m in self._pending))
            out: list[Assigned | Dropped | Rejected] = []
            for m in sorted(self._pending, key=lambda m: m.host_timestamp_ns):
                out += self._place(m)
            self._pending = []
            return out
        return self._place(meta)

    def _unwrap(self, cs: _Cam, fid: int) -> int:
        if cs.last_id is None:
            cs.last_id, cs.u_last = fid, 0
            return 0
        d = frame_id_delta(cs.last_id, fid, cs.style)
        u = cs.u_last + d
        if d > 0:
            cs.last_id, cs.u_last = fid, u
        return u

    def _place(self, m: FrameMeta) -> list[Assigned | Dropped | Rejected]:
        cs = self._cams[m.camera]
        assert self._t0 is not None
        prev_last = cs.u_last if cs.last_id is not None else None
        u = self._unwrap(cs, m.frame_id)
        if u in cs.seen:
            cs.counts["duplicates"] += 1
            return [Rejected(m.camera, "duplicate", m)]
        if prev_last is not None:
            if u < prev_last:
                cs.counts["reordered"] += 1
                cs.counts["id_gaps"] -= 1  # it fills a gap counted when its successor came
            elif u > prev_last + 1:
                cs.counts["id_gaps"] += u - prev_last - 1
        t = float(m.host_timestamp_ns)
        by_time = round((t - self._t0 - self._offset_fit_ns) / self.period_fit_ns)
        tol = self.tolerance * self.period_fit_ns
        forward = prev_last is None or u > prev_last
        if self.by == "frame_id" and cs.s0 is not None:
            k = cs.s0 + (u - cs.u0)
            # A late arrival (a stall's burst, a reordered frame) strays once or by varying
            # amounts; only a steady shift over `realign_after` frames means the camera's
            # ids no longer follow the timeline (a lost first frame, a restart). Frames off
            # the timeline wait (held) until that is decided, so none lands in a wrong set.
            shift = by_time - k
            off = abs(t - self.expected_time_ns(k)) > tol
            if off and shift != 0 and self.realign_after is not None and forward:
                out = self._flush_held(cs) if cs.held and cs.held[-1][3] != shift else []
                cs.seen.add(u)
                cs.held.append((m, u, k, shift, by_time))
                if len(cs.held) >= self.realign_after:
                    cs.counts["realigned"] += 1
                    held, cs.held = cs.held, []
                    cs.s0, cs.u0 = held[-1][4], held[-1][1]
                    for hm, hu, _, _, hb in held:
                        out += self._commit(cs, hm, hu, hb, True)
                return out
            return self._flush_held(cs) + self._commit(cs, m, u, k, forward)
        if self.align == "first" and cs.s0 is None:
            cs.s0, cs.u0 = 0, u
            return self._commit(cs, m, u, 0, forward)
        k = by_time
        if self.by == "timestamp" and abs(t - self.expected_time_ns(k)) > tol:
            cs.counts["unmatched"] += 1
            cs.seen.add(u)
            return [Rejected(m.camera, "unmatched", m)]
        if cs.s0 is None:
            cs.s0, cs.u0 = k, u
        return self._commit(cs, m, u, k, forward)

    def _flush_held(self, cs: _Cam) -> list[Assigned | Dropped | Rejected]:
        # the held frames were a transient: they keep the sets their ids give
        held, cs.held = cs.held, []
        out: list[Assigned | Dropped | Rejected] = []
        for hm, hu, hk, _, _ in held:
            out += self._commit(cs, hm, hu, hk, True)
        return out

    def _commit(self, cs: _Cam, m: FrameMeta, u: int, k: int, forward: bool) -> list[Assigned | Dropped | Rejected]:
        cs.seen.add(u)
        if k < 0:
            cs.counts["early"] += 1
            return [Rejected(m.camera, "early", m)]
        if k < cs.resolved:
            cs.counts["late"] += 1
            return [Rejected(m.camera, "late", m)]
        if k in cs.filled:
            cs.counts["collisions"] += 1
            return [Rejected(m.camera, "collision", m)]
        cs.filled.add(k)
        cs.max_set = max(cs.max_set, k)
        cs.counts["assigned"] += 1
        if m.status != "complete":
            cs.counts["incomplete"] += 1
        t = float(m.host_timestamp_ns)
        assert self._t0 is not None
        if abs(t - self.expected_time_ns(k)) <= self.tolerance * self.period_fit_ns and forward:
            self._fit(k, t - self._t0)  # late arrivals would bias the timeline
        out: list[Assigned | Dropped | Rejected] = [Assigned(m.camera, k, m)]
        out += self._resolve(cs, m.camera, cs.max_set - self.reorder_window)
        return out

    def _fit(self, k: int, dt: float) -> None:
        s = self._sums
        s += (1.0, k, dt, k * k, k * dt)
        n, sk, st, skk, skt = s
        den = n * skk - sk * sk
        if n >= 4 and den > 0:
            b = (n * skt - sk * st) / den
            if abs(b / self.period_ns - 1) < 0.05:  # a sane rate: refine; else keep nominal
                self.period_fit_ns = b
                self._offset_fit_ns = (st - b * sk) / n

    def _resolve(self, cs: _Cam, cam: str, upto: int) -> list[Dropped]:
        # decide every set below `upto` for this camera: filled ones are done, others dropped
        out = []
        while cs.resolved < upto:
            k = cs.resolved
            if k in cs.filled:
                cs.filled.discard(k)
            else:
                cs.counts["dropped"] += 1
                out.append(Dropped(cam, k))
            cs.resolved += 1
        if len(cs.seen) > 4096:  # keep the duplicate window bounded
            lo = cs.u_last - 2048
            cs.seen = {x for x in cs.seen if x >= lo}
        return out

    def finish(self, n_sets: int | None = None) -> list[Assigned | Dropped | Rejected]:
        """End of stream: decide every remaining set below ``n_sets``.

        ``n_sets`` defaults to one past the highest set any camera filled. Frames still
        waiting for the timeline to start are placed first.
        """
        out: list[Assigned | Dropped | Rejected] = []
        if self._t0 is None and self._pending:
            self._t0 = float(min(m.host_timestamp_ns for m in self._pending))
            for m in sorted(self._pending, key=lambda m: m.host_timestamp_ns):
                out += self._place(m)
            self._pending = []
        for cs in self._cams.values():
            out += self._flush_held(cs)
        top = max((cs.max_set for cs in self._cams.values()), default=-1) + 1
        n = top if n_sets is None else check_int(n_sets, name="n_sets", minimum=0)
        for c, cs in self._cams.items():
            out += self._resolve(cs, c, n)
        self.n_sets = n
        return out


# -- offline analysis ------------------------------------------------------------------
class CameraSync(NamedTuple):
    """Per-camera synchronization figures.

    Attributes
    ----------
    fps : float
        Measured frame rate [1/s] (from the fit of host time against set index).
    jitter_ms : float
        Standard deviation of the camera's host times about their linear fit [ms].
    drift_ppm : float
        Rate of the device clock against the host clock, minus one [ppm] (NaN without
        device timestamps).
    dropped : int
        Sets without a frame from this camera.
    duplicates, reordered, collisions, unmatched, late, early, realigned, incomplete : int
        Event counts (see :class:`Synchronizer`).
    id_gaps : int
        Frames missing according to the camera's own frame ids.
    """

    fps: float
    jitter_ms: float
    drift_ppm: float
    dropped: int
    duplicates: int
    reordered: int
    collisions: int
    unmatched: int
    late: int
    early: int
    realigned: int
    incomplete: int
    id_gaps: int


class SyncResult(NamedTuple):
    """Result of :func:`synchronize`.

    Attributes
    ----------
    cameras : list of str
    n_sets : int
        Number of frame sets (take frames).
    table : (n_sets, n_cameras) int
        Index of each camera's frame (into its input sequence) in each set, -1 if dropped.
    timestamps_ns : (n_sets, n_cameras) int64
        Matching time of each assigned frame, -1 if dropped.
    frame_ids : (n_sets, n_cameras) int64
        Device frame id of each assigned frame, -1 if dropped.
    skew_ms : (n_sets,) float
        Largest time difference between the cameras' frames of each set [ms] (NaN for
        sets with fewer than two frames).
    max_skew_ms : float
        The largest of ``skew_ms`` (0 if undefined everywhere).
    per_camera : dict str -> CameraSync
    period_ns : float
        Fitted frame period [ns].
    by : str
    tolerance : float
    """

    cameras: list[str]
    n_sets: int
    table: np.ndarray
    timestamps_ns: np.ndarray
    frame_ids: np.ndarray
    skew_ms: np.ndarray
    max_skew_ms: float
    per_camera: dict[str, CameraSync]
    period_ns: float
    by: str
    tolerance: float


def _fit_line(x: np.ndarray, y: np.ndarray, *, robust: bool = True, max_points: int = 1000) -> tuple[float, float, np.ndarray]:
    # y = a + b x. Robust: the Theil-Sen estimator (scipy.stats.theilslopes: median of
    # pairwise slopes, median intercept), which ignores up to ~29 % of outliers such as
    # late arrivals after a stall or a reordered frame; on at most `max_points` evenly
    # spread points (it is quadratic). Else least squares (numpy.polyfit). Centred for
    # precision on ns values. Returns the residuals of all points.
    if len(x) < 2:
        return (float(y[0]) if len(y) else 0.0), math.nan, np.zeros(len(y))
    xm, ym = float(x.mean()), float(y.mean())
    xc, yc = x - xm, y - ym
    if robust:
        from scipy.stats import theilslopes

        idx = np.linspace(0, len(x) - 1, min(len(x), max_points)).round().astype(int)
        b, _, _, _ = theilslopes(yc[idx], xc[idx])
        a = float(np.median(yc - b * xc))
    else:
        b, a = np.polyfit(xc, yc, 1)
    res = yc - (a + b * xc)
    return float(ym + a - b * xm), float(b), res


def has_device_time(frames: Mapping[str, Sequence[FrameMeta]]) -> bool:
    """Whether every frame of every camera has a device timestamp (and there is a frame)."""
    return any(len(v) for v in frames.values()) and all(
        m.device_timestamp_ns is not None for v in frames.values() for m in v)


def device_time_on_host_clock(frames: Mapping[str, Sequence[FrameMeta]]) -> dict[str, list[FrameMeta]]:
    """Each frame's device timestamp mapped to the host clock, as its ``host_timestamp_ns``.

    Per camera, a robust linear fit ``host = a + b * device`` (clock offset and drift;
    late arrivals, such as a stall's burst, are left out of the fit) maps the device
    clock onto the host's: the result keeps the device clock's precision (no transfer
    jitter) on the host's time base, so that cameras can be compared.

    Raises
    ------
    ValueError
        If a frame lacks a device timestamp.
    """
    out = {}
    for c, seq in frames.items():
        seq = list(seq)
        if any(m.device_timestamp_ns is None for m in seq):
            raise ValueError(f"time_base='device' needs device timestamps, camera {c!r} has frames without")
        if len(seq) >= 2:
            dev = np.array([m.device_timestamp_ns for m in seq], dtype=np.float64)
            host = np.array([m.host_timestamp_ns for m in seq], dtype=np.float64)
            a, b, _ = _fit_line(dev, host)
            seq = [m._replace(host_timestamp_ns=int(round(a + b * d))) for m, d in zip(seq, dev)]
        out[c] = seq
    return out


def synchronize(
    frames: Mapping[str, Sequence[FrameMeta]],
    *,
    fps: float,
    by: str = "frame_id",
    tolerance: float = 0.25,
    time_base: str = "host",
    frame_id_style: str | Mapping[str, str] = "gev16",
    n_sets: int | None = None,
    reorder_window: int = 2,
) -> SyncResult:
    """Group recorded frames into frame sets and measure the synchronization.

    Parameters
    ----------
    frames : mapping camera -> sequence of FrameMeta
        Each camera's frames in arrival order.
    fps : float
        Nominal frame rate [1/s].
    by : {'frame_id', 'timestamp'}
        See :class:`Synchronizer`.
    tolerance : float
        Matching tolerance in frame periods.
    time_base : {'host', 'device'}
        ``'device'``: map each camera's device timestamps to the host clock (a linear fit
        of host against device time per camera, removing transfer jitter) and match on those.
    frame_id_style : str or mapping camera -> str
    n_sets : int, optional
        Number of sets; default one past the highest set filled.

    Returns
    -------
    SyncResult
    """
    cams = list(frames)
    check_choice(time_base, ("host", "device"), name="time_base")
    for c in cams:
        for m in frames[c]:
            if not isinstance(m, FrameMeta):
                raise TypeError(f"frames[{c!r}] must hold FrameMeta, got {type(m).__name__}")
    metas = device_time_on_host_clock(frames) if time_base == "device" else {c: list(frames[c]) for c in cams}
    sync = Synchronizer(cams, fps=fps, by=by, tolerance=tolerance, frame_id_style=frame_id_style,
                        reorder_window=reorder_window)
    # merge the cameras by time, keeping each camera's own arrival order (a reordered
    # frame must reach the synchronizer after its successor, as it did live)
    order = heapq.merge(*[[(m.host_timestamp_ns, ci, i) for i, m in enumerate(metas[c])] for ci, c in enumerate(cams)],
                        key=lambda x: x[0])
    index_of = {}
    events: list[Any] = []
    for _, ci, i in order:
        m = metas[cams[ci]][i]
        evs = sync.add(m)
        events += evs
        index_of[id(m)] = i
    events += sync.finish(n_sets)
    assigned = [(e.camera, e.index, index_of[id(e.meta)], e.meta) for e in events if isinstance(e, Assigned)]
    return sync_result(cams, assigned, frames, n_sets=sync.n_sets, counts={c: sync.counts(c) for c in cams},
                       period_ns=sync.period_fit_ns, by=by, tolerance=tolerance)


def sync_result(
    cameras: Sequence[str],
    assigned: Iterable[tuple[str, int, int, FrameMeta]],
    frames: Mapping[str, Sequence[FrameMeta]],
    *,
    n_sets: int,
    counts: Mapping[str, Mapping[str, int]] | None = None,
    period_ns: float,
    by: str,
    tolerance: float,
) -> SyncResult:
    """Measure a finished assignment of frames to sets (what :func:`synchronize` returns).

    Parameters
    ----------
    cameras : sequence of str
    assigned : iterable of (camera, set index, input index, FrameMeta)
        The frames kept, each with its set and its index in ``frames[camera]``; sets at
        or past ``n_sets`` are ignored.
    frames : mapping camera -> sequence of FrameMeta
        Every frame received (for the drift estimate, which uses device timestamps).
    n_sets : int
    counts : mapping camera -> event counts, optional
        :meth:`Synchronizer.counts` of each camera.
    period_ns, by, tolerance
        Recorded in the result.
    """
    cams = list(cameras)
    n = check_int(n_sets, name="n_sets", minimum=0)
    table = np.full((n, len(cams)), -1, dtype=np.int64)
    ts = np.full((n, len(cams)), -1, dtype=np.int64)
    ids = np.full((n, len(cams)), -1, dtype=np.int64)
    col = {c: j for j, c in enumerate(cams)}
    for cam, k, i, meta in assigned:
        if 0 <= k < n:
            j = col[cam]
            table[k, j] = i
            ts[k, j] = meta.host_timestamp_ns
            ids[k, j] = meta.frame_id
    skew = np.full(n, np.nan)
    for k in range(n):
        v = ts[k][ts[k] >= 0]
        if len(v) >= 2:
            skew[k] = (v.max() - v.min()) / 1e6
    per = {}
    zero = dict.fromkeys(("duplicates", "reordered", "collisions", "unmatched", "late", "early", "realigned",
                          "incomplete", "id_gaps"), 0)
    for j, c in enumerate(cams):
        have = table[:, j] >= 0
        kk = np.nonzero(have)[0].astype(np.float64)
        tt = ts[have, j].astype(np.float64)
        _, b, res = _fit_line(kk, tt) if len(kk) else (0.0, math.nan, np.zeros(0))
        drift = math.nan
        raw = [m for m in frames.get(c, ()) if m.device_timestamp_ns is not None]
        if len(raw) >= 2 and len(raw) == len(frames[c]):
            _, slope, _ = _fit_line(np.array([m.host_timestamp_ns for m in raw], np.float64),
                                    np.array([m.device_timestamp_ns for m in raw], np.float64))
            drift = (slope - 1.0) * 1e6
        cnt = {**zero, **dict((counts or {}).get(c, {}))}
        per[c] = CameraSync(
            fps=1e9 / b if b and math.isfinite(b) and b > 0 else math.nan,
            jitter_ms=float(np.std(res) / 1e6) if len(res) else math.nan,
            drift_ppm=float(drift),
            dropped=int(np.count_nonzero(~have)),
            duplicates=cnt["duplicates"], reordered=cnt["reordered"], collisions=cnt["collisions"],
            unmatched=cnt["unmatched"], late=cnt["late"], early=cnt["early"], realigned=cnt["realigned"],
            incomplete=cnt["incomplete"], id_gaps=cnt["id_gaps"])
    finite = skew[np.isfinite(skew)]
    return SyncResult(cams, n, table, ts, ids, skew, float(finite.max()) if finite.size else 0.0, per,
                      float(period_ns), by, float(tolerance))


def _clean(x: float) -> float:
    return float(x) if math.isfinite(x) else -1.0


def sync_summary(result: SyncResult, *, dropped: Mapping[str, int] | None = None) -> dict[str, Any]:
    """The ``[sync]`` table of ``take.toml`` from a :class:`SyncResult`.

    Holds ``dropped = {cam = n}`` (overridable with the counts of missing files),
    ``max_skew_ms``, ``mean_skew_ms``, the method and per-camera tables ``fps``,
    ``jitter_ms``, ``drift_ppm`` (-1 where unknown), ``duplicates``, ``reordered``,
    ``incomplete``, ``unmatched``.
    """
    if not isinstance(result, SyncResult):
        raise TypeError(f"result must be a SyncResult, got {type(result).__name__}")
    per = result.per_camera
    finite = result.skew_ms[np.isfinite(result.skew_ms)]
    out: dict[str, Any] = {
        "dropped": {c: int(per[c].dropped) for c in result.cameras} if dropped is None
        else {c: int(dropped[c]) for c in result.cameras},
        "max_skew_ms": round(float(result.max_skew_ms), 6),
        "mean_skew_ms": round(float(finite.mean()), 6) if finite.size else 0.0,
        "by": result.by,
        "tolerance_periods": result.tolerance,
        "period_ms": round(float(result.period_ns) / 1e6, 6),
    }
    for key in ("fps", "jitter_ms", "drift_ppm"):
        out[key] = {c: round(_clean(getattr(per[c], key)), 6) for c in result.cameras}
    for key in ("duplicates", "reordered", "incomplete", "unmatched", "collisions", "late", "id_gaps"):
        out[key] = {c: int(getattr(per[c], key)) for c in result.cameras}
    return out


def sync_rows(result: SyncResult) -> list[tuple[int, str, int, int]]:
    """Rows ``(frame, cam, timestamp_ns, device_frame_id)`` of ``sync.csv``, one per assigned frame."""
    rows = []
    for k in range(result.n_sets):
        for j, c in enumerate(result.cameras):
            if result.table[k, j] >= 0:
                rows.append((k, c, int(result.timestamps_ns[k, j]), int(result.frame_ids[k, j])))
    return rows


def plot_sync(result: SyncResult, path: Any, *, title: str = "synchronization") -> None:
    """Write a PNG: each camera's offset from its set's mean time [ms] per set, drops marked.

    Uses matplotlib's Agg back-end (no display needed).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 5), dpi=100)
    ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    ts = result.timestamps_ns.astype(np.float64)
    ts[result.table < 0] = np.nan
    with warnings.catch_warnings():  # a set every camera dropped has no mean: NaN, not a warning
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(ts, axis=1) if result.n_sets else np.zeros(0)
    k = np.arange(result.n_sets)
    for j, c in enumerate(result.cameras):
        d = np.nonzero(result.table[:, j] < 0)[0]
        ax.plot(k, (ts[:, j] - mean) / 1e6, ".", ms=2, label=f"{c} ({d.size} dropped)")
        if d.size:
            ax2.plot(d, np.full(d.size, j), "x", color="red", ms=4)
    ax.set_ylabel("offset from set mean [ms]")
    ax.set_title(f"{title}: {result.n_sets} sets, max skew {result.max_skew_ms:.3f} ms")
    if len(result.cameras) <= 12:
        ax.legend(fontsize=7, ncol=4, loc="upper right")
    ax2.set_yticks(range(len(result.cameras)), result.cameras, fontsize=6)
    ax2.set_ylim(-0.5, len(result.cameras) - 0.5)
    ax2.set_xlabel("frame set")
    ax2.set_ylabel("dropped")
    fig.tight_layout()
    fig.savefig(path)
