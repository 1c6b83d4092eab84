"""One conformance test of the device protocol, run against every back-end that works here.

As harvesters' tests do, the same test runs against simulated producers or real
hardware: set ``STUDIOCAP_TEST_SOURCE`` to a SOURCE of ``studiocap record`` (e.g.
``aravis:Basler-1234`` or ``v4l2:/dev/video0``) to run it against real cameras too.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from ingest.devices.protocol import (
    FRAME_ID_STYLES,
    BackendUnavailable,
    Counters,
    Device,
    Frame,
    TriggerNotSupported,
    frame_id_delta,
)


def _sim(tmp_path):
    from ingest.devices.simulated import SimulatedCamera, VirtualClock

    return [SimulatedCamera("s0", size=(32, 24), clock=VirtualClock())]


def _sim_real_clock(tmp_path):
    from ingest.record import open_source

    return open_source("sim:1", size=(32, 24), fps=100)


def _aravis(tmp_path):
    from ingest.devices.aravis import AravisCamera

    return [AravisCamera("fake:Conf", size=(32, 24), fps=100)]


def _gentl(tmp_path):
    from ingest.devices.gentl import open_gentl_devices, sample_producer_path

    if not os.path.isfile(sample_producer_path()):
        raise BackendUnavailable("the genicam wheel's sample producer is missing")
    return open_gentl_devices(sample_producer_path(), size=(128, 128))[:1]


def _files(tmp_path):
    from ingest.devices.files import ImageFolderCamera

    (tmp_path / "f").mkdir()
    for i in range(8):
        cv2.imwrite(str(tmp_path / "f" / f"{i:03d}.png"), np.full((24, 32, 3), i, np.uint8))
    return [ImageFolderCamera(tmp_path / "f")]


def _env(tmp_path):
    from ingest.record import open_source

    return open_source(os.environ["STUDIOCAP_TEST_SOURCE"])[:1]


MAKERS = [_sim, _sim_real_clock, _aravis, _gentl, _files]
if os.environ.get("STUDIOCAP_TEST_SOURCE"):
    MAKERS.append(_env)


@pytest.mark.parametrize("make", MAKERS, ids=lambda f: f.__name__.strip("_"))
def test_device_conformance(tmp_path, make):
    try:
        dev = make(tmp_path)[0]
    except BackendUnavailable as exc:
        pytest.skip(str(exc))
    assert isinstance(dev, Device)
    assert dev.frame_id_style in FRAME_ID_STYLES and isinstance(dev.name, str) and dev.name
    with dev:
        w, h = dev.size
        assert w > 0 and h > 0 and dev.pixel_format in ("RGB8", "Mono8")
        dev.start()
        frames = [dev.fetch(5.0) for _ in range(5)]
        extra = dev.try_fetch()
        assert extra is None or isinstance(extra, Frame)
        c = dev.counters
        assert isinstance(c, Counters) and c.completed >= 5
        try:
            dev.trigger()  # either fires or says it cannot
        except TriggerNotSupported:
            pass
        dev.stop()
    shape = (h, w, 3) if dev.pixel_format == "RGB8" else (h, w)
    for f in frames:
        assert f.camera == dev.name and f.image.shape == shape and f.image.dtype == np.uint8
        assert isinstance(f.frame_id, int) and isinstance(f.host_timestamp_ns, int)
        assert f.device_timestamp_ns is None or isinstance(f.device_timestamp_ns, int)
        assert f.status in ("complete", "incomplete")
        f.release()
    ids = [f.frame_id for f in frames]
    assert all(frame_id_delta(a, b, dev.frame_id_style) >= 1 for a, b in zip(ids, ids[1:]))  # forward, wrap included
    hts = [f.host_timestamp_ns for f in frames]
    assert hts == sorted(hts)
