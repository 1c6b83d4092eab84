"""Online assignment of frames to frame sets as they arrive (paper Sect. 4, recording).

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

The offline statistics are in :mod:`ingest.sync.statistics`, the ``take.toml`` /
``sync.csv`` / PNG output in :mod:`ingest.sync.output`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from toolkit.checks import check_choice, check_int, check_positive

from ..devices.protocol import FRAME_ID_STYLES, frame_id_delta

__all__ = ["FrameMeta", "Assigned", "Dropped", "Rejected", "Synchronizer", "SYNC_MODES"]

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
    align : {'time', 'first', 'id'}
        How a camera's first frame finds its set: by its time on the timeline, or
        ``'first'``: it is set 0 (software trigger: the first frame of every camera
        answers the first trigger; a camera that lost that frame is then off by one), or
        ``'id'``: its frame id is its set (recorded footage, whose ids are frame numbers
        on one numbering for all cameras: ``record files:``).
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
        self.align = check_choice(align, ("time", "first", "id"), name="align")
        if self.align != "time" and self.by != "frame_id":
            raise ValueError(f"align={self.align!r} needs by='frame_id'")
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
        if self.align != "time" and cs.s0 is None:
            cs.s0, cs.u0 = (0 if self.align == "first" else int(m.frame_id)), u
            return self._commit(cs, m, u, cs.s0, forward)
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
