"""Camera back-ends behind one small device protocol (see ``ingest.devices.protocol``).

- :mod:`~ingest.devices.protocol`: the ``Device`` protocol, ``Frame``, ``Counters``,
  ``BufferPool`` and the frame-id arithmetic (``gev16`` / ``u64`` / ``v4l2seq``).
- :mod:`~ingest.devices.clock`: real and virtual clocks (devices and the recorder).
- :mod:`~ingest.devices.simulated`: the simulated driver (triggers, faults, cameras, rig).
- :mod:`~ingest.devices.frame_sources`: its pixels (pattern with a bar code, a take's frames).
- :mod:`~ingest.devices.files`: image sequences and video files.
- :mod:`~ingest.devices.aravis`: GenICam cameras through Aravis (optional: PyGObject + gir1.2-aravis-0.8).
- :mod:`~ingest.devices.gentl`: GenTL producers through harvesters (optional).
- :mod:`~ingest.devices.v4l2`: V4L2 devices through linuxpy (optional), OpenCV fallback.

The optional back-ends import their dependencies only when a device is created and
then raise ``BackendUnavailable`` (a ValueError) saying what to install.
"""

from .protocol import (
    FRAME_ID_STYLES,
    BackendUnavailable,
    BufferPool,
    Counters,
    Device,
    EndOfStream,
    Frame,
    TriggerNotSupported,
    frame_id_advance,
    frame_id_delta,
    frame_id_gap,
)

__all__ = [
    "FRAME_ID_STYLES",
    "BackendUnavailable",
    "BufferPool",
    "Counters",
    "Device",
    "EndOfStream",
    "Frame",
    "TriggerNotSupported",
    "frame_id_advance",
    "frame_id_delta",
    "frame_id_gap",
]
