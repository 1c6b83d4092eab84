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
