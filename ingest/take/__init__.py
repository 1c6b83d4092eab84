"""The take folder of ``../shared/FORMATS.md``: synchronized multi-view footage on disk.

A take is a folder::

    take/
      take.toml                 # [take] format, fps, frames, cameras, rig, init_frames; [sync] optional
      rig.toml                  # toolkit.camera rig file
      images/<cam>/<frame>.png  # or .jpg; frame written %06d, 0-based
      masks/<cam>/<frame>.png   # optional silhouettes, 0 = background, 255 = person
      background/<cam>.png      # optional clean plate of the empty studio
      sync.csv                  # optional: frame,cam,timestamp_ns,device_frame_id

A frame that a camera dropped has no file in that camera's folder: readers report it
(:meth:`Take.dropped`) and carry on. The package holds

- :mod:`ingest.take.format`: the format tag, frame file names, ``sync.csv`` columns,
  what a take may reference, the errors;
- :mod:`ingest.take.reader`: the lazy reader :class:`Take` and :func:`write_mask`;
- :mod:`ingest.take.writer`: the incremental writer :class:`TakeWriter` that the
  recorder (paper Sect. 4) and the importer use, a take readable at every instant.

Every public name is importable from ``ingest.take`` itself.

Images in memory are RGB ``(h, w, 3)`` uint8 (a Mono8 camera may hand ``(h, w)`` uint8 to
the writer; it is stored as a single-channel PNG and read back as grey RGB); masks in
memory are ``(h, w)`` bool. Conversion to OpenCV's BGR happens only at the cv2 call.
"""

from .format import (
    SYNC_CSV_HEADER,
    TAKE_FORMAT,
    DroppedFrameError,
    TakeError,
    TakeSummary,
    frame_file_name,
)
from .reader import Take, write_mask
from .writer import TakeWriter, interrupted_take_note, trim_to_complete_frames

__all__ = [
    "TAKE_FORMAT",
    "SYNC_CSV_HEADER",
    "TakeError",
    "DroppedFrameError",
    "Take",
    "TakeWriter",
    "interrupted_take_note",
    "trim_to_complete_frames",
    "TakeSummary",
    "frame_file_name",
    "write_mask",
]
