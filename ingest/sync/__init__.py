"""Group frames of several cameras into synchronized frame sets (paper Sect. 4, recording).

- :mod:`ingest.sync.online`: :class:`Synchronizer`, the online assignment of frames to
  sets as they arrive (the recorder names each file by its set index at once), and the
  events it emits (:class:`Assigned`, :class:`Dropped`, :class:`Rejected`);
- :mod:`ingest.sync.statistics`: :func:`synchronize` over recorded metadata and
  :func:`sync_result`, per-camera rate, jitter, drift, drops and the largest skew;
- :mod:`ingest.sync.output`: the ``[sync]`` table of ``take.toml`` (:func:`sync_summary`),
  the rows of ``sync.csv`` (:func:`sync_rows`) and a PNG (:func:`plot_sync`).

Every public name is importable from ``ingest.sync`` itself.
"""

from .online import SYNC_MODES, Assigned, Dropped, FrameMeta, Rejected, Synchronizer
from .output import plot_sync, sync_rows, sync_summary
from .statistics import CameraSync, SyncResult, device_time_on_host_clock, has_device_time, sync_result, synchronize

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
