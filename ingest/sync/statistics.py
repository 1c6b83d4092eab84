"""Offline synchronization statistics of recorded frames (paper Sect. 4, recording).

:func:`synchronize` runs the online assignment (:class:`ingest.sync.online.Synchronizer`)
over recorded metadata and :func:`sync_result` measures a finished assignment: per
camera the frame rate, jitter, clock drift against the host and drops, and the largest
inter-camera skew (:class:`SyncResult`). :func:`device_time_on_host_clock` maps device
timestamps to the host clock (a robust line per camera).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from toolkit.checks import check_choice, check_int, check_positive

from .online import Assigned, FrameMeta, Synchronizer

__all__ = ["CameraSync", "SyncResult", "synchronize", "sync_result", "device_time_on_host_clock", "has_device_time"]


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
