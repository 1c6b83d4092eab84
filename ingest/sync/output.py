"""Synchronization output: the ``[sync]`` table of ``take.toml``, ``sync.csv`` rows, a PNG.

From a :class:`ingest.sync.statistics.SyncResult`: :func:`sync_summary` (the table),
:func:`sync_rows` (rows of ``sync.csv``, which :class:`ingest.take.TakeWriter` writes
with the csv module) and :func:`plot_sync` (matplotlib, Agg back-end).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from .statistics import SyncResult

__all__ = ["sync_summary", "sync_rows", "plot_sync"]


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
