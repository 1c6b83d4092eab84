"""Camera sources of the recorder: ``KIND:ARG`` strings, the devices they open, a stand-in rig.

Sources (:func:`open_source`): ``sim:N`` (simulated hardware-triggered rig),
``aravis:ID[,ID...]``, ``gentl:CTI_PATH``, ``v4l2:/dev/videoN[,...]`` and ``files:DIR``
(a folder per camera of images, or videos). Without a rig the take gets a placeholder
rig (:func:`placeholder_rig`): cameras on a circle looking at the centre, *not* a
calibration. Rates and image sizes are checked here (:func:`check_fps`,
:func:`check_image_size`), before any buffer is allocated (paper Sect. 4, recording).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from toolkit.camera import Rig, look_at
from toolkit.checks import (
    MAX_FPS,
    MAX_IMAGE_PIXELS,
    MAX_IMAGE_SIDE,
    MIN_FPS,
    check_fps,
    check_image_size,
    check_int,
)

from .devices.clock import Clock
from .devices.protocol import Device

__all__ = ["SOURCE_KINDS", "MIN_FPS", "MAX_FPS", "MAX_IMAGE_SIDE", "MAX_IMAGE_PIXELS", "check_fps", "check_image_size",
           "parse_source", "open_source", "placeholder_rig"]

SOURCE_KINDS = ("sim", "aravis", "gentl", "v4l2", "files")
# the frame rates (toolkit.checks.check_fps, MIN_FPS, MAX_FPS) and the image-size bounds
# (toolkit.checks.check_image_size) are those of every reader and writer
#: The most memory the simulated cameras' buffer pools may take [bytes].
MAX_SIM_POOL_BYTES = 4 * 2**30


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
                software_trigger: bool = False, rng: Any = None, clock: Clock | None = None) -> list[Device]:
    """The devices of a SOURCE string (not yet opened).

    ``sim:N``: N simulated cameras on a hardware trigger line (real clock), default
    1004x1004 RGB8 at 25 fps; with ``software_trigger`` they wait for ``trigger()``
    (ms-scale delays and jitter) instead. ``software_trigger`` also arms Aravis cameras
    for it; the other back-ends have no software trigger. ``aravis:ID,...``: Aravis cameras (``fake:NAME`` for an
    in-process fake camera). ``gentl:CTI_PATH``: every device of the GenTL producer.
    ``v4l2:/dev/videoN,...``: V4L2 devices. ``files:DIR``: image sequences / videos.
    ``clock`` (simulated and file sources): default the host's real clock; tests pass
    a :class:`ingest.devices.clock.VirtualClock`. ``fps`` and ``size`` are checked
    (:func:`check_fps`, :func:`check_image_size`) before anything is allocated.
    """
    kind, args = parse_source(spec)
    if fps is not None:
        check_fps(fps)
    if size is not None:
        check_image_size(size)
    if kind == "sim":
        from .devices.clock import RealClock
        from .devices.simulated import SimulatedRig

        try:
            n = int(args[0])
        except ValueError:
            raise ValueError(f"SOURCE sim:N needs a camera count, got {spec!r}") from None
        if n < 1 or len(args) != 1:
            raise ValueError(f"SOURCE sim:N needs one camera count >= 1, got {spec!r}")
        w, h = size or (1004, 1004)
        if n * 8 * w * h * 3 > MAX_SIM_POOL_BYTES:
            raise ValueError(f"SOURCE {spec!r}: {n} simulated cameras of {w}x{h} need "
                             f"{n * 8 * w * h * 3 / 2**30:.1f} GiB of buffers (at most "
                             f"{MAX_SIM_POOL_BYTES / 2**30:.0f} GiB); use fewer cameras or a smaller --size")
        rig = SimulatedRig(n, size=(w, h), fps=fps or 25.0,
                           trigger_mode="software" if software_trigger else "hardware",
                           clock=clock if clock is not None else RealClock(), rng=rng, trigger_jitter_ns=2000.0, host_jitter_ns=200_000.0,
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

    return open_folder_devices(args[0], fps=fps, clock=clock)
